"""The seed ranges (experiments.seeds): the env trains only on the training range unless told, and the
ranges agree with every other place of the project that names seeds."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")

from experiments import seeds
from gym_env.inprocess import ManagerEnv

ROOT = Path(__file__).resolve().parents[2]
TEAM = "night1_colorblind1"


def test_the_ranges_are_disjoint_and_training_touches_none_reserved():
    spans = [seeds.TEST_SEEDS, seeds.TRAIN_SEEDS, seeds.CALIBRATION_SEEDS, seeds.VALIDATION_SEEDS]
    for i, a in enumerate(spans):
        for b in spans[i + 1 :]:
            assert a.stop <= b.start or b.stop <= a.start, (a, b)
    assert seeds.reserved_overlap(seeds.TRAIN_SEEDS) is None
    assert set(seeds.RESERVED) == {"test", "calibration", "validation"}


@pytest.mark.parametrize(
    ("given", "hit"),
    [
        (range(0, 250), ("test", 0)),
        (range(99_990, 100_010), ("test", 99_990)),
        (range(100_000, 900_000), None),
        (range(899_999, 900_001), ("calibration", 900_000)),
        (range(1_500_000, 2_500_000), ("validation", 1_500_000)),
        (range(2_000_000, 10**12), None),  # arithmetic: a trillion seeds cost nothing
        (range(899_001, 1_000_001, 1_000), ("calibration", 900_001)),  # steps land inside
        (range(100_001, 900_000, 7), None),
        (range(900_000, 100_000, -100_000), ("calibration", 900_000)),
        (range(5, 5), None),
        ([100_000, 250_000, 1_000_007], ("validation", 1_000_007)),
        ((7, 900_003), ("test", 7)),
    ],
)
def test_reserved_overlap_finds_the_first_reserved_seed(given, hit):
    assert seeds.reserved_overlap(given) == hit


def test_the_env_refuses_reserved_training_seeds_unless_told():
    for reserved, name in (
        (range(0, 250), "test"),
        ([899_000, 900_100], "calibration"),
        (seeds.validation_seeds(10), "validation"),
    ):
        with pytest.raises(ValueError, match=f"one of the {name} seeds .*allow_reserved_seeds"):
            ManagerEnv(team=TEAM, episode_seeds=reserved)
        env = ManagerEnv(team=TEAM, episode_seeds=reserved, allow_reserved_seeds=True)
        assert env.reset(seed=0)[1]["seed"] in reserved
    env = ManagerEnv(team=TEAM)  # the default trains on the training range only
    assert env.episode_seeds is seeds.TRAIN_SEEDS
    draws = {env.reset(seed=0 if k == 0 else None)[1]["seed"] for k in range(20)}
    assert all(s in seeds.TRAIN_SEEDS for s in draws)
    # one explicit episode is a choice, not training: it may be any seed
    assert env.reset(options={"seed": 3, "task": "left"})[1]["seed"] == 3


def test_validation_seeds_are_the_start_of_the_validation_range():
    assert seeds.validation_seeds(3) == range(1_000_000, 1_000_003)
    assert seeds.validation_seeds(2, offset=5) == range(1_000_005, 1_000_007)
    with pytest.raises(ValueError):
        seeds.validation_seeds(len(seeds.VALIDATION_SEEDS) + 1)


def test_the_shipped_suites_keep_to_the_ranges():
    """The suite files name their seeds as numbers: they must lie in the ranges' uses."""
    suites = sorted((ROOT / "experiments" / "suites").glob("*.toml"))
    assert suites
    for path in suites:
        suite = tomllib.loads(path.read_text(encoding="utf-8"))
        first, end = suite["test_seeds"]
        assert seeds.TEST_SEEDS.start <= first < end <= seeds.TEST_SEEDS.stop, path.name
        assert suite["train_seed0"] in seeds.TRAIN_SEEDS, path.name
        if "calibration_seeds" in suite:
            first, end = suite["calibration_seeds"]
            assert seeds.CALIBRATION_SEEDS.start <= first < end <= seeds.CALIBRATION_SEEDS.stop

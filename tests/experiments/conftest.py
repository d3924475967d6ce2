"""What the suite's tests share: a small suite file and its runs (the cells read back:
suite_testlib.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL = """
name = "small"
teams = ["night1_colorblind1"]
tasks = ["left", "straight"]
controls = ["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"]
test_seeds = [0, 3]
train_seed0 = 100_000
train_episodes = 12
training_seeds = [0]
oracle_budget = 100
calibration_seeds = [900_000, 900_006]
lookahead_rollouts = 2
lookahead_screen = 1
reference_processes = 2
curve_points = 2
curve_per_task = 2

[sac]
solo_episodes = 2
random_episodes = 2
"""


@pytest.fixture
def small_suite(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="session")
def local_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The small suite run locally with one worker and with two (shared by the executor
    tests and the Ray tests, which compare a Ray run with the two-worker one)."""
    from experiments.suite import main

    base = tmp_path_factory.mktemp("small-suite")
    suite = base / "small.toml"
    suite.write_text(SMALL)
    runs = {"suite": suite, "one": base / "one", "two": base / "two"}
    for workers, out in (("1", runs["one"]), ("2", runs["two"])):
        assert main([str(suite), "--out", str(out), "--workers", workers, "-q"]) == 0
    return runs

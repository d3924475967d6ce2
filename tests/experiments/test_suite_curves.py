"""The suite's SAC learning curves: periodic snapshots of a real training cell (over Zenoh),
each evaluated greedily on validation seeds (never test seeds), cached and resumable, drawn as
markdown lines and a figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import experiments.suite.curves as curves
from experiments.suite import Suite, main
from experiments.suite.cells import claim_scenario
from experiments.train_inprocess import VALIDATION_SEED0

TINY = """
name = "tiny-curves"
teams = ["distracted_none"]
tasks = ["left", "straight"]
controls = ["solo", "sac"]
test_seeds = {test_seeds}
train_seed0 = 100_000
train_episodes = 24
training_seeds = [0]
oracle_budget = 300

[sac]
solo_episodes = 4
random_episodes = 4
"""


def suite_file(tmp_path: Path, test_seeds: str = "[0, 3]") -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(test_seeds=test_seeds))
    return path


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("curves")
    path, out = suite_file(tmp), tmp / "out"
    assert main([str(path), "--out", str(out)]) == 0
    return path, out / "cells" / "distracted_none"


def test_every_snapshot_is_a_point_on_validation_seeds(ran):
    path, cells = ran
    suite = Suite.load(path)
    every = curves.checkpoint_every(suite)
    assert every == 24 // curves.CURVE_POINTS
    record = json.loads((cells / "sac-s0.curve.json").read_text())
    first, end = record["settings"]["validation_seeds"]
    assert first == VALIDATION_SEED0 and end - first == curves.CURVE_PER_TASK
    assert not set(range(first, end)) & set(range(*suite.test_seeds))
    assert [p["episodes"] for p in record["points"]] == list(range(every, 25, every))
    assert record["learn_from"] == 4 * 2 + 4
    for p in record["points"]:
        assert p["n"] == curves.CURVE_PER_TASK * len(suite.tasks)
        assert p["ci95"][0] <= p["n_g"] <= p["ci95"][1]
        assert sum(t["goals"] for t in p["tasks"].values()) == p["goals"]
    # the training cell's logs; latest.pt is gone once sac-s0.pt holds everything
    assert (cells / "sac-s0.train.csv").read_text().count("\n") == 24 + 1
    assert not (cells / "sac-s0.checkpoints" / "latest.pt").exists()


def test_the_curve_reproduces_and_resumes(ran, monkeypatch):
    """A point of the cache equals a fresh evaluation of its snapshot; a resumed suite
    evaluates only what is missing, a changed budget everything again."""
    path, cells = ran
    suite = Suite.load(path)
    cached = json.loads((cells / "sac-s0.curve.json").read_text())
    seen: list[int] = []
    again = curves.evaluate_curve(suite, "distracted_none", cells, 0, on_point=seen.append)
    assert seen == [] and again == cached  # nothing re-run
    lost = {**cached, "points": cached["points"][:-2]}  # as if interrupted
    (cells / "sac-s0.curve.json").write_text(json.dumps(lost))
    again = curves.evaluate_curve(suite, "distracted_none", cells, 0, on_point=seen.append)
    assert seen == [p["episodes"] for p in cached["points"][-2:]]
    assert again == cached  # greedy and seeded: the same goals
    suite.curve_per_task = 2  # a suite file's curve_per_task
    seen.clear()
    small = curves.evaluate_curve(suite, "distracted_none", cells, 0, on_point=seen.append)
    assert len(seen) == len(cached["points"]) and small["points"][0]["n"] == 2 * 2
    (cells / "sac-s0.curve.json").write_text(json.dumps(cached))  # for the other tests


def test_markdown_lines_and_figure(ran, tmp_path):
    _, cells = ran
    t = {"team": "distracted_none", "curves": curves.team_curves(cells)}
    lines = curves.curve_lines(t)
    assert "validation seeds 1000000..1000009" in lines[0] and "never test seeds" in lines[0]
    assert lines[2] == "| training episodes | left n_g | straight n_g | all n_g |"
    assert sum(line.startswith("| 4 |") or line.startswith("| 24 |") for line in lines) == 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.suite.figures import draw

    draw(plt, curves.curve_figure(plt, t), tmp_path / "curve")
    assert all((tmp_path / f"curve.{ext}").stat().st_size > 10_000 for ext in ("png", "pdf", "svg"))
    assert (
        curves.curve_lines({"team": "x"}) == [] and curves.curve_figure(plt, {"team": "x"}) is None
    )


def test_validation_seeds_that_meet_the_suites_are_one_clear_error(tmp_path, capsys):
    path = suite_file(tmp_path, "[999_995, 1_000_003]")
    problem = claim_scenario(tmp_path / "out", Suite.load(path))
    assert problem and "overlap the suite's test_seeds [999995, 1000003)" in problem
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "validation seeds" in err[0]

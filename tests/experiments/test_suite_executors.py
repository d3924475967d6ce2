"""The suite's cells run side by side: the same cells, file for file, whether one cell runs
at a time or two, and a failing cell is one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from suite_testlib import cell_files

from experiments.processes import run_cell
from experiments.suite import main
from experiments.suite.plan import EVAL_CONCURRENT
from experiments.suite.ray_executor import MISSING_RAY
from sim_server.results import read_results


def test_one_worker_and_two_give_the_same_cells(local_runs: dict[str, Path]) -> None:
    one, two = local_runs["one"], local_runs["two"]
    a, b = cell_files(one), cell_files(two)
    assert sorted(a) == sorted(b)
    assert "night1_colorblind1/sac-s0.pt" in a and "night1_colorblind1/oracle.jsonl" in a
    for name in a:
        assert a[name] == b[name], name
    # every cell that ran has its time, and the report its profile
    report = json.loads((two / "results.json").read_text())
    assert report["executor"] == {"kind": "local", "slots": 2}
    cases = report["time_profile"]["cases"]
    assert set(cases) == {
        *("solo", "task-best (calibration)", "task-best", "random", "SAC training"),
        *("SAC curve evaluation", "SAC evaluation", "sac-first", "lookahead", "oracle"),
    }
    assert cases["solo"]["cells"] == 2 and all(c["wall_s"] > 0 for c in cases.values())
    assert "## Where the time went" in (two / "results.md").read_text()


def test_a_failing_cell_is_one_line_and_the_finished_cells_stay(
    small_suite: Path, tmp_path: Path, capsys
) -> None:
    """A SAC cell whose simulator gives up (a reply timeout no manager meets, one attempt
    allowed) fails at once; the cells beside it finish or stop, the finished ones are kept,
    nothing half-written. (A bad setting is found before any cell: test_suite.py.)"""
    text = small_suite.read_text().replace(
        '["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"]',
        '["solo", "sac"]',
    )
    args = 'sim_args = ["--reply-timeout", "0.000001", "--max-attempts", "1"]\n'
    small_suite.write_text(args + text)
    out = tmp_path / "out"
    assert main([str(small_suite), "--out", str(out), "--workers", "2", "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("hybrid-suite: cell night1_colorblind1/sac-s0.train failed")
    assert "run again to resume" in err[0] and "does not answer" in err[0]  # the reason
    cells = out / "cells" / "night1_colorblind1"
    assert not (cells / "sac-s0.pt").exists() and not list(cells.glob("*.part"))
    spent = json.loads((out / "wall_time.json").read_text())  # a resumed run counts it too
    assert spent["invocations"] == 1 and spent["wall_s"] > 0


def test_the_local_executor_needs_no_ray_and_ray_missing_is_one_line(
    small_suite: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    code = "import sys, experiments.suite; assert 'ray' not in sys.modules, 'ray imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: import ray fails
    assert main([str(small_suite), "--out", str(tmp_path / "out"), "--ray", "auto"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hybrid-suite: " + MISSING_RAY]
    assert "'hybrid-delegation[ray]'" in MISSING_RAY


def test_a_greedy_evaluation_runs_episodes_at_once_and_gives_those_of_one_at_a_time(
    local_runs: dict[str, Path], tmp_path: Path
) -> None:
    """The suite's SAC evaluations run EVAL_CONCURRENT episodes at once; the same checkpoint
    evaluated one episode at a time plays every episode the same (docs/benchmarks.md)."""
    cells = local_runs["one"] / "cells" / "night1_colorblind1"
    for name in ("sac-s0", "sac-s0-first"):
        runs, at_once = read_results(cells / f"{name}.jsonl")
        assert runs[-1]["concurrent"] == EVAL_CONCURRENT
        alone = tmp_path / f"{name}.jsonl"
        code = run_cell(
            team="night1_colorblind1",
            seeds="0:3",
            tasks="left,straight",
            results=alone,
            manager="sac",
            manager_config=cells / f"{name}.eval.toml",
            quiet=True,
            cwd=cells,  # the config names its checkpoint relative to the cell's folder
        )
        assert code == 0
        _, one = read_results(alone)
        assert len(one) == 6 and _by_task_and_seed(one) == _by_task_and_seed(at_once)


def _by_task_and_seed(episodes: list[dict]) -> dict:
    """Episode records keyed as the analysis pairs them, their run-local ids left out (a
    concurrent run numbers its episodes in another order)."""
    return {(e["task"], e["seed"]): {**e, "episode": None} for e in episodes}

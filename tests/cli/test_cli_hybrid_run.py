"""hybrid-run over real processes and Zenoh on loopback: it keeps what a results file holds,
its children's messages are whole lines, a normal stop loses no simulator, and a manager that
dies at start ends the run at once with the manager's reason."""

from __future__ import annotations

import re
import time
from pathlib import Path

from cli_testlib import run, stderr_lines

from experiments.topology import manager_summary
from sim_server.results import read_results

PREFIXES = ("sim-server: ", "manager-agent: ", "hybrid-run: ")


def test_a_second_run_appends_and_summarises_its_own_episodes(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    first = run("hybrid-run", "--seeds", "0:1", "--results", str(results), timeout=120)
    assert first.returncode == 0, first.stderr
    second = run("hybrid-run", "--seeds", "1:2", "--results", str(results), timeout=120)
    assert second.returncode == 0, second.stderr
    runs, episodes = read_results(results)
    assert len(runs) == 2 and len(episodes) == 6  # the first run's episodes are kept
    assert [e["seed"] for e in episodes] == [0, 0, 0, 1, 1, 1]
    assert f"3 episodes -> {results}" in second.stdout  # this run's, not the file's
    assert re.search(r"^all\s+3\s", second.stdout, re.M), second.stdout
    assert "holds 3 earlier episodes" in second.stderr
    # Every message is a whole line of its own (none broken by a progress bar).
    for line in stderr_lines(second):
        assert line.startswith(PREFIXES), line
    # A normal stop: the simulator left after its last episode; none was lost.
    link = manager_summary(second.stderr)["link"]
    assert (link["sims_lost"], link["sims_left"]) == (0, 1), link


def test_quiet_prints_the_table_and_no_diagnostics(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    done = run("hybrid-run", "-q", "--seeds", "0:1", "--results", str(results), timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert "3 episodes ->" in done.stdout


def test_a_manager_that_dies_at_start_ends_the_run_at_once(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    t0 = time.monotonic()
    done = run(
        "hybrid-run", "--manager", "no_such_pkg.mod:Manager", "--results", str(results), timeout=60
    )
    elapsed = time.monotonic() - t0
    lines = stderr_lines(done)
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and "cannot import 'no_such_pkg.mod'" in lines[0], lines
    assert lines[0].startswith("hybrid-run: the manager process exited with code 2")
    # A behaviour bound (the simulator would wait 15 s for a manager), not a speed benchmark.
    assert elapsed < 10, elapsed
    assert not results.exists()  # nothing half-written

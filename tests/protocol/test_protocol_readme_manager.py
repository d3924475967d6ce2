"""A manager written from protocol/README.md alone manages a real sim-server over Zenoh.

The manager (readme_manager.py) imports nothing of this project: if the README left out
something a manager needs, the episodes here would not run on its answers."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
from protocol_testlib import unique_prefix

from experiments.processes import free_port
from sim_server.results import read_results

MANAGER = Path(__file__).with_name("readme_manager.py")
PROJECT_PACKAGES = {"protocol", "sim_server", "manager_agent", "experiments", "gym_env", "msgspec"}


def test_the_readme_manager_imports_nothing_of_the_project():
    tree = ast.parse(MANAGER.read_text())
    imported = {
        (node.module if isinstance(node, ast.ImportFrom) else alias.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    assert imported & PROJECT_PACKAGES == set()
    assert {"zenoh", "msgpack"} <= imported


@pytest.mark.parametrize("style", ["msgpack-python", "other-encoder"])
def test_a_manager_written_from_the_readme_alone_runs_episodes(tmp_path, style):
    prefix, endpoint = unique_prefix(), f"tcp/127.0.0.1:{free_port()}"
    manager = subprocess.Popen(
        [sys.executable, str(MANAGER), prefix, "readme-manager", endpoint, style],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert manager.stdout is not None and manager.stdout.readline().strip() == "ready"
        results = tmp_path / "out.jsonl"
        sim = [str(Path(sys.executable).with_name("sim-server")), "--team", "night1_colorblind1"]
        sim += ["--seeds", "0:3", "--tasks", "left,right", "--results", str(results)]
        sim += ["--prefix", prefix, "--connect", endpoint, "--sim-id", "sim-readme"]
        done = subprocess.run(sim, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
    finally:
        manager.terminate()
        out, err = manager.communicate(timeout=20)
    tally = json.loads(out.strip().splitlines()[-1])
    _runs, episodes = read_results(results)
    assert len(episodes) == 6 and all(e["outcome"] != "aborted" for e in episodes)
    # Its answers were the ones used: drivers[seq % 2] at every point of every episode.
    drivers = ["human", "ai"]
    for e in episodes:
        assert e["decisions"] == [drivers[k % 2] for k in range(len(e["decisions"]))]
    assert tally["terminal"] == 6 and tally["rejected"] == 0, err
    assert tally["goals"] == sum(e["outcome"] == "goal" for e in episodes)
    assert tally["replies"] == sum(len(e["decisions"]) for e in episodes)

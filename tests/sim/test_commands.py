"""The simulator-side commands a researcher runs by hand: rendering a recorded episode from a
results file, and the calibration table."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.calibrate import main as calibrate_main
from experiments.calibrate import per_task_check

BIN = Path(sys.executable).parent


def test_render_a_recorded_episode_from_its_results_file(tmp_path):
    pytest.importorskip("PIL")
    results = tmp_path / "solo.jsonl"
    subprocess.run(
        [
            str(BIN / "sim-server"),
            "--team",
            "night1_colorblind1",
            "--solo",
            "human",
            "--seeds",
            "3:4",
            "--tasks",
            "left,right",
            "--results",
            str(results),
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    gif = tmp_path / "ep1.png"  # one frame: whole GIFs and MP4s are tests/sim/test_render.py's
    render = [str(BIN / "sim-server"), "render", str(results), "--index", "1", "--frame", "20"]
    done = subprocess.run(
        [*render, "--out", str(gif)],
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "frame 20" in done.stderr and gif.stat().st_size > 10_000
    bad = subprocess.run(
        [str(BIN / "sim-server"), "render", str(results), "--index", "9", "--out", str(gif)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "has 2 episodes; no index 9" in bad.stderr


def test_calibration_table_on_calibration_seeds(tmp_path, capsys):
    out = tmp_path / "calibration.md"
    assert calibrate_main(["--episodes", "3", "--teams", "distracted_none", "--out", str(out)]) == 0
    text = out.read_text()
    assert "900000..900002" in text
    rows = [line for line in text.splitlines() if line.startswith("| distracted_none")]
    cell = re.compile(r"\d\.\d\d \[\d\.\d\d, \d\.\d\d\]")  # n_g [Wilson interval]
    solo_rows = [line for line in rows if cell.search(line)]
    assert len(solo_rows) == 2 and all(len(cell.findall(line)) == 3 for line in solo_rows)
    assert len(rows) == 3  # and the per-task check


def test_per_task_check_picks_the_better_driver_for_each_task():
    w, f = True, False
    res = {  # human: good on right only; ai: good on left and straight
        "human": {"left": [w, f, f, f], "right": [w, w, w, w], "straight": [f, f, f, f]},
        "ai": {"left": [w, w, w, f], "right": [w, f, f, f], "straight": [w, w, f, f]},
    }
    row = per_task_check("mixed", res)
    # best single: ai (0.75 + 0.25 + 0.5) / 3 = 0.5; per task: (0.75 + 1 + 0.5) / 3 = 0.75
    assert row == ("| mixed | ai 0.500 | 0.750 (left: ai, right: human, straight: ai) | +0.250 |")


def test_per_task_check_takes_any_tasks_and_any_number_of_drivers():
    w, f = True, False
    res = {  # a T-junction's two tasks, three drivers
        "human": {"left": [w, f], "right": [w, w]},
        "ai": {"left": [w, w], "right": [f, f]},
        "copilot": {"left": [f, f], "right": [w, f]},
    }
    # best single: human (0.5 + 1) / 2 = 0.75; per task: (1 + 1) / 2 = 1.0
    assert (
        per_task_check("t", res) == "| t | human 0.750 | 1.000 (left: ai, right: human) | +0.250 |"
    )


def test_calibration_on_another_map_has_its_tasks(tmp_path):
    scenario = tmp_path / "t.toml"
    scenario.write_text('map = "t_junction"\nmap_options = { closed = "N" }\n')
    out = tmp_path / "calibration.md"
    argv = ["--episodes", "2", "--teams", "night1_colorblind1", "--scenario", str(scenario)]
    assert calibrate_main([*argv, "--out", str(out)]) == 0
    text = out.read_text()
    assert "| team | driver | context | left | right | only (L/R) |" in text
    assert f"--scenario {scenario} --out {out}`" in text  # the command as typed


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--reply-timeout", "-1"], "argument --reply-timeout: must be a number > 0, got '-1'"),
        (["--manager-wait", "nan"], "argument --manager-wait: must be a number > 0, got 'nan'"),
        (["--max-attempts", "0"], "argument --max-attempts: must be an integer > 0, got '0'"),
    ],
)
def test_sim_server_refuses_a_nonpositive_wait_or_count(args, message):
    done = subprocess.run(
        [str(BIN / "sim-server"), *args], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and message in done.stderr


SOLO = ["--team", "night1_none", "--solo", "ai", "--tasks", "left"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([*SOLO, "--seeds", "5:2"], "no seeds in '5:2'"),
        ([*SOLO, "--seeds", ""], "no seeds in ''"),
        ([*SOLO, "--seeds", "0:2", "--results", "/dev/full"], "No space left on device"),
        ([*SOLO, "--seeds", "0:2", "--results", "/proc/nowhere/r.jsonl"], "cannot write results"),
        (["render", "r.jsonl", "--out", "x.txt"], "must end in .gif, .mp4 or .png"),
        (["render", "r.jsonl", "--out", "/no/such/dir/x.png"], "no folder /no/such/dir"),
        (["--seeds", "0:1", "--zenoh-config", "/no/such.json5"], "--zenoh-config /no/such.json5"),
    ],
    ids=[
        "empty-range",
        "empty-list",
        "disk-full",
        "bad-path",
        "render-kind",
        "render-folder",
        "zenoh-config",
    ],
)
def test_bad_input_is_one_line_and_runs_nothing(tmp_path, args, message):
    done = subprocess.run(
        [str(BIN / "sim-server"), *args], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_a_billion_seeds_cost_nothing_before_they_run(tmp_path):
    from sim_server.arguments import parse_seeds, seeds_text

    seeds = parse_seeds("0:1000000000")
    assert len(seeds) == 10**9 and seeds_text(seeds) == "0:1000000000"
    assert seeds_text(parse_seeds("3,5")) == [3, 5]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--zenoh-config", "/no/such.json5"], "--zenoh-config /no/such.json5: no such file"),
        (["--mode", "client", "--connect", "tcp/127.0.0.1:1"], "Unable to connect"),
        (["--auth-key-file", "/no/such.key"], "cannot read the shared secret /no/such.key"),
    ],
    ids=["zenoh-config", "unreachable-router", "secret"],
)
def test_manager_agent_says_why_it_cannot_start_in_one_line(args, message):
    done = subprocess.run(
        [str(BIN / "manager-agent"), *args], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and ".rs:" not in lines[0], lines


def test_results_to_a_pipe_or_a_device(tmp_path):
    """``--results /dev/stdout`` into a pipe gives the run's lines there (a pipe has no
    position to cut back to, nor a disk to sync); ``/dev/null`` discards them."""
    run = [str(BIN / "sim-server"), *SOLO, "--seeds", "0:2", "-q", "--results"]
    piped = subprocess.run(
        [*run, "/dev/stdout"], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert piped.returncode == 0, piped.stderr
    lines = [json.loads(line) for line in piped.stdout.splitlines()]
    assert [r["type"] for r in lines] == ["run", "episode", "episode"]
    assert [r["seed"] for r in lines[1:]] == [0, 1]
    discarded = subprocess.run(
        [*run, "/dev/null"], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert discarded.returncode == 0 and discarded.stderr == "", discarded.stderr
    assert list(tmp_path.iterdir()) == []

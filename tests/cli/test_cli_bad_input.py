"""Bad input to any program is one line on stderr naming the cause, exit code 2, no traceback,
and nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_testlib import run, stderr_lines

CASES = [
    ("hybrid-bench", [], "the following arguments are required: NAME"),
    ("hybrid-bench", ["nosuch"], "invalid choice: 'nosuch'"),
    ("hybrid-bench", ["bare", "--help"], "invalid choice: 'bare'"),
    ("hybrid-bench", ["sim_steps", "--episodes", "0"], "must be an integer > 0, got '0'"),
    ("hybrid-bench", ["road_queries", "--bogus"], "unrecognized arguments: --bogus"),
    ("hybrid-bench", ["sim_steps", "--team", "nosuch"], "unknown team 'nosuch'"),
    ("hybrid-bench", ["lookahead", "--holds", "a"], "--holds: must be a comma list"),
    ("hybrid-bench", ["lookahead_budget", "--budgets", "4:x"], "--budgets: must be K:screen"),
    ("hybrid-bench", ["managed_episodes", "--seeds", "x:y"], "--seeds: seeds must be A:B"),
    ("hybrid-bench", ["sac_training", "--episodes", "50"], "--episodes must be > 60"),
    ("sim-server", ["--seeds", "5:2"], "no seeds in '5:2'"),
    ("sim-server", ["--seeds=0,-1"], "seeds must be >= 0, got '0,-1'"),
    ("hybrid-run", ["--seeds=-3:2"], "seeds must be >= 0, got '-3:2'"),
    ("sim-server", ["--solo", "bob", "--seeds", "0:1"], "has no driver 'bob'"),
    ("sim-server", ["describe", "--team", "nosuch"], "unknown team 'nosuch'"),
    ("sim-server", ["--bogus"], "unrecognized arguments: --bogus"),
    ("sim-server", ["--concurrent", "0"], "from 1 to 64, got '0'"),
    ("sim-server", ["--concurrent", "65"], "from 1 to 64, got '65'"),
    ("hybrid-bench", ["managed_episodes", "--concurrent", "2,x"], "from 1 to 64, got '2,x'"),
    (
        "hybrid-bench",
        ["managed_episodes", "--manager-config", "no.toml"],
        "--manager-config no.toml",
    ),
    ("hybrid-bench", ["managed_episodes", "--manager", "nosuch"], "unknown manager 'nosuch'"),
    ("manager-agent", ["--manager", "nosuch"], "unknown manager 'nosuch'"),
    ("manager-agent", ["--episodes", "-1"], "must be an integer >= 0"),
    ("hybrid-run", ["--manager", "always-bob"], "'always-human', 'always-ai'"),
    ("hybrid-run", ["--manager", "nosuch"], "unknown manager 'nosuch'"),
    ("hybrid-run", ["--team", "nosuch"], "unknown team 'nosuch'"),
    ("hybrid-run", ["--scenario", "t_junction", "--tasks", "straight"], "not offered"),
    ("hybrid-run", ["--manager-config", "no.toml"], "--manager-config no.toml"),
    ("hybrid-run", ["--results", "."], "is a folder"),
    ("hybrid-suite", ["no/such.toml"], "no/such.toml: No such file or directory"),
    ("calibrate", ["--teams", "nosuch"], "unknown team 'nosuch'"),
    ("calibrate", ["--holds", "x"], "--holds: must be a comma list"),
    ("calibrate", ["--out", "no/such/t.md"], "no folder no/such"),
    ("calibrate", ["--out", "."], "is a folder: name a file"),
    ("train_inprocess", ["--test-per-task", "0"], "must be an integer > 0, got '0'"),
    ("train_inprocess", ["--set", "seed=3"], "--set takes SAC settings, not ['seed']"),
    ("train_inprocess", ["--goals-out", "."], "not a file in an existing folder"),
    ("calibrate", ["--episodes", "100001"], "--episodes must be <= 100000"),
]


@pytest.mark.parametrize(
    ("program", "args", "message"), CASES, ids=[f"{p} {' '.join(a)}" for p, a, _ in CASES]
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    tmp_path: Path, program: str, args: list[str], message: str
) -> None:
    done = run(program, *args, cwd=tmp_path, timeout=60)
    lines = stderr_lines(done)
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and message in lines[0], lines
    assert lines[0].startswith(program if program != "calibrate" else "python -m"), lines
    assert list(tmp_path.iterdir()) == []  # nothing half-written


@pytest.mark.parametrize("program", ["hybrid-run", "sim-server"])
def test_no_program_appends_to_a_file_that_is_not_a_results_file(tmp_path: Path, program: str):
    notes = tmp_path / "notes.jsonl"
    notes.write_text('{"my": "notes"}\n')
    solo = ["--solo", "ai", "--seeds", "0:1"] if program == "sim-server" else []
    done = run(program, "--results", str(notes), *solo, cwd=tmp_path, timeout=60)
    assert done.returncode == 2 and len(stderr_lines(done)) == 1, done.stderr
    assert "not a results file" in done.stderr
    assert notes.read_text() == '{"my": "notes"}\n'


FILE_CASES = [
    ("binary.toml", b"\xff\xfe", "bad --manager-config"),
    ("save_dir.toml", b'save_path = "SCRATCH"', "is a directory: name a file"),
    ("log_dir.toml", b'log_path = "SCRATCH"', "Is a directory"),
]


@pytest.mark.parametrize(("name", "body", "message"), FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_a_manager_config_that_cannot_be_used_is_one_line_before_anything_runs(
    tmp_path: Path, name: str, body: bytes, message: str
) -> None:
    """Found at start (not when the manager closes, where a trained model would be lost)."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    config = tmp_path / name
    config.write_bytes(body.replace(b"SCRATCH", str(scratch).encode()))
    args = ("--manager", "sac", "--manager-config", str(config), "--connect", "tcp/127.0.0.1:9")
    done = run("manager-agent", *args, cwd=tmp_path, timeout=60)
    lines = stderr_lines(done)
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith("manager-agent"), lines
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "scratch"])
    assert list(scratch.iterdir()) == []

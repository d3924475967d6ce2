"""Every program's --help and --version: exit 0, the commands listed, every option explained,
and a benchmark's --help never runs the benchmark."""

from __future__ import annotations

import re
import time

import pytest
from cli_testlib import PROGRAMS, run

from benchmarks.cli import available
from protocol.program import version


@pytest.mark.parametrize("program", PROGRAMS)
def test_every_program_has_help_and_version(program: str) -> None:
    helped = run(program, "--help")
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith(f"usage: {program}") and not helped.stderr
    # No internal tracker references in what a user reads.
    assert not re.search(r"(issue|#)\s*\d+\b", helped.stdout, re.I), helped.stdout
    shown = run(program, "--version")
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.strip() == f"{program} {version()}" and version() != "unknown"


def test_sim_server_help_lists_its_commands_and_run_is_the_default() -> None:
    out = run("sim-server", "--help").stdout
    for command in ("run", "render", "describe"):
        assert re.search(rf"^\s+{command}\s+\S", out, re.M), out
    run_help = run("sim-server", "run", "--help")
    assert run_help.returncode == 0 and "--seeds SEEDS" in run_help.stdout
    assert "(default: 0:10)" in run_help.stdout  # defaults are shown
    describe = run("sim-server", "describe", "--help")
    assert describe.returncode == 0 and "usage: sim-server describe" in describe.stdout


def test_hybrid_bench_help_lists_every_benchmark_and_no_helper() -> None:
    names = available()
    assert {"sim_steps", "protocol_roundtrip", "road_queries", "scale"} <= set(names)
    assert "bare" not in names and "managed_links" not in names and "cli" not in names
    out = run("hybrid-bench", "--help").stdout
    for name in names:
        assert re.search(rf"^\s+{name}\b", out, re.M), (name, out)


@pytest.mark.parametrize("name", sorted(available()))
def test_a_benchmarks_help_shows_its_options_and_runs_nothing(name: str) -> None:
    t0 = time.monotonic()
    done = run("hybrid-bench", name, "--help", timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: hybrid-bench {name}"), done.stdout
    assert "Traceback" not in done.stderr
    # Help is parsing only: a benchmark run takes far longer than an import.
    assert time.monotonic() - t0 < 30


def _parsers():
    from experiments.calibrate import parser as calibrate
    from experiments.hybrid_run import parser as hybrid_run
    from manager_agent.cli import parser as manager_agent
    from sim_server.cli import run_parser

    return [run_parser(), manager_agent(), hybrid_run(), calibrate()]


def test_every_option_has_help() -> None:
    for parser in _parsers():
        bare = [a.option_strings for a in parser._actions if a.option_strings and not a.help]
        assert bare == [], parser.prog

"""A program whose stdout reader goes away (``sim-server describe | head -1``) ends quietly."""

from __future__ import annotations

import subprocess

import pytest
from cli_testlib import BIN, ROOT

from protocol.program import BROKEN_PIPE_EXIT


@pytest.mark.parametrize(
    "argv",
    [
        ["sim-server", "describe"],
        ["sim-server", "--list-teams"],
        ["manager-agent", "--list-managers"],
        ["hybrid-bench", "--help"],
    ],
    ids=" ".join,
)
def test_a_closed_stdout_ends_without_a_traceback(argv: list[str]) -> None:
    proc = subprocess.Popen(
        [str(BIN / argv[0]), *argv[1:]],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # the reader is gone before the program writes a byte
    err = proc.stderr.read().decode()
    code = proc.wait(60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert code in (0, BROKEN_PIPE_EXIT), (code, err)


def test_describe_into_head_through_a_shell() -> None:
    done = subprocess.run(
        f"set -o pipefail; {BIN / 'sim-server'} describe | head -1",
        shell=True,
        executable="/bin/bash",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.stdout == "{\n" and done.stderr == "", done.stderr
    assert done.returncode in (0, BROKEN_PIPE_EXIT)

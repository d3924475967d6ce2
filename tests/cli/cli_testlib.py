"""What the command-line tests share: running an installed program as a real process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
PROGRAMS = ("sim-server", "manager-agent", "hybrid-run", "hybrid-bench", "hybrid-suite")


def run(program: str, *args: str, cwd: Path | None = None, timeout: float = 120):
    """Run ``program`` (a console script of this environment, or ``calibrate``) to its end."""
    argv = (
        [sys.executable, "-m", "experiments.calibrate"]
        if program == "calibrate"
        else [str(BIN / program)]
    )
    return subprocess.run(
        [*argv, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd or ROOT
    )


def stderr_lines(done: subprocess.CompletedProcess) -> list[str]:
    return [line for line in done.stderr.splitlines() if line.strip()]

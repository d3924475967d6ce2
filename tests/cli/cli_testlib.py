"""What the command-line tests share: running an installed program as a real process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
PROGRAMS = ("sim-server", "manager-agent", "hybrid-run", "hybrid-bench", "hybrid-suite")


#: Programs run as ``python -m``, by the name the tests give them.
MODULES = {"calibrate": "experiments.calibrate", "train_inprocess": "experiments.train_inprocess"}


def run(program: str, *args: str, cwd: Path | None = None, timeout: float = 120):
    """Run ``program`` (a console script of this environment, or one of ``MODULES``) to its end."""
    argv = [sys.executable, "-m", MODULES[program]] if program in MODULES else [str(BIN / program)]
    return subprocess.run(
        [*argv, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd or ROOT
    )


def stderr_lines(done: subprocess.CompletedProcess) -> list[str]:
    return [line for line in done.stderr.splitlines() if line.strip()]

"""The results file: JSON Lines, one header line for the run, then one line per episode attempt,
flushed as it is written, so an interrupted run leaves a valid file with every finished line.

An attempt the simulator could not finish (no manager, manager lost, no reply) is recorded with
``"outcome": "aborted"``: never a success. ``experiments.stats`` reads these files.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

from sim_server.episodes import EpisodeResult


def provenance() -> dict[str, Any]:
    """What produced a result: commit, package versions, interpreter."""
    here = Path(__file__).resolve().parent
    try:
        commit = (
            subprocess.run(
                ["git", "-C", str(here), "rev-parse", "HEAD"],
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        commit = None
    versions = {}
    for pkg in ("hybrid-delegation", "box2d", "eclipse-zenoh", "torch", "numpy", "msgpack"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "commit": commit,
        "versions": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


class ResultsWriter:
    def __init__(self, path: str | Path, header: dict[str, Any]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: TextIO = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - kept open for the run
        self.write({"type": "run", **header, "provenance": provenance()})

    def write(self, record: dict[str, Any]) -> None:
        self._f.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def episode(self, result: EpisodeResult, **extra: Any) -> None:
        self.write({"type": "episode", **asdict(result), **extra})

    def close(self) -> None:
        self._f.close()


def _records(path: str | Path) -> Iterator[dict]:
    """The file's records in order; a truncated last line (a killed writer) is skipped."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue


def read_results(path: str | Path) -> tuple[list[dict], list[dict]]:
    """(run headers, episode records)."""
    runs, episodes = [], []
    for rec in _records(path):
        (runs if rec.get("type") == "run" else episodes).append(rec)
    return runs, episodes


def read_episodes_with_runs(path: str | Path) -> list[tuple[dict, dict]]:
    """(run header, episode record) per episode, in file order: the header is the one written
    before the episode (a file appended to by several runs has several)."""
    out: list[tuple[dict, dict]] = []
    run: dict = {}
    for rec in _records(path):
        if rec.get("type") == "run":
            run = rec
        else:
            out.append((run, rec))
    return out

"""The results file: JSON Lines, one header line for the run, then one line per episode attempt,
flushed as it is written, so an interrupted run leaves a valid file with every finished line.

An attempt the simulator could not finish (no manager, manager lost, no reply) is recorded with
``"outcome": "aborted"``: never a success. ``experiments.stats`` reads these files.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import platform
import stat
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any, BinaryIO

from protocol.process import hold_stops, release_stops
from sim_server.episodes import EpisodeResult

log = logging.getLogger("sim_server.results")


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


class ResultsError(OSError):
    """The results file cannot be written: one line naming the file and the cause."""


def check_results_file(path: Path) -> None:
    """ResultsError unless ``path`` is absent or a results file (its first line a run
    header): a run appends, and must never append to something else."""
    if path.is_dir():
        raise ResultsError(f"{path}: is a folder, not a results file")
    if not path.is_file():  # absent, or a device (/dev/null, /dev/full): nothing to read
        return
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
        if first and json.loads(first).get("type") != "run":
            raise ValueError
    except OSError as exc:  # the writer and hybrid-run each say what could not be done
        raise ResultsError(f"{path}: {exc.strerror or exc}") from None
    except (ValueError, AttributeError, UnicodeDecodeError):
        raise ResultsError(
            f"{path}: not a results file (its first line is not a run header)"
        ) from None


def _one_line(path: Path, exc: OSError) -> ResultsError:
    return ResultsError(f"cannot write results to {path}: {exc.strerror or exc}")


class ResultsWriter:
    """Appends a run to a results file: its header, then a line per episode attempt.

    A run that ends (cleanly or by an error) without a single episode leaves the file as it
    found it: its header is taken back (a file it created is removed). A file whose last line
    was cut (a killed writer, a full disk) gets its newline first, so the new header never
    joins the broken line; the header then says ``after_truncated_line``.

    A pipe or a device (``--results /dev/stdout | jq``, ``/dev/null``) is written the same
    lines, but nothing can be taken back there: it keeps a header that no episode followed.
    """

    def __init__(self, path: str | Path, header: dict[str, Any]) -> None:
        self.path = Path(path)
        try:
            check_results_file(self.path)
        except ResultsError as exc:
            raise ResultsError(f"cannot write results to {exc}") from None
        head = {"type": "run", **header, "provenance": provenance()}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            existed = self.path.exists()
            # Only a regular file is read: reading a FIFO would wait for its writer.
            cut = self.path.is_file() and _ends_without_newline(self.path)
        except OSError as exc:
            raise _one_line(self.path, exc) from None
        if cut:
            head["after_truncated_line"] = True
        text = ("\n" if cut else "") + json.dumps(head, separators=(",", ":")) + "\n"
        # A stop while the file is created waits until ``self._f`` holds it: raised before,
        # it would leave a file that nothing removes. Only then: opening an existing FIFO or
        # device may wait for its other end, and must stay stoppable.
        held = hold_stops() if not existed else False
        try:
            # Unbuffered: a write that fails leaves nothing in a buffer for a later flush (a
            # full disk would otherwise refuse the truncation that takes the header back).
            self._f: BinaryIO = open(self.path, "ab", buffering=0)  # noqa: SIM115
            # Only a regular file has a position to cut back to, and can be synced.
            self._regular = stat.S_ISREG(os.fstat(self._f.fileno()).st_mode)
            self._start = self._after_header = self._f.tell() if self._regular else 0
        except OSError as exc:
            release_stops(held)
            raise _one_line(self.path, exc) from None
        except BaseException:
            release_stops(held)
            raise
        self._created = not existed
        self._records = 0
        try:
            release_stops(held)  # a stop held meanwhile is raised here, and takes the file back
            self._put(text)
            self._after_header = self._f.tell() if self._regular else 0
        except BaseException:  # a failed write, or a stop in the middle of it
            self._take_back_header(len(text.encode("utf-8")))
            raise

    def write(self, record: dict[str, Any]) -> None:
        self._put(json.dumps(record, separators=(",", ":")) + "\n")
        self._records += 1

    def episode(self, result: EpisodeResult, **extra: Any) -> None:
        self.write({"type": "episode", **asdict(result), **extra})

    def close(self) -> None:
        with contextlib.suppress(OSError):  # a failed write was reported when it failed
            # No episode: take the header back, unless another writer appended since.
            size = os.fstat(self._f.fileno()).st_size
            if self._records == 0 and self._regular and size == self._after_header:
                self._f.truncate(self._start)
            else:
                self._created = False  # keep the file: it holds another writer's lines
            self._f.close()
        if self._records == 0 and self._created:
            self.path.unlink(missing_ok=True)

    def _put(self, text: str) -> None:
        data = memoryview(text.encode("utf-8"))
        try:
            while data:  # an unbuffered write may take part of it
                data = data[self._f.write(data) :]
            if self._regular:  # a pipe or device cannot be synced (EINVAL)
                os.fsync(self._f.fileno())
        except OSError as exc:
            raise _one_line(self.path, exc) from None

    def _take_back_header(self, size: int) -> None:
        """Cut what was written of a header that failed, and close: never past it, where
        another writer's lines would be."""
        with contextlib.suppress(OSError):
            if self._regular and os.fstat(self._f.fileno()).st_size <= self._start + size:
                self._f.truncate(self._start)
        self.close()


def _ends_without_newline(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return False
        f.seek(-1, os.SEEK_END)
        return f.read(1) != b"\n"


def _records(path: str | Path) -> Iterator[dict]:
    """The file's records in order. A line that is not a JSON object (a write cut short, a
    hand edit) is skipped, and said once per file on stderr unless it is a last line cut short."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.readlines()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a results file (not UTF-8 text: {exc.reason})") from None
    broken = []
    for n, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            rec = None
        if isinstance(rec, dict):
            yield rec
        elif n < len(lines) or rec is not None:  # a last line cut short is the usual kill
            broken.append(n)
    if broken:
        log.warning("%s: line(s) %s are not JSON objects; skipped", path, broken[:5])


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

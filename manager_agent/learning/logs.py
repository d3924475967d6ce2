"""A trainer's logs: one row per finished episode to JSON Lines, CSV and TensorBoard.

Why one module apart from the algorithm: the three outputs must agree on what an episode row
holds, so its fields are defined once here (:data:`EPISODE_FIELDS`) and every writer reads that
definition; and the SAC code stays about learning. Other records (e.g. a periodic greedy
evaluation) go to the JSONL log, and their numbers to TensorBoard under ``eval/``.

Resuming from a checkpoint taken after episode n drops what a killed run wrote after it (rows of
later episodes in the JSONL and CSV files; TensorBoard's ``purge_step``), so that a resumed run's
logs read as one uninterrupted run. No torch at import: TensorBoard's writer is imported only
when asked for (``manager_agent.learning`` is imported by torch-free code).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

#: The fields of an episode row, in order: (name, what it is). A field the trainer has no value
#: for in this episode (the losses before learning starts) is empty (JSON null, CSV "").
EPISODE_FIELDS: tuple[tuple[str, str], ...] = (
    ("episode", "finished training episodes so far, this one included (1, 2, ...)"),
    ("phase", "schedule phase: solo:<driver>, random or learn"),
    ("task", "the episode's task"),
    ("seed", "the simulator's seed of the episode"),
    ("outcome", "goal, collision, timeout, ..."),
    ("return", "the episodic reward R"),
    ("decisions", "the manager's decisions in the episode"),
    ("updates", "gradient steps so far"),
    ("critic_loss", "mean twin-critic loss of this episode's updates"),
    ("actor_loss", "mean actor loss of this episode's updates"),
    ("alpha_loss", "mean temperature loss of this episode's updates"),
    ("alpha", "the temperature after them"),
    ("entropy", "mean policy entropy on the sampled batches (nats)"),
    ("beta", "the replay's importance-sampling exponent"),
    ("wall_s", "seconds since training started (over resumes)"),
)
FIELD_NAMES: tuple[str, ...] = tuple(name for name, _ in EPISODE_FIELDS)
SHARE_PREFIX = "share_"  # CSV columns share_<driver>: the share of decisions given to it
_TEXT = frozenset({"phase", "task", "outcome"})  # the fields TensorBoard does not plot
_KEYS = frozenset({"episode", "seed"})


def episode_row(values: Mapping[str, Any], shares: Mapping[str, float]) -> dict[str, Any]:
    """The row of one episode: every field of :data:`EPISODE_FIELDS` in order (None where
    ``values`` has none) and ``shares`` (driver -> share of its decisions). A value under a
    name that is not a field is an error: the three logs would disagree on it."""
    unknown = sorted(set(values) - set(FIELD_NAMES))
    if unknown:
        raise ValueError(f"episode row: unknown field(s) {unknown}; fields: {list(FIELD_NAMES)}")
    return {**{k: values.get(k) for k in FIELD_NAMES}, "shares": dict(shares)}


def csv_header(drivers: list[str] | tuple[str, ...]) -> list[str]:
    return [*FIELD_NAMES, *(SHARE_PREFIX + d for d in drivers)]


def csv_cells(row: Mapping[str, Any]) -> list[str]:
    """A row as CSV cells (None as empty; floats as repr, so they read back exactly)."""
    values = [row.get(k) for k in FIELD_NAMES] + list(row["shares"].values())
    return ["" if v is None else repr(v) if isinstance(v, float) else str(v) for v in values]


def tensorboard_scalars(row: Mapping[str, Any]) -> dict[str, float]:
    """The numbers of an episode row as TensorBoard tags (``train/<field>``, ``share/<d>``)."""
    out = {
        f"train/{k}": float(v)
        for k, v in row.items()
        if k in FIELD_NAMES and k not in _TEXT | _KEYS and _number(v)
    }
    out["train/goal"] = float(row.get("outcome") == "goal")
    out.update({f"share/{d}": float(s) for d, s in row["shares"].items()})
    return out


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _rewrite(path: Path, keep_lines: list[str]) -> None:
    """Replace ``path`` by ``keep_lines`` atomically (a temporary file, then os.replace)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(keep_lines), encoding="utf-8")
    os.replace(tmp, path)


def trim_jsonl(path: Path, after: int) -> None:
    """Drop the records of episodes (and evaluations) later than ``after`` from a JSONL log."""
    if not path.exists():
        return

    def keep(line: str) -> bool:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            return False  # a line cut short by a kill
        step = rec.get("episode", rec.get("eval_after", 0)) if isinstance(rec, dict) else 0
        return not isinstance(step, int) or step <= after

    _rewrite(path, [ln for ln in path.read_text(encoding="utf-8").splitlines(True) if keep(ln)])


def trim_csv(path: Path, after: int) -> None:
    """Drop the rows of episodes later than ``after`` (and a last row cut short by a kill)."""
    if not path.exists():
        return
    lines = path.read_text(encoding="utf-8").splitlines(True)
    keep = lines[:1]
    for line in lines[1:]:
        first = line.split(",", 1)[0]
        if line.endswith("\n") and first.isdigit() and int(first) <= after:
            keep.append(line)
    _rewrite(path, keep)


def check_csv(path: Path) -> None:
    """An existing CSV log must be one of these (appending to another file would corrupt it)."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, encoding="utf-8", newline="") as f:
        header = next(csv.reader(f), [])
    if tuple(header[: len(FIELD_NAMES)]) != FIELD_NAMES:
        raise ValueError(f"csv_path {path} is not a training log of this format: use another file")


def open_tensorboard(log_dir: str | Path, purge_step: int | None = None) -> Any:
    """A ``torch.utils.tensorboard.SummaryWriter``; a one-line error if the package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise ValueError(
            "tensorboard_dir needs the tensorboard package: pip install 'hybrid-delegation[tensorboard]'"
        ) from None
    return SummaryWriter(str(log_dir), purge_step=purge_step)


class TrainingLog:
    """The JSONL, CSV and TensorBoard outputs of one trainer; each optional (None: not written).

    ``resume_after``: the episode count of the checkpoint this run resumes from; what an earlier
    run logged after it is dropped first."""

    def __init__(
        self,
        jsonl: str | Path | None = None,
        csv_path: str | Path | None = None,
        tensorboard_dir: str | Path | None = None,
        resume_after: int | None = None,
    ) -> None:
        self.csv_path = Path(csv_path) if csv_path else None
        if self.csv_path is not None:
            check_csv(self.csv_path)
        if resume_after is not None:
            if jsonl:
                trim_jsonl(Path(jsonl), resume_after)
            if self.csv_path is not None:
                trim_csv(self.csv_path, resume_after)
        purge = None if resume_after is None else resume_after + 1
        self._tb = open_tensorboard(tensorboard_dir, purge) if tensorboard_dir else None
        self._jsonl: TextIO | None = open(jsonl, "a", buffering=1) if jsonl else None  # noqa: SIM115
        self._csv: TextIO | None = None
        self._csv_writer: Any = None

    def episode(self, row: Mapping[str, Any]) -> None:
        """One finished episode's row (from :func:`episode_row`) to every output."""
        self.record(row, tensorboard=False)
        if self.csv_path is not None:
            self._csv_row(row)
        if self._tb is not None:
            for tag, value in tensorboard_scalars(row).items():
                self._tb.add_scalar(tag, value, global_step=row["episode"])

    def record(self, rec: Mapping[str, Any], tensorboard: bool = True) -> None:
        """Any other record to the JSONL log; with ``eval_after``, its numbers to TensorBoard
        as ``eval/<key>`` at that episode."""
        if self._jsonl is not None:
            self._jsonl.write(json.dumps(dict(rec)) + "\n")
        step = rec.get("eval_after")
        if tensorboard and self._tb is not None and isinstance(step, int):
            for k, v in rec.items():
                if k != "eval_after" and _number(v):
                    self._tb.add_scalar(f"eval/{k}", float(v), global_step=step)

    def check_drivers(self, drivers: list[str]) -> None:
        """Refuse, as soon as the drivers are known (before any episode), an existing CSV log
        whose columns are not this run's: found only at the first row, the error would come
        after the episode was counted and before its checkpoint."""
        if self.csv_path is None or not self.csv_path.exists():
            return
        if self.csv_path.stat().st_size == 0:
            return
        header = csv_header(drivers)
        with open(self.csv_path, encoding="utf-8", newline="") as f:
            theirs = next(csv.reader(f), [])
        if theirs != header:
            raise ValueError(
                f"csv_path {self.csv_path} has the columns {theirs}; this run writes "
                f"{header}: use another file"
            )

    def _csv_row(self, row: Mapping[str, Any]) -> None:
        assert self.csv_path is not None
        if self._csv is None:
            self.csv_path.parent.mkdir(parents=True, exist_ok=True)
            self.check_drivers(list(row["shares"]))
            fresh = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
            self._csv = open(self.csv_path, "a", encoding="utf-8", newline="", buffering=1)  # noqa: SIM115
            self._csv_writer = csv.writer(self._csv, lineterminator="\n")
            if fresh:
                self._csv_writer.writerow(csv_header(list(row["shares"])))
        self._csv_writer.writerow(csv_cells(row))

    def flush(self) -> None:
        """Everything written so far on disk (before a checkpoint: logs never lag it)."""
        for f in (self._jsonl, self._csv):
            if f is not None:
                f.flush()
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        for f in (self._jsonl, self._csv):
            if f is not None:
                f.close()
        if self._tb is not None:
            self._tb.close()
        self._jsonl = self._csv = self._tb = None

"""How the suite folder's files are written and read back: every file appears whole (written
aside, then renamed), and a damaged JSON record is a one-line error naming it, never a
traceback (a folder is resumed after crashes, kills and hand edits)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def write_atomically(path: Path, lines: list[str]) -> None:
    """``lines`` to ``path``, which appears only complete."""
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def write_json(path: Path, record: dict[str, Any]) -> None:
    write_atomically(path, [json.dumps(record, indent=1)])


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object the suite wrote; ValueError naming the file if it is anything else."""
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot be read back ({exc}); delete it to redo it") from None
    if not isinstance(value, dict):
        raise ValueError(f"{path}: not a JSON object; delete it to redo it")
    return value

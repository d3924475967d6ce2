"""A suite folder's cells read back without what differs by nature between two runs of the
same cells: what the executor and Ray tests compare (a module of its own name: a test importing
``conftest`` would get whichever folder's conftest came first)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

#: Fields that differ between two runs of the same cell by nature: what produced a results
#: file (commit, versions, platform: the same here, not on a cluster of other machines) and
#: wall times (a SAC training's log, CSV and checkpoint).
BY_NATURE = ("provenance", "wall_s")

#: A tiny suite of every control case (``{extra}``: more controls).
TINY = """
name = "tiny"
teams = ["distracted_none"]
tasks = ["left", "straight"]
controls = ["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"{extra}]
test_seeds = [0, 3]
train_seed0 = 100_000
train_episodes = 24
training_seeds = [0, 1]
oracle_budget = 300
calibration_seeds = [900_000, 900_010]
lookahead_rollouts = 4
lookahead_screen = 2
reference_processes = 2
sb3_timesteps = 300

[sac]
solo_episodes = 4
random_episodes = 4
"""

#: A team file of three drivers (not a built-in team).
THREE_DRIVERS = """
name = "three_on_a_t"
[drivers.human]
context = { kind = "night", x_tau = 20.0, y_tau = 0.3 }
glance_steps = 5
[drivers.ai]
context = { kind = "color_blind", blind_color = [200, 30, 30], p0 = 0.35 }
glance_steps = 40
[drivers.copilot]
context = { kind = "fog" }
"""


def cell_files(out: Path) -> dict[str, Any]:
    """Every file under ``out/cells`` (each file of a folder too) by relative path, read back
    without the fields of :data:`BY_NATURE`; the ``*.time.json`` records (where and how long
    each cell ran) left out."""
    files: dict[str, Any] = {}
    for path in sorted((out / "cells").rglob("*")):
        rel = path.relative_to(out / "cells").as_posix()
        if path.is_dir() or rel.endswith(".time.json"):
            continue
        if path.suffix == ".jsonl":
            files[rel] = [_drop(json.loads(line)) for line in path.read_text().splitlines()]
        elif path.suffix == ".json":
            files[rel] = json.loads(path.read_text())
        elif path.suffix == ".csv":
            rows = list(csv.DictReader(io.StringIO(path.read_text())))
            files[rel] = [_drop(r) for r in rows]
        elif path.suffix == ".pt":
            import torch

            files[rel] = _tensors(_drop(torch.load(path, weights_only=False)))
        else:
            files[rel] = path.read_bytes()
    return files


def _drop(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _drop(v) for k, v in x.items() if k not in BY_NATURE}
    if isinstance(x, list):
        return [_drop(v) for v in x]
    return x


def _tensors(x: Any) -> Any:
    """Tensors as nested lists, so that ``==`` compares their values."""
    if isinstance(x, dict):
        return {k: _tensors(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_tensors(v) for v in x]
    if hasattr(x, "tolist"):
        return x.tolist()
    return x

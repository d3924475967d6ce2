"""Where a suite's time goes: every cell that ran leaves ``cells/<team>/<cell>.time.json``
(its wall time, cores, executor and node); the profile sums them per control case.

A cell's wall time is what the cell took where it ran; cells run side by side, so the sum of
the cells (cell-minutes) exceeds the suite's wall time by the parallelism. A cell reused from
an earlier run keeps the time of the run that made it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from experiments.suite.records import read_json

#: The control cases in the order the report lists them.
CASES = (
    "solo",
    "task-best (calibration)",
    "task-best",
    "random",
    "SAC training",
    "SAC curve evaluation",
    "SAC evaluation",
    "sac-first",
    "SB3 training",
    "SB3 evaluation",
    "lookahead",
    "oracle",
)


def time_profile(out: Path, teams: list[str]) -> dict[str, Any]:
    """Per control case: cells timed, their summed wall time and core-seconds, the longest."""
    by_case: dict[str, dict[str, Any]] = {}
    for team in teams:
        for path in sorted((out / "cells" / team).glob("*.time.json")):
            rec = read_json(path)
            case = by_case.setdefault(
                rec["case"], {"cells": 0, "wall_s": 0.0, "core_s": 0.0, "longest_s": 0.0}
            )
            case["cells"] += 1
            case["wall_s"] += rec["wall_s"]
            case["core_s"] += rec["wall_s"] * rec["cores"]
            case["longest_s"] = max(case["longest_s"], rec["wall_s"])
    order = {c: i for i, c in enumerate(CASES)}
    cases = dict(sorted(by_case.items(), key=lambda kv: order.get(kv[0], len(order))))
    return {
        "cases": {
            k: {x: round(v, 3) if isinstance(v, float) else v for x, v in c.items()}
            for k, c in cases.items()
        },
        "cell_s": round(sum(c["wall_s"] for c in cases.values()), 3),
    }


def profile_lines(report: dict[str, Any]) -> list[str]:
    """The report's short table of where the time went (none for a folder without times)."""
    prof = report.get("time_profile") or {}
    cases = prof.get("cases") or {}
    if not cases:
        return []
    total = prof["cell_s"] or 1.0
    lines = [
        "## Where the time went",
        "",
        f"Cell wall times summed per control case ({prof['cell_s'] / 60:.1f} cell-minutes "
        f"in {report['wall_s'] / 60:.1f} min of wall time: cells run side by side; "
        "`cells/<team>/<cell>.time.json` has each cell's).",
        "",
        "| control case | cells | cell-minutes | share | longest cell (min) |",
        "|---|---|---|---|---|",
    ]
    for name, c in cases.items():
        lines.append(
            f"| {name} | {c['cells']} | {c['wall_s'] / 60:.2f} | {c['wall_s'] / total:.0%} "
            f"| {c['longest_s'] / 60:.2f} |"
        )
    return [*lines, ""]

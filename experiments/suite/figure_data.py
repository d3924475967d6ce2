"""What a suite figure draws, taken from the report dict: one entry per bar (a control, or a
trained family aggregated over its seeds) with its values and intervals per task. Pure: no
matplotlib here, so the choice of bars is tested without drawing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from experiments.suite.figure_style import colour, family, order_key, seed_shade

Interval = tuple[float, float | None, float | None]  # value, low, high (no interval: None)

ALL = "all"  # the report's key for every task together


@dataclass(frozen=True)
class Entry:
    """One bar (or marker) of a figure: a control, or a family aggregated over its seeds."""

    key: str  # the control's name, or the family's for an aggregate
    label: str
    colour: Any
    n_g: dict[str, Interval]
    decisions: dict[str, Interval]
    n_g_dots: dict[str, list[float]] = field(default_factory=dict)
    decision_dots: dict[str, list[float]] = field(default_factory=dict)

    @property
    def aggregate(self) -> bool:
        return bool(self.n_g_dots)


def _interval(value: Any, ci: Any) -> Interval | None:
    if not isinstance(value, int | float) or math.isnan(value):
        return None
    lo, hi = ci if isinstance(ci, list | tuple) and len(ci) == 2 else (None, None)
    return (float(value), lo, hi)


def control_entry(name: str, per: dict[str, Any], keys: list[str], shade: int = 0) -> Entry:
    """A control's bar: its n_g and decisions per task, with intervals where the analysis
    gives them (a task the report lacks is left out, not drawn as zero)."""
    n_g, dec = {}, {}
    for k in keys:
        p = per.get(k) or {}
        if (v := _interval(p.get("n_g"), p.get("ci95"))) is not None:
            n_g[k] = v
        if (v := _interval(p.get("decisions"), p.get("decisions_ci95"))) is not None:
            dec[k] = v
    return Entry(name, name, seed_shade(colour(name), shade), n_g, dec)


def aggregate_entry(fam: str, agg: dict[str, Any], controls: dict, keys: list[str]) -> Entry:
    """A family's bar: the aggregate n_g with its interval, each seed's n_g as a dot; the
    decisions bar is the mean of the seeds' (no interval is given for it), seeds as dots."""
    seeds = [s for s in agg.get("seeds", []) if s in controls]
    n_g, dots, dec, dec_dots = {}, {}, {}, {}
    for k in keys:
        a = agg.get("tasks", {}).get(k) or {}
        if (v := _interval(a.get("n_g"), a.get("ci95"))) is not None:
            n_g[k] = v
            dots[k] = [controls[s][k]["n_g"] for s in seeds if "n_g" in controls[s].get(k, {})]
        ds = [controls[s][k]["decisions"] for s in seeds if "decisions" in controls[s].get(k, {})]
        if ds:
            dec[k] = (sum(ds) / len(ds), None, None)
            dec_dots[k] = ds
    label = f"{fam}: mean of {len(seeds)} training seeds"
    return Entry(fam, label, colour(fam), n_g, dec, dots, dec_dots)


def entries(t: dict[str, Any], keys: list[str]) -> list[Entry]:
    """The team's bars in drawing order: one per control, except that the seeds of a family
    with an aggregate make one bar together (where its first seed would be)."""
    controls = t.get("controls") or {}
    aggs = t.get("aggregates") or {}
    grouped = {s: fam for fam, a in aggs.items() for s in a.get("seeds", []) if s in controls}
    out: list[Entry] = []
    drawn: set[str] = set()
    shades: dict[str, int] = {}
    for name in sorted(controls, key=order_key):
        fam = grouped.get(name)
        if fam is not None:
            if fam not in drawn:
                drawn.add(fam)
                out.append(aggregate_entry(fam, aggs[fam], controls, keys))
            continue
        shade = shades.get(family(name), 0)
        shades[family(name)] = shade + 1
        out.append(control_entry(name, controls[name], keys, shade))
    return out


def task_keys(tasks: list[str]) -> list[str]:
    """The groups of a team figure: every task, then all tasks (left out for one task, where
    it would repeat it)."""
    return [*tasks, ALL] if len(tasks) > 1 else list(tasks)

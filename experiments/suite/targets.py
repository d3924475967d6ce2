"""The suite's targets, each decided by one documented rule on the paired 95 % interval of the
difference in n_g (``experiments.stats.paired_difference_ci``), with three verdicts: met (the
interval lies above the target's threshold), not met (it lies at or below it) and undecided
(it straddles it: the sample is too small to decide). docs/statistics.md states every rule.
"""

from __future__ import annotations

from typing import Any

from experiments.stats import Verdict, all_of, verdict
from experiments.suite.spec import NON_INFERIORITY

LOOKAHEAD_SHARE = 0.90  # target: a learned manager reaches this share of the lookahead's n_g
CLEAR_GAIN = 0.05  # where the lookahead beats task-best by this, a manager must beat it too
MARGIN = f"{NON_INFERIORITY * 100:.0f} points"  # the non-inferiority margin, in words


def team_kind(team) -> str:
    """Biased: one driver is error-free; mixed: every driver has a degraded context."""
    return "biased" if any(d.context.kind == "none" for d in team.drivers) else "mixed"


def _ci(r: dict[str, Any]) -> str:
    lo, hi = r["diff_ci95"]
    return f"{r['diff']:+.3f} [{lo:+.3f}, {hi:+.3f}]"


def _why(v: Verdict, threshold: float, parts: dict[str, dict[str, Any]]) -> str:
    """Why a verdict, in words: which intervals lie where against the threshold."""
    shown = "; ".join(f"{label} {_ci(r)}" for label, r in parts.items())
    where = {
        "met": f"every interval lies above {threshold:+.3f}",
        "not met": f"an interval lies at or below {threshold:+.3f}",
        "undecided": f"an interval straddles {threshold:+.3f}: n too small to decide",
    }[v]
    return f"{where} ({shown})"


def _target(
    rule: str, threshold: float, parts: dict[str, dict[str, Any]], **extra: Any
) -> dict[str, Any]:
    v = all_of(verdict(r["diff_ci95"], threshold) for r in parts.values())
    return {
        "rule": rule,
        "verdict": v,
        "met": v == "met",
        "why": _why(v, threshold, parts),
        "threshold": threshold,
        "comparisons": [r["key"] for r in parts.values()],
        **extra,
    }


def _pair(paired: dict[str, Any], a: str, b: str, task: str) -> dict[str, Any]:
    key = f"{a} vs {b} / {task}"
    return {**paired[key], "key": key}


def targets(team, managers: list[str], by_task, paired, tasks: list[str]) -> dict[str, Any]:
    """The targets of every trained SAC manager (docs/delegation.md, docs/statistics.md)."""
    out: dict[str, Any] = {}
    for sac in [m for m in managers if m.startswith("sac")]:
        if team_kind(team) == "biased":
            free = next(f"solo-{d.name}" for d in team.drivers if d.context.kind == "none")
            parts = {t: _pair(paired, sac, free, t) for t in tasks}
            out[sac] = _target(
                f"not worse than {free} by more than {MARGIN} on any task: every task's "
                f"paired interval above {-NON_INFERIORITY:+.2f}",
                -NON_INFERIORITY,
                parts,
                worst_lower_bound=min(r["diff_ci95"][0] for r in parts.values()),
            )
        else:
            out[sac] = beats_best_solo(sac, by_task, paired, tasks)
            out.update(delegation_targets(sac, by_task, paired))
    return out


def beats_best_solo(sac: str, by_task, paired, tasks: list[str]) -> dict[str, Any]:
    """The paper's claim for a mixed team: above the best solo driver over all tasks (the
    interval above 0) and significantly worse on no task (no task's interval below 0)."""
    solos = [c for c in by_task if c.startswith("solo-")]
    best = max(solos, key=lambda c: by_task[c]["all"]["n_g"])
    overall = _pair(paired, sac, best, "all")
    per_task = {t: _pair(paired, sac, best, t) for t in tasks}
    worse = [t for t, r in per_task.items() if r["diff_ci95"][1] < 0]
    v = all_of([verdict(overall["diff_ci95"], 0.0), *(["not met"] if worse else [])])
    why = _why(verdict(overall["diff_ci95"], 0.0), 0.0, {"all tasks": overall})
    if worse:
        shown = "; ".join(f"{t} {_ci(per_task[t])}" for t in worse)
        why = f"significantly worse on {', '.join(worse)} ({shown}); {why}"
    return {
        "rule": f"beats the best solo ({best}) over all tasks (paired interval above 0) and is "
        "significantly worse on no task (no task's interval below 0)",
        "verdict": v,
        "met": v == "met",
        "why": why,
        "threshold": 0.0,
        "comparisons": [overall["key"], *(r["key"] for r in per_task.values())],
        "best_solo": best,
        "significantly_worse_on": worse,
    }


def delegation_targets(sac: str, by_task, paired) -> dict[str, Any]:
    """A mixed team's targets against the references: above the per-task choice where the
    lookahead shows a clear gain over it (else not worse than it by more than the margin), and
    at least a share of the lookahead's n_g."""
    out: dict[str, Any] = {}
    ng = {c: by_task[c]["all"]["n_g"] for c in by_task}
    if "task-best" in ng:
        clear = "lookahead" in ng and ng["lookahead"] >= ng["task-best"] + CLEAR_GAIN
        rule = (
            f"above task-best over all tasks (paired interval above 0), since the lookahead "
            f"beats it by >= {CLEAR_GAIN:.2f}"
            if clear
            else f"not worse than task-best by more than {MARGIN} over all tasks "
            f"(paired interval above {-NON_INFERIORITY:+.2f}): the lookahead gains less than "
            f"{CLEAR_GAIN:.2f} over it"
        )
        threshold = 0.0 if clear else -NON_INFERIORITY
        out[f"{sac} vs task-best"] = _target(
            rule, threshold, {"all tasks": _pair(paired, sac, "task-best", "all")}
        )
    if "lookahead" in ng:
        share = ng[sac] / ng["lookahead"] if ng["lookahead"] > 0 else 0.0
        threshold = -(1 - LOOKAHEAD_SHARE) * ng["lookahead"]
        out[f"{sac} vs lookahead"] = _target(
            f">= {LOOKAHEAD_SHARE:.0%} of the lookahead's n_g over all tasks (paired interval "
            f"of {sac} - lookahead above -{1 - LOOKAHEAD_SHARE:.2f} x its n_g = {threshold:+.3f})",
            threshold,
            {"all tasks": _pair(paired, sac, "lookahead", "all")},
            share=share,
        )
    return out

"""Analysis of a suite's cells: n_g per task with Wilson intervals, paired McNemar tests on the
same seeds, the target verdicts, and what happens within the episodes (switches, where they
happen, and SAC's gain over the per-task choice split into its first choice and its switching).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from experiments.stats import mcnemar, wilson
from experiments.suite.spec import NON_INFERIORITY, Suite
from protocol import CUE_COSTS
from sim_server.results import read_results
from sim_server.teams import load_team

LOOKAHEAD_SHARE = 0.90  # target: a learned manager reaches this share of the lookahead's n_g
CLEAR_GAIN = 0.05  # where the lookahead beats task-best by this, a manager must beat it too


def is_manager(name: str) -> bool:
    """A trained manager's cell (its first-choice variant is an analysis, not a manager)."""
    return name.startswith(("sac", "sb3")) and not name.endswith("-first")


def _outcomes(path: Path, suite: Suite) -> dict[tuple[str, int], dict]:
    _, eps = read_results(path)
    return {(e["task"], e["seed"]): e for e in eps if e["outcome"] != "aborted"}


def analyse_team(suite: Suite, team_name: str, out: Path) -> dict[str, Any]:
    team = load_team(team_name)
    cells = out / "cells" / team.name
    keys = [(t, s) for s in range(*suite.test_seeds) for t in suite.tasks]
    controls: dict[str, dict] = {}
    for path in sorted(cells.glob("*.jsonl")):
        name = path.stem
        if name.endswith(".train") or name.endswith(".log") or name == "oracle":
            continue
        controls[name] = _outcomes(path, suite)
    by_task: dict[str, dict[str, Any]] = {}
    for name, recs in controls.items():
        by_task[name] = {}
        for task in [*suite.tasks, "all"]:
            ks = [k for k in keys if task in ("all", k[0])]
            goals = [recs[k]["outcome"] == "goal" for k in ks]
            n, g = len(goals), sum(goals)
            lo, hi = wilson(g, n)
            on = {c: sum(recs[k]["onset_counts"].get(c, 0) for k in ks) / n for c in CUE_COSTS}
            by_task[name][task] = {
                "n": n,
                "n_g": g / n,
                "ci95": [lo, hi],
                "decisions": sum(len(recs[k]["decisions"]) for k in ks) / n,
                "onsets": on,
            }
    oracle_path = cells / "oracle.jsonl"
    oracle: dict[str, Any] = {}
    if oracle_path.exists():
        _, eps = read_results(oracle_path)
        recs = {(e["task"], e["seed"]): e["outcome"] for e in eps}
        for task in [*suite.tasks, "all"]:
            ks = [k for k in keys if task in ("all", k[0])]
            known = sum(recs[k] == "success" for k in ks)
            unknown = sum(recs[k] == "unknown" for k in ks)
            oracle[task] = {
                "n": len(ks),
                "lower": known / len(ks),
                "upper": (known + unknown) / len(ks),
                "unknown": unknown,
            }
    # Paired comparisons on the same seeds: every manager (and the lookahead) against each
    # solo driver, random, the per-task choice and the lookahead; each first-choice variant
    # against the per-task choice and its own manager (the decomposition).
    paired: dict[str, Any] = {}
    solos = [f"solo-{d}" for d in team.driver_names if f"solo-{d}" in controls]
    pairs = [
        (m, o)
        for m in [*filter(is_manager, controls), "lookahead"]
        for o in [*solos, "random", "task-best", "lookahead"]
        if m != o and m in controls and o in controls
    ]
    for first in [c for c in controls if c.endswith("-first")]:
        pairs += [(first, "task-best"), (first.removesuffix("-first"), first)]
    pairs = [(a, b) for a, b in pairs if a in controls and b in controls]
    for a_name, b_name in pairs:
        for task in [*suite.tasks, "all"]:
            ks = [k for k in keys if task in ("all", k[0])]
            a = [controls[a_name][k]["outcome"] == "goal" for k in ks]
            b = [controls[b_name][k]["outcome"] == "goal" for k in ks]
            paired[f"{a_name} vs {b_name} / {task}"] = mcnemar(a, b)
    return {
        "team": team.name,
        "kind": team_kind(team),
        "car_colours": car_colours(suite, team),
        "drivers": list(team.driver_names),
        "controls": by_task,
        "oracle": oracle,
        "paired": paired,
        "targets": targets(team, by_task, paired, suite),
        "within": within_episode(controls, keys),
        "decomposition": decomposition(controls, paired),
    }


def decomposition(controls: dict[str, dict], paired: dict[str, Any]) -> dict[str, Any]:
    """SAC - task-best (all tasks) = (first choice - task-best) + (SAC - first choice): what the
    trained policy's choice at the start gives, and what its switching adds."""
    out = {}
    for first in [c for c in controls if c.endswith("-first")]:
        sac = first.removesuffix("-first")
        keys = (
            f"{sac} vs task-best / all",
            f"{first} vs task-best / all",
            f"{sac} vs {first} / all",
        )
        if all(k in paired for k in keys):
            out[sac] = dict(
                zip(("total", "first_choice", "switching"), (paired[k] for k in keys), strict=True)
            )
    return out


def within_episode(controls: dict[str, dict], keys: list[tuple[str, int]]) -> dict[str, Any]:
    """For every control that delegates: switches per episode, the share of episodes with a
    switch, and where switches happen (task progress in tenths, the nearest interacting car's
    distance in 5 m bins, the decision point's cues)."""
    out: dict[str, Any] = {}
    for name, recs in controls.items():
        eps = [recs[k] for k in keys]
        points = [w for e in eps for w in e.get("switch_points", [])]
        if name.startswith("solo-") or name == "task-best" or not points:
            continue
        out[name] = {
            "switches_per_episode": sum(e["switches"] for e in eps) / len(eps),
            "episodes_with_switch": sum(e["switches"] > 0 for e in eps) / len(eps),
            "progress": _bins(min(int(w["progress"] * 10), 9) for w in points),
            "nearest_m": _bins(
                "none" if w["nearest_m"] is None else min(int(w["nearest_m"] // 5) * 5, 50)
                for w in points
            ),
            "cues": _bins("+".join(w["cues"]) or "(none)" for w in points),
            "goal_share_with_switch": _share(
                [e["outcome"] == "goal" for e in eps if e["switches"] > 0]
            ),
            "goal_share_without": _share(
                [e["outcome"] == "goal" for e in eps if e["switches"] == 0]
            ),
        }
    return out


def _bins(values) -> dict[str, int]:
    """Counts by bin: numeric bins in increasing order, then named ones ("none") by name."""

    def order(kv):
        k = kv[0]
        return (0, k, "") if isinstance(k, int | float) else (1, 0, str(k))

    return {str(k): v for k, v in sorted(Counter(values).items(), key=order)}


def _share(flags: list[bool]) -> float | None:
    return sum(flags) / len(flags) if flags else None


def car_colours(suite: Suite, team) -> str:
    """Who chose the background cars' colours, in words for the report."""
    blind = [d.name for d in team.drivers if getattr(d.context, "blind_color", None) is not None]
    if not blind:
        return "the scenario's palette (no driver is colour-blind)"
    n = team.highlighted_cars
    who = "the team's choice" if n is not None else "the scenario's default"
    n = suite.build_scenario().config.highlighted_cars if n is None else n
    return (
        f"{n} background car(s) painted in the blindness colour of {', '.join(blind)} ({who})"
        if n
        else "left as the scenario's palette draws them (the team's choice)"
    )


def team_kind(team) -> str:
    """Biased: one driver is error-free; mixed: every driver has a degraded context."""
    return "biased" if any(d.context.kind == "none" for d in team.drivers) else "mixed"


def targets(team, by_task, paired, suite: Suite) -> dict[str, Any]:
    """The suite's targets (docs/delegation.md), by paired tests on the same seeds."""
    sacs = [c for c in by_task if c.startswith("sac") and is_manager(c)]
    if not sacs:
        return {}
    out = {}
    for sac in sacs:
        if team_kind(team) == "biased":
            free = next(f"solo-{d.name}" for d in team.drivers if d.context.kind == "none")
            worst = min(paired[f"{sac} vs {free} / {t}"]["diff_ci95"][0] for t in suite.tasks)
            ok = all(
                paired[f"{sac} vs {free} / {t}"]["diff_ci95"][0] >= -NON_INFERIORITY
                for t in suite.tasks
            )
            out[sac] = {
                "rule": f"not worse than {free} by more than {NON_INFERIORITY:.0%} on any task "
                "(lower 95 % bound of the paired difference)",
                "met": ok,
                "worst_lower_bound": worst,
            }
        else:
            solos = [c for c in by_task if c.startswith("solo-")]
            best = max(solos, key=lambda c: by_task[c]["all"]["n_g"])
            beats = by_task[sac]["all"]["n_g"] > by_task[best]["all"]["n_g"]
            sig_worse = [
                t
                for t in suite.tasks
                if paired[f"{sac} vs {best} / {t}"]["p_value"] < 0.05
                and paired[f"{sac} vs {best} / {t}"]["diff"] < 0
            ]
            out[sac] = {
                "rule": f"beats the best solo ({best}) over all tasks and is not "
                "significantly worse (McNemar p < 0.05) on any task",
                "met": beats and not sig_worse,
                "best_solo": best,
                "significantly_worse_on": sig_worse,
            }
            out.update(delegation_targets(sac, by_task, paired))
    return out


def delegation_targets(sac: str, by_task, paired) -> dict[str, Any]:
    """A mixed team's targets against the references: above the per-task choice (significantly
    so where the lookahead shows a clear gain over it) and near the lookahead."""
    out: dict[str, Any] = {}
    ng = {c: by_task[c]["all"]["n_g"] for c in by_task}
    if "task-best" in ng:
        vs = paired[f"{sac} vs task-best / all"]
        clear = "lookahead" in ng and ng["lookahead"] >= ng["task-best"] + CLEAR_GAIN
        sig = vs["diff"] > 0 and vs["p_value"] < 0.05
        out[f"{sac} vs task-best"] = {
            "rule": (
                f"significantly above task-best (McNemar p < 0.05, all tasks), since the "
                f"lookahead beats it by >= {CLEAR_GAIN:.2f}"
                if clear
                else "above task-best over all tasks"
            ),
            "met": sig if clear else vs["diff"] > 0,
            "diff": vs["diff"],
            "p_value": vs["p_value"],
        }
    if "lookahead" in ng:
        share = ng[sac] / ng["lookahead"] if ng["lookahead"] > 0 else 0.0
        out[f"{sac} vs lookahead"] = {
            "rule": f">= {LOOKAHEAD_SHARE:.0%} of the lookahead's n_g (all tasks)",
            "met": share >= LOOKAHEAD_SHARE,
            "share": share,
        }
    return out

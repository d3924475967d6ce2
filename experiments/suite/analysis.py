"""Analysis of a suite's cells: n_g per task with Wilson intervals, mean decisions with t
intervals, paired exact McNemar tests on the same seeds with Benjamini-Hochberg q-values, the
mean over training seeds with a bootstrap interval, the target verdicts (``targets``), and what
happens within the episodes (switches, where they happen, and SAC's gain over the per-task
choice split into its first choice and its switching). docs/statistics.md gives the methods.
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from experiments.stats import bh_q_values, mcnemar, mean_ci, seeds_bootstrap_ci, wilson
from experiments.suite.curves import team_curves
from experiments.suite.spec import Suite
from experiments.suite.targets import targets, team_kind
from protocol import CUE_COSTS
from sim_server.results import read_results
from sim_server.teams import load_team

SEEDED = re.compile(r"^(?P<algo>[a-z0-9]+)-s(?P<seed>\d+)(?P<variant>-first)?$")  # sac-s0-first


def is_manager(name: str) -> bool:
    """A trained manager's cell (its first-choice variant is an analysis, not a manager)."""
    return name.startswith(("sac", "sb3")) and not name.endswith("-first")


def _outcomes(path: Path, suite: Suite) -> dict[tuple[str, int], dict]:
    _, eps = read_results(path)
    return {(e["task"], e["seed"]): e for e in eps if e["outcome"] != "aborted"}


def analyse_team(suite: Suite, team_name: str, out: Path) -> dict[str, Any]:
    """Everything the report and the figures show of one team, from its cells' results files
    (the per-seed controls, their aggregates, the paired tests, the targets, ...)."""
    team = load_team(team_name)
    cells = out / "cells" / team.name
    keys = [(t, s) for s in range(*suite.test_seeds) for t in suite.tasks]
    controls: dict[str, dict] = {}
    for path in sorted(cells.glob("*.jsonl")):
        name = path.stem
        if name.endswith(".train") or name.endswith(".log") or name == "oracle":
            continue
        controls[name] = _outcomes(path, suite)
    by_task = {name: per_task(recs, keys, suite.tasks) for name, recs in controls.items()}
    paired = paired_tests(team, controls, keys, suite.tasks)
    managers = [c for c in by_task if is_manager(c)]
    decided = targets(team, managers, by_task, paired, suite.tasks)
    return {
        "team": team.name,
        "kind": team_kind(team),
        "car_colours": car_colours(suite, team),
        "drivers": list(team.driver_names),
        "controls": by_task,
        "aggregates": aggregates(controls, keys, suite.tasks),
        "oracle": oracle_bounds(cells / "oracle.jsonl", keys, suite.tasks),
        "paired": paired,
        "targets": decided,
        "multiplicity": {
            "comparisons": len(paired),
            "method": "Benjamini-Hochberg",
            "targets": sorted({k for v in decided.values() for k in v["comparisons"]}),
        },
        "within": within_episode(controls, keys),
        "decomposition": decomposition(controls, paired),
        "curves": team_curves(cells),
    }


def _task_keys(keys: list[tuple[str, int]], task: str) -> list[tuple[str, int]]:
    return [k for k in keys if task in ("all", k[0])]


def per_task(recs: dict, keys: list[tuple[str, int]], tasks: list[str]) -> dict[str, Any]:
    """One control's row: per task and over all tasks, n_g with its Wilson interval, mean
    decisions per episode with its t interval, mean cue onsets per episode."""
    out: dict[str, Any] = {}
    for task in [*tasks, "all"]:
        ks = _task_keys(keys, task)
        goals = [recs[k]["outcome"] == "goal" for k in ks]
        n, g = len(goals), sum(goals)
        decisions = [len(recs[k]["decisions"]) for k in ks]
        out[task] = {
            "n": n,
            "n_g": g / n,
            "ci95": list(wilson(g, n)),
            "decisions": sum(decisions) / n,
            "decisions_ci95": list(mean_ci(decisions)),
            "onsets": {
                c: sum(recs[k]["onset_counts"].get(c, 0) for k in ks) / n for c in CUE_COSTS
            },
        }
    return out


def oracle_bounds(path: Path, keys: list[tuple[str, int]], tasks: list[str]) -> dict[str, Any]:
    """The oracle's bounds per task: known successes, and known plus unknown ones, over N."""
    if not path.exists():
        return {}
    _, eps = read_results(path)
    recs = {(e["task"], e["seed"]): e["outcome"] for e in eps}
    out = {}
    for task in [*tasks, "all"]:
        ks = _task_keys(keys, task)
        known = sum(recs[k] == "success" for k in ks)
        unknown = sum(recs[k] == "unknown" for k in ks)
        out[task] = {
            "n": len(ks),
            "lower": known / len(ks),
            "upper": (known + unknown) / len(ks),
            "unknown": unknown,
        }
    return out


def paired_tests(team, controls: dict[str, dict], keys, tasks: list[str]) -> dict[str, Any]:
    """Paired comparisons on the same seeds: every manager (and the lookahead) against each
    solo driver, random, the per-task choice and the lookahead; each first-choice variant
    against the per-task choice and its own manager (the decomposition). Every comparison gets
    its Benjamini-Hochberg q-value within the team's family of comparisons."""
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
    paired: dict[str, Any] = {}
    for a_name, b_name in pairs:
        for task in [*tasks, "all"]:
            ks = _task_keys(keys, task)
            a = [controls[a_name][k]["outcome"] == "goal" for k in ks]
            b = [controls[b_name][k]["outcome"] == "goal" for k in ks]
            paired[f"{a_name} vs {b_name} / {task}"] = mcnemar(a, b)
    qs = bh_q_values([r["p_value"] for r in paired.values()])
    for r, q in zip(paired.values(), qs, strict=True):
        r["q_value"] = q
    return paired


def seed_families(names: list[str]) -> dict[str, list[str]]:
    """Controls trained on several seeds, by family: {"sac": ["sac-s0", "sac-s1"],
    "sac-first": [...]}, in seed order; only families with at least two seeds."""
    fams: dict[str, list[tuple[int, str]]] = {}
    for name in names:
        m = SEEDED.match(name)
        if m:
            fam = m["algo"] + (m["variant"] or "")
            fams.setdefault(fam, []).append((int(m["seed"]), name))
    return {f: [n for _, n in sorted(v)] for f, v in fams.items() if len(v) >= 2}


def aggregates(controls: dict[str, dict], keys, tasks: list[str]) -> dict[str, Any]:
    """Per family of seeded controls: the mean n_g over its training seeds, per task and over
    all tasks, with a bootstrap interval over seeds and test episodes (stratified by task)."""
    out: dict[str, Any] = {}
    for fam, seeds in seed_families(list(controls)).items():
        blocks = {
            t: np.array(
                [[controls[s][k]["outcome"] == "goal" for k in _task_keys(keys, t)] for s in seeds]
            )
            for t in tasks
        }
        per: dict[str, Any] = {}
        for task in [*tasks, "all"]:
            n_g, ci = seeds_bootstrap_ci(list(blocks.values()) if task == "all" else [blocks[task]])
            per[task] = {"n_g": n_g, "ci95": list(ci)}
        out[fam] = {"seeds": seeds, "tasks": per}
    return out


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
    distance in 5 m bins, the decision point's cues). A control that never switches is
    listed with 0: a manager that does not delegate within the episode is a result to see.
    Left out: solo drivers, task-best and ``-first`` cells, which cannot switch."""
    out: dict[str, Any] = {}
    for name, recs in controls.items():
        if name.startswith("solo-") or name == "task-best" or name.endswith("-first"):
            continue
        eps = [recs[k] for k in keys]
        points = [w for e in eps for w in e.get("switch_points", [])]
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
        else f"left as the scenario's palette draws them ({who})"
    )

"""The suite's report: ``results.md`` (tables, paired tests with q-values, target verdicts,
means over training seeds, what happens within the episodes). Its figures are drawn by
``experiments.suite.figures``; docs/statistics.md explains every number."""

from __future__ import annotations

import json
from typing import Any

from experiments.stats import CONFIDENCE
from experiments.suite.curves import curve_lines
from experiments.suite.profile import profile_lines
from protocol import CUE_COSTS
from sim_server.episodes import ScenarioConfig

VERDICT_WORDS = {"met": "met", "not met": "NOT met", "undecided": "undecided"}

MULTIPLICITY_NOTE = (
    "Multiplicity: the comparisons marked **(target)** decide the targets below; they and "
    "their rules were declared before the runs (docs/delegation.md, docs/statistics.md), each "
    "target is one claim at the 5 % level, and a target over several tasks must hold on "
    "every task (an intersection-union test, which needs no correction). Every other "
    "comparison is exploratory: read it with its q-value, the Benjamini-Hochberg adjusted p "
    "over all of this team's paired comparisons (a false discovery rate of 5 % when "
    "q < 0.05), not with its raw p."
)

MULTIPLICITY_NOTE_NO_TARGET = (
    "Multiplicity: no target is decided here, so every comparison is exploratory: read it with "
    "its q-value (Benjamini-Hochberg over this team's paired comparisons), not its raw p."
)


def markdown(report: dict[str, Any]) -> str:
    suite = report["suite"]
    lines = [
        f"# Suite `{suite['name']}`",
        "",
        f"Test seeds {suite['test_seeds'][0]}..{suite['test_seeds'][1] - 1} per task "
        f"(the same for every control case); n_g with 95 % Wilson intervals; decisions = "
        "the manager's decisions per episode (solo: the would-be interventions); onsets per "
        "episode. Oracle: bounds [known / N, (known + unknown) / N]; `/oracle` = n_g over the "
        "oracle's upper and lower bound. A **bold** family row (e.g. **sac**) is the mean "
        "over its training seeds with a 95 % bootstrap interval over seeds and test episodes. "
        "Targets are met, NOT met, or undecided (the interval straddles the threshold: too "
        "few episodes to decide); docs/statistics.md gives every method. "
        f"Wall time {report['wall_s'] / 60:.1f} min"
        f" ({report.get('invocations', 1)} invocation(s) of the command).",
        "",
        "![summary](figures/summary.png)",
        "",
    ]
    rule = suite.get("asking_rule", "every_step")
    lines += [
        f"Asking rule: `{rule}`"
        + (" (the paper's)" if rule == "every_step" else "")
        + (
            "; the observation includes the drivers' detections (beyond the paper's "
            "external-observation assumption)."
            if suite.get("observe_detections")
            else "; the observation is the paper's (no driver detections)."
        ),
        "",
    ]
    lines += scenario_lines(suite.get("scenario"))
    for t in report["teams"]:
        lines += [f"## {t['team']} ({t['kind']}: {', '.join(t['drivers'])})", ""]
        if "car_colours" in t:
            lines += [f"Car colours: {t['car_colours']}.", ""]
        tasks = suite["tasks"]
        lines.append(
            "| control | "
            + " | ".join(f"{x} n_g" for x in [*tasks, "all"])
            + " | decisions/ep | "
            + "".join(f"{c}/ep | " for c in CUE_COSTS)
            + "/oracle (all) |"
        )
        lines.append("|---|" + "---|" * (len(tasks) + 3 + len(CUE_COSTS)))
        lines += control_rows(t, tasks)
        if t["oracle"]:
            cells = [
                f"[{t['oracle'][x]['lower']:.3f}, {t['oracle'][x]['upper']:.3f}]"
                for x in [*tasks, "all"]
            ]
            lines.append("| oracle | " + " | ".join(cells) + " | | | | |")
        lines += ["", *paired_lines(t), "", *target_lines(t), "", *within_lines(t)]
        lines += ["", *curve_lines(t)] if t.get("curves") else []
        lines.append("")
        lines.append(f"![n_g]({'figures/' + t['team'] + '.png'})")
        if t.get("within"):
            lines.append(f"![within]({'figures/' + t['team'] + '-within.png'})")
        if t.get("curves"):
            lines.append(f"![learning curve]({'figures/' + t['team'] + '-curve.png'})")
        lines.append("")
    lines += profile_lines(report)
    return "\n".join(lines)


def scenario_lines(scenario: dict[str, Any] | None) -> list[str]:
    """Every scenario setting that differs from ``ScenarioConfig``'s default, by name."""
    default = ScenarioConfig().to_mapping()
    changed = {k: v for k, v in (scenario or {}).items() if default.get(k) != v}
    if not changed:
        return []
    named = ", ".join(f"`{k} = {json.dumps(v)}`" for k, v in changed.items())
    return [f"Scenario: {named}; every other setting is the default (docs/simulator.md).", ""]


def _ng(x: dict[str, Any]) -> str:
    return f"{x['n_g']:.3f} [{x['ci95'][0]:.2f}, {x['ci95'][1]:.2f}]"


def control_rows(t: dict[str, Any], tasks: list[str]) -> list[str]:
    """One row per control case; after the last row of a family's seeds, one row of the
    family's mean over its training seeds with its bootstrap interval."""
    orc = t["oracle"].get("all")
    order = list(t["controls"])
    last_seed = {
        max(v["seeds"], key=order.index): fam for fam, v in t.get("aggregates", {}).items()
    }
    rows = []
    for name, per in t["controls"].items():
        a = per["all"]
        frac = (
            f"{a['n_g'] / orc['upper']:.2f}–{a['n_g'] / orc['lower']:.2f}"
            if orc and orc["lower"] > 0
            else ""
        )
        rows.append(
            f"| {name} | "
            + " | ".join(_ng(per[x]) for x in [*tasks, "all"])
            + f" | {a['decisions']:.2f} | "
            + "".join(f"{a['onsets'][c]:.2f} | " for c in CUE_COSTS)
            + f"{frac} |"
        )
        if name in last_seed:
            rows.append(aggregate_row(t, last_seed[name], tasks))
    return rows


def aggregate_row(t: dict[str, Any], fam: str, tasks: list[str]) -> str:
    """The family's row: n_g averaged over its seeds [bootstrap interval], and the seeds' mean
    decisions and onsets per episode."""
    agg = t["aggregates"][fam]
    seeds = [t["controls"][s]["all"] for s in agg["seeds"]]
    decisions = sum(a["decisions"] for a in seeds) / len(seeds)
    onsets = {c: sum(a["onsets"][c] for a in seeds) / len(seeds) for c in CUE_COSTS}
    return (
        f"| **{fam}** (mean of {len(seeds)} seeds, bootstrap) | "
        + " | ".join(_ng(agg["tasks"][x]) for x in [*tasks, "all"])
        + f" | {decisions:.2f} | "
        + "".join(f"{onsets[c]:.2f} | " for c in CUE_COSTS)
        + " |"
    )


def paired_lines(t: dict[str, Any]) -> list[str]:
    """Every paired comparison with its interval, exact p and Benjamini-Hochberg q."""
    declared = set(t.get("multiplicity", {}).get("targets", []))
    lines = [
        f"Paired (same seeds): difference in n_g [{CONFIDENCE * 100:.0f} % interval, exact, "
        "agreeing with the test], exact McNemar p, Benjamini-Hochberg q over this team's "
        f"{len(t['paired'])} paired comparisons (docs/statistics.md).",
        "",
    ]
    for key, r in t["paired"].items():
        q = f", q = {r['q_value']:.3g}" if "q_value" in r else ""
        mark = " **(target)**" if key in declared else ""
        lines.append(f"- {key}:{mark} {_ci(r)}{q} ({r['a_only']} vs {r['b_only']} discordant)")
    note = MULTIPLICITY_NOTE if declared else MULTIPLICITY_NOTE_NO_TARGET
    return [*lines, "", note]


def target_lines(t: dict[str, Any]) -> list[str]:
    """Each target's rule, verdict and why (the intervals against the threshold)."""
    lines = []
    for sac, v in t["targets"].items():
        word = VERDICT_WORDS[v.get("verdict", "met" if v["met"] else "not met")]
        why = f": {v['why']}" if "why" in v else ""
        lines.append(f"- **target** ({sac}): {v['rule']}: **{word}**{why}")
    return lines


def _ci(r: dict[str, Any]) -> str:
    return (
        f"{r['diff']:+.3f} [{r['diff_ci95'][0]:+.3f}, {r['diff_ci95'][1]:+.3f}], "
        f"p = {r['p_value']:.3g}"
    )


def within_lines(t: dict[str, Any]) -> list[str]:
    """Switches per episode and where they happen; the decomposition of SAC - task-best."""
    lines: list[str] = []
    if t.get("within"):
        lines += [
            "Within the episode (test seeds, all tasks): switches of driver, and where they "
            "happen (task progress in tenths; the nearest interacting car's distance, 5 m bins).",
            "",
            "| control | switches/ep | episodes with a switch | n_g with / without | "
            "progress of switches | nearest car (m) | cues at switches |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, w in t["within"].items():
            shares = "/".join(
                "–" if x is None else f"{x:.2f}"
                for x in (w["goal_share_with_switch"], w["goal_share_without"])
            )
            lines.append(
                f"| {name} | {w['switches_per_episode']:.2f} | {w['episodes_with_switch']:.2f} | "
                f"{shares} | {_hist(w['progress'])} | {_hist(w['nearest_m'])} | "
                f"{_hist(w['cues'])} |"
            )
        lines.append("")
    for sac, d in t.get("decomposition", {}).items():
        lines.append(
            f"- **decomposition** ({sac} − task-best, all tasks): {_ci(d['total'])} = first "
            f"choice kept all episode {_ci(d['first_choice'])} + switching "
            f"{_ci(d['switching'])}"
        )
    return lines


def _hist(bins: dict[str, int]) -> str:
    return ", ".join(f"{k}: {v}" for k, v in bins.items())

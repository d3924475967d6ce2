"""The suite's report: ``results.md`` (tables, paired tests, targets, what happens within the
episodes). Its figures are drawn by ``experiments.suite.figures``."""

from __future__ import annotations

from typing import Any

from protocol import CUE_COSTS
from sim_server.episodes import ScenarioConfig


def markdown(report: dict[str, Any]) -> str:
    suite = report["suite"]
    lines = [
        f"# Suite `{suite['name']}`",
        "",
        f"Test seeds {suite['test_seeds'][0]}..{suite['test_seeds'][1] - 1} per task "
        f"(the same for every control case); n_g with 95 % Wilson intervals; decisions = "
        "the manager's decisions per episode (solo: the would-be interventions); onsets per "
        "episode. Oracle: bounds [known / N, (known + unknown) / N]; `/oracle` = n_g over the "
        f"oracle's upper and lower bound. Wall time {report['wall_s'] / 60:.1f} min"
        f" ({report.get('invocations', 1)} invocation(s) of the command).",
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
    scenario = suite.get("scenario")
    if scenario and scenario != ScenarioConfig().to_mapping():
        lines += [
            f"Scenario: map `{scenario['map']}` with options {scenario['map_options']}, the team "
            f"from arm {scenario['team_arm']} (every setting is in results.json).",
            "",
        ]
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
        orc = t["oracle"].get("all")
        for name, per in t["controls"].items():
            cells = [
                f"{per[x]['n_g']:.3f} [{per[x]['ci95'][0]:.2f}, {per[x]['ci95'][1]:.2f}]"
                for x in [*tasks, "all"]
            ]
            a = per["all"]
            frac = (
                f"{a['n_g'] / orc['upper']:.2f}–{a['n_g'] / orc['lower']:.2f}"
                if orc and orc["lower"] > 0
                else ""
            )
            lines.append(
                f"| {name} | "
                + " | ".join(cells)
                + f" | {a['decisions']:.2f} | "
                + "".join(f"{a['onsets'][c]:.2f} | " for c in CUE_COSTS)
                + f"{frac} |"
            )
        if t["oracle"]:
            cells = [
                f"[{t['oracle'][x]['lower']:.3f}, {t['oracle'][x]['upper']:.3f}]"
                for x in [*tasks, "all"]
            ]
            lines.append("| oracle | " + " | ".join(cells) + " | | | | |")
        lines += ["", "Paired (same seeds, exact McNemar): difference in n_g [95 % CI], p", ""]
        for key, r in t["paired"].items():
            lines.append(
                f"- {key}: {r['diff']:+.3f} [{r['diff_ci95'][0]:+.3f}, {r['diff_ci95'][1]:+.3f}], "
                f"p = {r['p_value']:.3g} ({r['a_only']} vs {r['b_only']} discordant)"
            )
        for sac, v in t["targets"].items():
            lines.append(
                f"- **target** ({sac}): {v['rule']}: **{'met' if v['met'] else 'NOT met'}**"
            )
        lines += ["", *within_lines(t)]
        lines.append("")
        lines.append(f"![n_g]({'figures/' + t['team'] + '.png'})")
        if t.get("within"):
            lines.append(f"![within]({'figures/' + t['team'] + '-within.png'})")
        lines.append("")
    return "\n".join(lines)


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

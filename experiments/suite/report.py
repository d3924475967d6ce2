"""The suite's report: ``results.md`` (tables, paired tests, targets, what happens within the
episodes) and ``figures/`` (n_g per task and control; switches and the decomposition)."""

from __future__ import annotations

from pathlib import Path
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


def figures(report: dict[str, Any], out: Path) -> None:
    """Grouped bars of n_g per task with Wilson error bars, and decisions per episode."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("hybrid-suite: matplotlib is not installed; no figures (pip install '.[plots]')")
        return
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    tasks = report["suite"]["tasks"]
    for t in report["teams"]:
        names = list(t["controls"])
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
        width = 0.8 / (len(names) + (1 if t["oracle"] else 0))
        for i, name in enumerate(names):
            per = t["controls"][name]
            xs = [k + i * width for k in range(len(tasks))]
            ys = [per[x]["n_g"] for x in tasks]
            err = [
                [max(0.0, y - per[x]["ci95"][0]) for x, y in zip(tasks, ys, strict=True)],
                [max(0.0, per[x]["ci95"][1] - y) for x, y in zip(tasks, ys, strict=True)],
            ]
            ax1.bar(xs, ys, width, yerr=err, capsize=2, label=name)
            ax2.bar(xs, [per[x]["decisions"] for x in tasks], width, label=name)
        if t["oracle"]:
            i = len(names)
            xs = [k + i * width for k in range(len(tasks))]
            lo = [t["oracle"][x]["lower"] for x in tasks]
            hi = [t["oracle"][x]["upper"] for x in tasks]
            ax1.bar(xs, lo, width, color="lightgrey", edgecolor="black", label="oracle (lower)")
            ax1.bar(
                xs,
                [h - lo_ for h, lo_ in zip(hi, lo, strict=True)],
                width,
                bottom=lo,
                color="white",
                edgecolor="black",
                hatch="//",
                label="oracle (unknown)",
            )
        for ax, title, ylabel in (
            (ax1, "n_g (95 % Wilson)", "share of episodes reaching the goal"),
            (ax2, "decisions per episode", "manager decisions per episode"),
        ):
            ax.set_xticks([k + 0.4 - width / 2 for k in range(len(tasks))], tasks)
            ax.set_title(f"{t['team']}: {title}")
            ax.set_xlabel("task")
            ax.set_ylabel(ylabel)
        ax1.set_ylim(0, 1.05)
        fig.legend(*ax1.get_legend_handles_labels(), loc="center right", fontsize=8)
        fig.tight_layout(rect=(0, 0, 0.84, 1))
        fig.savefig(figdir / f"{t['team']}.png", dpi=150)
        plt.close(fig)
        if t.get("within"):
            within_figure(plt, t, figdir / f"{t['team']}-within.png")


def within_figure(plt, t: dict[str, Any], path: Path) -> None:
    """Where switches happen (task progress), and the decomposition of SAC - task-best."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    names = list(t["within"])
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        bins = t["within"][name]["progress"]
        total = sum(bins.values())
        ys = [bins.get(str(b), 0) / total for b in range(10)]
        ax1.bar([b + i * width for b in range(10)], ys, width, label=name)
    ax1.set_xticks([b + 0.4 - width / 2 for b in range(10)], [f"{b / 10:.1f}" for b in range(10)])
    ax1.set_xlabel("task progress at the switch (fraction of the way to the goal)")
    ax1.set_ylabel("share of switches")
    ax1.set_title(f"{t['team']}: where switches happen")
    ax1.legend(fontsize=8)
    rows = [
        (f"{sac}: {part}", d[key])
        for sac, d in t.get("decomposition", {}).items()
        for part, key in (
            ("total", "total"),
            ("first choice", "first_choice"),
            ("switching", "switching"),
        )
    ]
    if rows:
        ys = [r["diff"] for _, r in rows]
        err = [
            [y - r["diff_ci95"][0] for y, (_, r) in zip(ys, rows, strict=True)],
            [r["diff_ci95"][1] - y for y, (_, r) in zip(ys, rows, strict=True)],
        ]
        ax2.barh(range(len(rows)), ys, xerr=err, capsize=3, color="tab:blue")
        ax2.set_yticks(range(len(rows)), [n for n, _ in rows])
        ax2.axvline(0.0, color="black", linewidth=0.8)
        ax2.invert_yaxis()
        ax2.set_xlabel("paired difference in n_g (95 % CI), all tasks")
        ax2.set_title("SAC − task-best = first choice + switching")
    else:
        ax2.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)

"""The suite's figures, in ``figures/``: n_g per task and control with their intervals and
decisions per episode; where switches happen and the decomposition of SAC - task-best."""

from __future__ import annotations

from pathlib import Path
from typing import Any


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

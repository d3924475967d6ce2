"""The suite's figures, in ``figures/``, each as PNG (300 dpi), PDF and SVG with the same stem:

- ``<team>``: n_g per task (and over all tasks) for every control with its interval, the
  oracle's bounds beside them, and the manager's decisions per episode;
- ``<team>-within``: where the switches of driver happen, and SAC - task-best split into its
  first choice and its switching;
- ``summary``: every team in one figure, n_g over all tasks per control with the oracle's band.

A manager trained on several seeds is drawn as ONE bar (the aggregate the analysis computes,
with its interval) with each seed's n_g as a dot on it; without an aggregate, a bar per seed.
The pieces beside this module: ``figure_data`` (which bars, from the report), ``figure_legend``
(legends below the axes, naming every mark, so they never hide data) and ``figure_style`` (one
colour per control in every figure, print fonts, the three formats).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from experiments.suite.curves import curve_figure
from experiments.suite.figure_data import ALL, Entry, Interval, entries, task_keys
from experiments.suite.figure_legend import SUMMARY_SEED_DOT_LABEL, legend_below, legend_handles
from experiments.suite.figure_style import (
    ORACLE_EDGE,
    ORACLE_HATCH,
    ORACLE_KNOWN,
    PRINT_WIDTH_IN,
    RC,
    colour,
    family,
    order_key,
    save,
    seed_shade,
)

ROW_IN = 0.085  # the summary's height per control row, inches (10+ teams fit a page)
LEGEND_ROW_IN = 0.17  # a legend row's height, inches
NAME_WIDTH = 24  # characters of a team name per line in the summary


def _yerr(values: list[Interval]) -> list[list[float]] | None:
    if not any(lo is not None for _, lo, _ in values):
        return None
    return [
        [0.0 if lo is None else max(0.0, y - lo) for y, lo, _ in values],
        [0.0 if hi is None else max(0.0, hi - y) for y, _, hi in values],
    ]


def bar_panel(ax, ents: list[Entry], keys: list[str], which: str, oracle: dict | None) -> None:
    """Grouped bars, a group per task: each entry's value with its interval and its seeds'
    dots; the oracle's lower bound and undecided band as the last bar of each group."""
    n_bars = len(ents) + (1 if oracle else 0)
    width = 0.8 / max(n_bars, 1)
    for i, e in enumerate(ents):
        values = getattr(e, which)
        dots = e.n_g_dots if which == "n_g" else e.decision_dots
        ks = [k for k in keys if k in values]
        xs = [keys.index(k) - 0.4 + (i + 0.5) * width for k in ks]
        vs = [values[k] for k in ks]
        ax.bar(
            xs, [v[0] for v in vs], width, color=e.colour, edgecolor="white", lw=0.4, label=e.key
        )
        if (err := _yerr(vs)) is not None:
            ax.errorbar(
                xs,
                [v[0] for v in vs],
                yerr=err,
                fmt="none",
                ecolor="black",
                elinewidth=0.8,
                capsize=1.5,
            )
        for x, k in zip(xs, ks, strict=True):
            pts = dots.get(k, [])
            offs = [(j - (len(pts) - 1) / 2) * width / max(len(pts), 2) for j in range(len(pts))]
            ax.scatter(
                [x + o for o in offs],
                pts,
                s=9,
                c="white",
                edgecolors="black",
                linewidths=0.6,
                zorder=3,
            )
    if oracle:
        ks = [k for k in keys if k in oracle]
        xs = [keys.index(k) - 0.4 + (n_bars - 0.5) * width for k in ks]
        lo = [oracle[k]["lower"] for k in ks]
        hi = [oracle[k]["upper"] for k in ks]
        ax.bar(xs, lo, width, color=ORACLE_KNOWN, edgecolor=ORACLE_EDGE, lw=0.5, label="oracle")
        ax.bar(
            xs,
            [h - low for h, low in zip(hi, lo, strict=True)],
            width,
            bottom=lo,
            color="white",
            edgecolor=ORACLE_EDGE,
            lw=0.5,
            hatch=ORACLE_HATCH,
            label="oracle-unknown",
        )
    ax.set_xticks(range(len(keys)), ["all tasks" if k == ALL else k for k in keys])
    ax.set_xlim(-0.5, len(keys) - 0.5)
    if ALL in keys and len(keys) > 1:
        ax.axvline(len(keys) - 1.5, color="0.6", lw=0.6, ls=":")


def _n_per_task(t: dict[str, Any], tasks: list[str]) -> str:
    ns = {
        p[k]["n"] for p in (t.get("controls") or {}).values() for k in tasks if "n" in p.get(k, {})
    }
    return f"{min(ns)} test episodes per task" if len(ns) == 1 else "test episodes"


def team_figure(plt, t: dict[str, Any], tasks: list[str]):
    """n_g per task for every control with its interval and the oracle's bounds (left), and
    the decisions per episode (right)."""
    keys = task_keys(tasks)
    ents = entries(t, keys)
    oracle = t.get("oracle") or {}
    fig, (ax1, ax2) = plt.subplots(
        1, 2, figsize=(PRINT_WIDTH_IN, 3.9), layout="constrained", width_ratios=(3, 2)
    )
    bar_panel(ax1, ents, keys, "n_g", oracle)
    dec_ents = [e for e in ents if e.decisions]
    bar_panel(ax2, dec_ents, keys, "decisions", None)
    ax1.set_ylim(0, 1.04)
    ax1.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    ax1.set_ylabel("n_g: share of episodes reaching the goal")
    ax1.set_title("Goal rate per task")
    ax2.set_ylabel("manager decisions per episode (mean)")
    ax2.set_title("Decisions per episode\n(solo drivers: the would-be interventions)")
    ax2.set_ylim(bottom=0)
    for ax in (ax1, ax2):
        ax.set_xlabel("task")
        ax.grid(axis="y", color="0.9", lw=0.5)
        ax.set_axisbelow(True)
    if not ents and not oracle:
        for ax in (ax1, ax2):
            ax.text(0.5, 0.5, "no control cases in the report", ha="center", transform=ax.transAxes)
    fig.suptitle(
        f"{t.get('team', '?')} ({t.get('kind', '?')} team), {_n_per_task(t, tasks)}", fontsize=9.5
    )
    decisions_ci = any(v[1] is not None for e in dec_ents for v in e.decisions.values())
    legend_below(fig, legend_handles(ents, "bars" if oracle else None, decisions_ci))
    return fig


def _decomposition_rows(t: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return [
        (f"{sac}: {part}", d[key])
        for sac, d in (t.get("decomposition") or {}).items()
        for part, key in (
            ("total", "total"),
            ("first choice", "first_choice"),
            ("switching", "switching"),
        )
        if key in d
    ]


def _seed_colour(name: str, names: list[str]) -> tuple[float, float, float]:
    """The control's colour, lightened by its rank among the names of its family drawn
    beside it, so that two seeds of one manager tell apart."""
    same = [n for n in names if family(n) == family(name)]
    return seed_shade(colour(name), same.index(name))


def within_figure(plt, t: dict[str, Any]):
    """Where switches happen (task progress) and, where the suite ran SAC frozen after its first
    choice, SAC - task-best split into that first choice and the switching."""
    rows = _decomposition_rows(t)
    fig, axes = plt.subplots(
        1, 2 if rows else 1, figsize=(PRINT_WIDTH_IN, 3.4), layout="constrained", squeeze=False
    )
    ax1 = axes[0][0]
    within = t.get("within") or {}
    names = sorted(within, key=order_key)
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        bins = within[name].get("progress") or {}
        total = sum(bins.values()) or 1
        ys = [bins.get(str(b), 0) / total for b in range(10)]
        xs = [b - 0.4 + (i + 0.5) * width for b in range(10)]
        ax1.bar(xs, ys, width, color=_seed_colour(name, names), label=name)
    ax1.set_xticks(range(10), [f"{b / 10:.1f}" for b in range(10)])
    ax1.set_xlim(-0.5, 9.5)
    ax1.set_xlabel("task progress at the switch (fraction of the way to the goal)")
    ax1.set_ylabel("share of the control's switches")
    ax1.set_title("Where switches happen (test seeds, all tasks)")
    if rows:
        ax2 = axes[0][1]
        ys = [r["diff"] for _, r in rows]
        err = [
            [max(0.0, y - r["diff_ci95"][0]) for y, (_, r) in zip(ys, rows, strict=True)],
            [max(0.0, r["diff_ci95"][1] - y) for y, (_, r) in zip(ys, rows, strict=True)],
        ]
        sacs = list(dict.fromkeys(n.split(":")[0] for n, _ in rows))
        cs = [_seed_colour(n.split(":")[0], sacs) for n, _ in rows]
        ax2.barh(range(len(rows)), ys, xerr=err, capsize=2, color=cs, error_kw={"elinewidth": 0.8})
        ax2.set_yticks(range(len(rows)), [n for n, _ in rows])
        ax2.axvline(0.0, color="black", linewidth=0.8)
        ax2.invert_yaxis()
        ax2.set_xlabel("paired difference in n_g, all tasks\n(error bars: 95 % CI, same seeds)")
        ax2.set_title("SAC − task-best = first choice + switching")
    for ax in axes[0]:
        ax.grid(axis="x" if ax is not ax1 else "y", color="0.9", lw=0.5)
        ax.set_axisbelow(True)
    fig.suptitle(
        f"{t.get('team', '?')}: switches of driver within the episode",
        fontsize=9.5,
    )
    legend_below(fig, ax1.get_legend_handles_labels()[0])
    return fig


def wrap_name(name: str, width: int = NAME_WIDTH) -> str:
    """A long team name on several lines, broken after an underscore where one is near (team
    names are identifiers: spaces are rare), so that the axis keeps its width."""
    lines, rest = [], name
    while len(rest) > width:
        cut = rest.rfind("_", 0, width) + 1 or width
        lines.append(rest[:cut])
        rest = rest[cut:]
    return "\n".join([*lines, rest])


def summary_figure(plt, teams: list[dict[str, Any]]):
    """Every team in one figure (teams down the side, so that ten or more stay readable): n_g
    over all tasks for every control (the aggregate for a trained family) with its interval,
    over the oracle's band (a line at its proven lower bound, hatched up to its upper bound)."""
    rows = [(t, [e for e in entries(t, [ALL]) if ALL in e.n_g]) for t in teams]
    units = sum(max(len(es), 1) + 1 for _, es in rows)
    n_keys = len({e.key for _, es in rows for e in es}) + 5  # the legend's entries, about
    height = 1.0 + ROW_IN * units + LEGEND_ROW_IN * -(-n_keys // 2)
    fig, ax = plt.subplots(figsize=(PRINT_WIDTH_IN, height), layout="constrained")
    y, ticks, seen = 0.0, [], {}
    for n_team, (t, es) in enumerate(rows):
        h = max(len(es), 1)
        top, mid = y, y + (h - 1) / 2
        if n_team % 2 == 0:
            ax.axhspan(top - 0.75, top + h - 0.25, color="0.94", lw=0, zorder=0)
        if o := (t.get("oracle") or {}).get(ALL):
            span = (top - 0.6, top + h - 0.4)
            ax.fill_betweenx(
                span,
                o["lower"],
                o["upper"],
                facecolor="white",
                edgecolor=ORACLE_EDGE,
                hatch=ORACLE_HATCH,
                lw=0.4,
                zorder=1,
            )
            ax.vlines(o["lower"], *span, color=ORACLE_EDGE, lw=1.6, zorder=2)
        for j, e in enumerate(es):
            v, lo, hi = e.n_g[ALL]
            xerr = None if lo is None else [[max(0.0, v - lo)], [max(0.0, hi - v)]]
            ax.errorbar(
                [v],
                [top + j],
                xerr=xerr,
                fmt="o",
                ms=3.5,
                color=e.colour,
                mec="black",
                mew=0.4,
                ecolor=e.colour,
                elinewidth=1.4,
                capsize=2,
                zorder=3,
            )
            dots = e.n_g_dots.get(ALL, [])
            ax.scatter(
                dots,
                [top + j] * len(dots),
                s=6,
                c="white",
                edgecolors="black",
                linewidths=0.5,
                zorder=4,
            )
            seen.setdefault(e.key, e)
        ticks.append((mid, f"{wrap_name(str(t.get('team', '?')))}\n({t.get('kind', '?')})"))
        y += h + 1
    ax.set_yticks([m for m, _ in ticks], [lab for _, lab in ticks])
    ax.set_ylim(max(y, 1.0) - 1.25, -0.75)
    ax.set_xlim(0, 1.0)
    ax.set_xlabel("n_g over all tasks: share of test episodes reaching the goal")
    ax.set_title("Goal rate of each control over all tasks, per team")
    ax.grid(axis="x", color="0.85", lw=0.5)
    ax.set_axisbelow(True)
    ax.tick_params(axis="y", length=0)
    if not rows:
        ax.text(0.5, 0.5, "no teams in the report", ha="center", transform=ax.transAxes)
    ents = sorted(seen.values(), key=lambda e: order_key(e.key))
    handles = legend_handles(
        [Entry(e.key, _summary_label(e), e.colour, e.n_g, {}, e.n_g_dots) for e in ents],
        "band" if any((t.get("oracle") or {}).get(ALL) for t in teams) else None,
        False,
        SUMMARY_SEED_DOT_LABEL,
    )
    legend_below(fig, handles)
    return fig


def _summary_label(e: Entry) -> str:
    """In the summary a family's seed count may differ between teams: name the family only."""
    return f"{e.key} (mean over training seeds)" if e.aggregate else e.label


def figures(report: dict[str, Any], out: Path) -> None:
    """Every figure of the report into ``out/figures`` (see the module's docstring)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        logging.getLogger("experiments.suite").warning(
            "hybrid-suite: matplotlib is not installed; no figures (pip install '.[plots]')"
        )
        return
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    tasks = list(report.get("suite", {}).get("tasks", []))
    teams = report.get("teams") or []
    with plt.rc_context(RC):
        for t in teams:
            draw(plt, team_figure(plt, t, tasks), figdir / t["team"])
            if t.get("within"):
                draw(plt, within_figure(plt, t), figdir / f"{t['team']}-within")
            curve = curve_figure(plt, t)
            if curve is not None:
                draw(plt, curve, figdir / f"{t['team']}-curve")
        draw(plt, summary_figure(plt, teams), figdir / "summary")


def draw(plt, fig, stem: Path) -> None:
    """Save the figure in every format and free it."""
    try:
        save(fig, stem)
    finally:
        plt.close(fig)

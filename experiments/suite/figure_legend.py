"""The suite figures' legends: one entry per kind of mark (every control, the oracle's two
bounds, what the error bars are, what the dots are), set below the axes so that they never
hide data, in as many columns as fit the figure."""

from __future__ import annotations

from typing import Any

from experiments.suite.figure_data import Entry
from experiments.suite.figure_style import ORACLE_EDGE, ORACLE_HATCH, ORACLE_KNOWN

ORACLE_KNOWN_LABEL = "oracle: goal proven reachable (lower bound)"
ORACLE_UNKNOWN_LABEL = "oracle: undecided in its search budget (up to the upper bound)"
WILSON_LABEL = "error bars: 95 % Wilson interval (n_g)"
DECISIONS_CI_LABEL = "error bars: 95 % t interval of the mean (decisions)"
SEED_DOT_LABEL = "dot: one training seed (bar: mean over the seeds, 95 % bootstrap)"
SUMMARY_SEED_DOT_LABEL = "dot: one training seed (marker: mean over the seeds, 95 % bootstrap)"


def _proxy(label: str, **style: Any) -> Any:
    """A legend handle for a mark drawn without a label of its own."""
    from matplotlib.lines import Line2D

    return Line2D([], [], ls="none", label=label, **style)


def legend_handles(
    ents: list[Entry], oracle: str | None, decisions_ci: bool, dot_label: str = SEED_DOT_LABEL
) -> list[Any]:
    """One legend entry per kind of mark: every control, the oracle's lower bound and undecided
    band (``oracle`` is how they are drawn: "bars", "band" or None), what the error bars are
    and what the dots are."""
    from matplotlib.patches import Patch

    hs: list[Any] = [Patch(facecolor=e.colour, label=e.label) for e in ents]
    if oracle == "bars":
        hs.append(
            Patch(facecolor=ORACLE_KNOWN, edgecolor=ORACLE_EDGE, lw=0.5, label=ORACLE_KNOWN_LABEL)
        )
    elif oracle == "band":
        hs.append(_proxy(ORACLE_KNOWN_LABEL, marker="|", ms=10, mew=1.6, color=ORACLE_EDGE))
    if oracle:
        hs.append(
            Patch(
                facecolor="white",
                edgecolor=ORACLE_EDGE,
                lw=0.5,
                hatch=ORACLE_HATCH,
                label=ORACLE_UNKNOWN_LABEL,
            )
        )
    if any(v[1] is not None for e in ents for v in e.n_g.values()):
        hs.append(_proxy(WILSON_LABEL, marker="|", ms=9, mew=0.8, color="black"))
    if decisions_ci:
        hs.append(_proxy(DECISIONS_CI_LABEL, marker="|", ms=9, mew=0.8, color="black"))
    if any(e.aggregate for e in ents):
        hs.append(_proxy(dot_label, marker="o", ms=3.5, mfc="white", mec="black", mew=0.6))
    return hs


def legend_below(fig, handles: list[Any]) -> None:
    """The figure's legend under the axes (constrained layout makes room for it), in as many
    columns as fit the figure's width: measured, since a legend wider than the figure would be
    cut off at both sides."""
    if not handles:
        return
    renderer = fig.canvas.get_renderer()
    for ncols in range(min(len(handles), 4), 0, -1):
        leg = fig.legend(handles=handles, loc="outside lower center", ncols=ncols, frameon=False)
        if ncols == 1 or leg.get_window_extent(renderer).width <= 0.97 * fig.bbox.width:
            return
        leg.remove()

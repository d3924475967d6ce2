"""The suite's figures from report dicts built by hand (the shape experiments.suite.analysis
writes): every figure in the three formats, legends that never cover data nor leave the
figure, one bar per trained family where the analysis aggregates its seeds, error bars where
intervals are given, one colour per control in every figure, and no crash on a report with no
controls or missing tasks."""

from __future__ import annotations

import itertools
import logging
import random
import struct
from pathlib import Path
from typing import Any

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PathCollection  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.container import BarContainer, ErrorbarContainer  # noqa: E402

from experiments.suite.figure_data import entries  # noqa: E402
from experiments.suite.figure_legend import (  # noqa: E402
    DECISIONS_CI_LABEL,
    ORACLE_KNOWN_LABEL,
    ORACLE_UNKNOWN_LABEL,
    SEED_DOT_LABEL,
    WILSON_LABEL,
)
from experiments.suite.figure_style import (  # noqa: E402
    CONTROL_COLOURS,
    PNG_DPI,
    PRINT_WIDTH_IN,
    RC,
    colour,
    family,
    save,
)
from experiments.suite.figures import (  # noqa: E402
    figures,
    summary_figure,
    team_figure,
    within_figure,
    wrap_name,
)

TASKS3 = ["left", "right", "straight"]
SEEDS = 3


def _per(rng: random.Random, keys: list[str], decisions_ci: bool) -> dict[str, Any]:
    per = {}
    for k in keys:
        n = 60 if k == "all" else 20
        g = rng.randint(0, n)
        p = g / n
        d = rng.uniform(2.0, 30.0)
        per[k] = {
            "n": n,
            "n_g": p,
            "ci95": [max(0.0, p - 0.15), min(1.0, p + 0.12)],
            "decisions": d,
            "onsets": {},
        }
        if decisions_ci:
            per[k]["decisions_ci95"] = [d - 1.5, d + 2.0]
    return per


def make_team(
    name: str,
    tasks: list[str],
    *,
    seed: int,
    aggregates: bool = True,
    oracle: bool = True,
    decisions_ci: bool = True,
    within: bool = True,
) -> dict[str, Any]:
    """A team dict as the analysis writes it: two solo drivers, task-best, random, three SAC
    seeds and their first-choice variants, the lookahead; seeded values."""
    rng = random.Random(seed)
    keys = [*tasks, "all"]
    names = ["solo-human", "solo-ai", "task-best", "random", "lookahead"]
    names += [f"sac-s{k}" for k in range(SEEDS)] + [f"sac-s{k}-first" for k in range(SEEDS)]
    controls = {c: _per(rng, keys, decisions_ci) for c in names}
    t: dict[str, Any] = {
        "team": name,
        "kind": "mixed",
        "drivers": ["human", "ai"],
        "controls": controls,
        "oracle": {},
        "paired": {},
        "targets": {},
    }
    if oracle:
        for k in keys:
            lo = rng.uniform(0.6, 0.9)
            t["oracle"][k] = {"n": 20, "lower": lo, "upper": min(1.0, lo + 0.08), "unknown": 1}
    if aggregates:
        t["aggregates"] = {
            fam: {
                "seeds": [c for c in names if family(c) == fam],
                "tasks": {k: {"n_g": 0.5, "ci95": [0.4, 0.62]} for k in keys},
            }
            for fam in ("sac", "sac-first")
        }
    if within:
        bins = {str(b): rng.randint(0, 9) for b in range(10)}
        t["within"] = {c: {"progress": bins} for c in ("random", "sac-s0", "sac-s1", "lookahead")}
        diff = {"diff": 0.05, "diff_ci95": [-0.02, 0.11]}
        t["decomposition"] = {
            f"sac-s{k}": {"total": diff, "first_choice": diff, "switching": diff}
            for k in range(SEEDS)
        }
    return t


def make_report(teams: list[dict[str, Any]], tasks: list[str]) -> dict[str, Any]:
    return {"suite": {"name": "hand-made", "tasks": tasks}, "teams": teams}


LONG = "night_colorblind_paper_with_a_long_name"


def twelve_teams(tasks: list[str], **kw) -> list[dict[str, Any]]:
    return [make_team(f"{LONG}_{i:02d}", tasks, seed=i, **kw) for i in range(12)]


def _saved(fig, tmp_path: Path, stem: str):
    """Save as the suite does (the layout is final after saving), keeping the figure open."""
    save(fig, tmp_path / stem)
    return fig


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.mark.parametrize(
    ("n_teams", "tasks", "aggregates", "oracle"),
    [
        (1, ["left"], True, True),
        (1, TASKS3, False, False),
        (3, TASKS3, True, True),  # (twelve teams' layout: the legend and label tests)
    ],
)
def test_every_figure_is_written_in_three_formats(tmp_path, n_teams, tasks, aggregates, oracle):
    teams = (
        [make_team("t0", tasks, seed=0, aggregates=aggregates, oracle=oracle)]
        if n_teams == 1
        else twelve_teams(tasks, aggregates=aggregates, oracle=oracle, within=False)[:n_teams]
    )
    figures(make_report(teams, tasks), tmp_path)
    figdir = tmp_path / "figures"
    stems = [t["team"] for t in teams] + ["summary"]
    stems += [f"{t['team']}-within" for t in teams if t.get("within")]
    for stem in stems:
        png = figdir / f"{stem}.png"
        width, _ = _png_size(png)
        assert width == round(PRINT_WIDTH_IN * PNG_DPI)  # 300 dpi at print width
        assert (figdir / f"{stem}.pdf").read_bytes().startswith(b"%PDF")
        assert b"<svg" in (figdir / f"{stem}.svg").read_bytes()[:2000]
    assert not list(figdir.glob(".*part"))  # no temporary file left behind


def _figures_of(teams: list[dict[str, Any]], tasks: list[str]):
    """Every figure of the first team (the others' are laid out alike), and the summary."""
    yield "team", team_figure(plt, teams[0], tasks)
    yield "within", within_figure(plt, teams[0])
    yield "summary", summary_figure(plt, teams)


@pytest.mark.parametrize(("n_teams", "tasks"), [(1, ["right"]), (12, TASKS3)])
def test_legends_sit_outside_every_axes_and_inside_the_figure(tmp_path, n_teams, tasks):
    teams = twelve_teams(tasks)[:n_teams]
    with plt.rc_context(RC):
        for stem, fig in _figures_of(teams, tasks):
            _saved(fig, tmp_path, stem)
            renderer = fig.canvas.get_renderer()
            (legend,) = fig.legends
            box = legend.get_window_extent(renderer)
            for ax in fig.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), stem
            page = fig.bbox
            assert page.x0 <= box.x0 and box.x1 <= page.x1, f"{stem}: legend cut off"
            assert page.y0 <= box.y0 and box.y1 <= page.y1, f"{stem}: legend cut off"
            plt.close(fig)


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def _control_bars(ax) -> list[BarContainer]:
    return [
        c
        for c in ax.containers
        if isinstance(c, BarContainer) and not c.get_label().startswith("oracle")
    ]


def test_a_family_with_an_aggregate_is_one_bar_with_a_dot_per_seed():
    t = make_team("t", TASKS3, seed=1)
    fig = team_figure(plt, t, TASKS3)
    ng = fig.axes[0]
    labels = [c.get_label() for c in _control_bars(ng)]
    # 5 single controls + sac + sac-first; not one bar per seed
    assert labels == [
        "solo-human",
        "solo-ai",
        "task-best",
        "random",
        "sac",
        "sac-first",
        "lookahead",
    ]
    sac = _control_bars(ng)[labels.index("sac")]
    assert [round(r.get_height(), 6) for r in sac] == [0.5] * 4  # the aggregate, not a seed
    dots = sum(len(c.get_offsets()) for c in ng.collections if isinstance(c, PathCollection))
    assert dots == 2 * SEEDS * 4  # two families x three seeds x (three tasks + all)
    assert SEED_DOT_LABEL in _legend_labels(fig)
    assert "sac: mean of 3 training seeds" in _legend_labels(fig)
    plt.close(fig)


def test_without_aggregates_each_seed_is_its_own_bar_and_no_dots():
    t = make_team("t", TASKS3, seed=2, aggregates=False)
    fig = team_figure(plt, t, TASKS3)
    labels = [c.get_label() for c in _control_bars(fig.axes[0])]
    assert len(labels) == 5 + 2 * SEEDS
    assert {"sac-s0", "sac-s2", "sac-s1-first"} <= set(labels)
    assert SEED_DOT_LABEL not in _legend_labels(fig)
    plt.close(fig)


def test_oracle_bounds_and_interval_kinds_are_in_the_legend_only_when_drawn():
    with_all = team_figure(plt, make_team("t", TASKS3, seed=3), TASKS3)
    labels = _legend_labels(with_all)
    for label in (ORACLE_KNOWN_LABEL, ORACLE_UNKNOWN_LABEL, WILSON_LABEL):
        assert label in labels
    assert DECISIONS_CI_LABEL in labels
    bare = make_team("t", TASKS3, seed=3, oracle=False, decisions_ci=False)
    labels = _legend_labels(team_figure(plt, bare, TASKS3))
    assert ORACLE_KNOWN_LABEL not in labels and DECISIONS_CI_LABEL not in labels
    assert any("95 % Wilson" in x for x in labels)
    plt.close("all")


def test_decisions_error_bars_span_the_reported_interval():
    t = make_team("t", ["left"], seed=4, aggregates=False)
    fig = team_figure(plt, t, ["left"])
    dec = fig.axes[1]
    bars = [c for c in dec.containers if isinstance(c, ErrorbarContainer)]
    segments = [s for c in bars for s in c.lines[2][0].get_segments()]
    want = sorted(tuple(p["left"]["decisions_ci95"]) for p in t["controls"].values())
    got = sorted((round(s[0][1], 9), round(s[1][1], 9)) for s in segments)
    assert len(got) == len(t["controls"])
    assert got == [(round(lo, 9), round(hi, 9)) for lo, hi in want]
    plt.close(fig)


def test_a_control_has_one_colour_in_every_figure():
    t = make_team("t", TASKS3, seed=5, aggregates=False)
    team = team_figure(plt, t, TASKS3)
    summary = summary_figure(plt, [t])
    bars = {c.get_label(): c.patches[0].get_facecolor()[:3] for c in _control_bars(team.axes[0])}
    assert bars["random"] == pytest.approx(to_rgb(CONTROL_COLOURS["random"]))
    assert bars["sac-s0"] == pytest.approx(to_rgb(CONTROL_COLOURS["sac"]))
    handles = {h.get_label(): h for h in summary.legends[0].legend_handles}
    for name in ("solo-human", "solo-ai", "task-best", "random", "lookahead", "sac-s0"):
        assert to_rgb(handles[name].get_facecolor()) == pytest.approx(to_rgb(colour(name)))
        assert bars[name] == pytest.approx(to_rgb(handles[name].get_facecolor()))
    plt.close("all")


def test_colours_do_not_depend_on_the_other_controls():
    # A control the table does not name (a third driver) has the same colour alone and among
    # others, and it differs from its neighbours'; the table's colours are all distinct.
    third = {"all": {"n_g": 0.5, "ci95": [0.4, 0.6], "decisions": 3.0}}
    alone = entries({"controls": {"solo-third": third}}, ["all"])
    team = make_team("t", ["left"], seed=6)
    team["controls"]["solo-third"] = third
    among = {e.key: e.colour for e in entries(team, ["all"])}
    assert among["solo-third"] == alone[0].colour
    assert list(among).index("solo-third") < list(among).index("task-best")  # drivers first
    assert len(set(CONTROL_COLOURS.values())) == len(CONTROL_COLOURS)


def test_twelve_long_team_names_do_not_overlap_in_the_summary(tmp_path):
    teams = twelve_teams(TASKS3)
    with plt.rc_context(RC):
        fig = _saved(summary_figure(plt, teams), tmp_path, "summary")
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    labels = [lab for lab in ax.get_yticklabels() if lab.get_text()]
    assert len(labels) == 12
    boxes = [lab.get_window_extent(renderer) for lab in labels]
    for a, b in itertools.pairwise(boxes):
        assert not a.overlaps(b)
    assert min(b.x0 for b in boxes) >= fig.bbox.x0  # long names are not cut off
    # one marker row per control (aggregated families once) per team
    rows = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(rows) == 12 * 7
    plt.close(fig)


def test_no_controls_missing_tasks_and_no_teams_draw_without_error(tmp_path):
    empty = {"team": "empty", "kind": "mixed", "controls": {}, "oracle": {}}
    partial = make_team("partial", TASKS3, seed=7, within=False)
    for per in partial["controls"].values():
        del per["straight"]  # a task the report lacks
    del partial["oracle"]["right"]
    for agg in partial["aggregates"].values():
        agg["tasks"].pop("straight")
    partial["aggregates"]["sac"]["tasks"].pop("left")
    figures(make_report([empty, partial], TASKS3), tmp_path)
    for stem in ("empty", "partial", "summary"):
        assert (tmp_path / "figures" / f"{stem}.png").exists()
    assert not (tmp_path / "figures" / "partial-within.png").exists()
    fig = team_figure(plt, partial, TASKS3)
    sac = _control_bars(fig.axes[0])[4]
    assert sac.get_label() == "sac" and len(sac.patches) == 2  # right and all; no bar at zero
    plt.close(fig)
    figures(make_report([], TASKS3), tmp_path / "none")
    assert (tmp_path / "none" / "figures" / "summary.svg").exists()


def test_long_team_names_wrap_at_underscores_and_keep_every_character():
    name = "night_colorblind_paper_with_a_long_name_00"
    lines = wrap_name(name).split("\n")
    assert len(lines) > 1 and all(len(x) <= 24 for x in lines)
    assert "".join(lines) == name
    assert all(x.endswith("_") for x in lines[:-1])  # broken after an underscore
    assert wrap_name("a" * 30).split("\n") == ["a" * 24, "a" * 6]  # none near: a hard break
    assert wrap_name("short") == "short"


def test_saving_logs_nothing_at_the_programs_info_level(tmp_path, caplog):
    # The programs log at INFO on stderr; the PDF's font subsetting must not add lines there.
    caplog.set_level(logging.INFO)
    with plt.rc_context(RC):
        fig = team_figure(plt, make_team("t", ["left"], seed=8), ["left"])
        save(fig, tmp_path / "t")
    plt.close(fig)
    assert [r.getMessage() for r in caplog.records if r.name.startswith("fontTools")] == []

"""Learning curves of the suite's SAC cells: greedy n_g on validation seeds against training
episodes, from the policy snapshots the training keeps.

Why validation seeds: a curve drawn on the test seeds would let whoever reads it pick a budget
on the test set. The seeds are the held-out seeds of ``experiments.train_inprocess``
(``VALIDATION_SEED0`` = 1,000,000 on: never a suite's test, training or calibration seed; checked).

The training cell keeps a snapshot every ``checkpoint_every`` episodes (about ``points`` along
the run); after training each snapshot (and the final model) is evaluated greedily in-process on
``per_task`` validation episodes per task, and the counts are cached in
``cells/<team>/sac-s<k>.curve.json``: a resumed suite evaluates only what is missing, and a
changed budget or validation range evaluates again. n_g carries a 95 % Wilson interval.

For the report: ``team_curves(cells)`` gives what ``curve_lines(t)`` (markdown) and
``curve_figure(plt, t)`` (a figure, saved by ``experiments.suite.figures``) read from
``t["curves"]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from experiments.stats import wilson
from experiments.suite.records import read_json, write_json
from experiments.train_inprocess import VALIDATION_SEED0, Rules, hello_for, manager_goals

if TYPE_CHECKING:
    from experiments.suite.spec import Suite

CURVE_POINTS = 6  # snapshots along a training run (the final model is a point too)
CURVE_PER_TASK = 10  # validation episodes per task and point: a curve, not a verdict
CURVE_SUFFIX = ".curve.json"


@dataclass(frozen=True)
class SacFiles:
    """The names of training seed ``k``'s files in a team's cells folder (written once here:
    the planner, the curves and the report all find them by these)."""

    k: int

    @property
    def base(self) -> str:
        return f"sac-s{self.k}"

    @property
    def checkpoint(self) -> str:  # the trained model
        return f"{self.base}.pt"

    @property
    def snapshots(self) -> str:  # the folder of periodic checkpoints
        return f"{self.base}.checkpoints"

    @property
    def curve(self) -> str:
        return f"{self.base}{CURVE_SUFFIX}"


@dataclass(frozen=True)
class CurveBudget:
    """How densely and how precisely a curve is drawn (a suite's ``curve_points`` and
    ``curve_per_task``, when its file gives them)."""

    points: int = CURVE_POINTS
    per_task: int = CURVE_PER_TASK

    @classmethod
    def of(cls, suite: Suite) -> CurveBudget:
        return cls(suite.curve_points, suite.curve_per_task)


def checkpoint_every(suite: Suite) -> int:
    """The snapshot period that gives about ``points`` snapshots over the training run."""
    return max(1, math.ceil(suite.training_episodes / max(1, CurveBudget.of(suite).points)))


def curve_seeds(suite: Suite) -> tuple[int, int]:
    """[first, end) of the validation seeds; a ValueError if they meet any seed the suite
    tests, trains or calibrates on."""
    first, end = VALIDATION_SEED0, VALIDATION_SEED0 + CurveBudget.of(suite).per_task
    used = {
        "test_seeds": tuple(suite.test_seeds),
        "calibration_seeds": tuple(suite.calibration_seeds),
        **{
            f"training seeds of {SacFiles(k).base}": (r.start, r.stop)
            for k in suite.training_seeds
            for r in [suite.training_seed_range(k)]
        },
    }
    for what, (lo, hi) in used.items():
        if lo < end and first < hi:
            raise ValueError(
                f"the learning curves' validation seeds [{first}, {end}) overlap the suite's "
                f"{what} [{lo}, {hi}): move them below {first}"
            )
    return first, end


def evaluate_curve(
    suite: Suite,
    team_name: str,
    cells: Path,
    k: int,
    on_point: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Evaluate (or reuse) every snapshot of ``sac-s<k>`` and its final model; the curve's
    record, also written to ``sac-s<k>.curve.json``."""
    from manager_agent.policies.sac_manager import SACManager
    from sim_server.teams import load_team

    first, end = curve_seeds(suite)
    settings = curve_settings(suite)
    path = cells / SacFiles(k).curve
    done = _kept_points(path, settings)
    models = curve_models(suite, cells, k)
    team, scenario = load_team(team_name), suite.build_scenario()
    rules = Rules(suite.asking_rule, suite.observe_detections)
    hello = hello_for(team, scenario, rules)
    seeds = [(task, s) for s in range(first, end) for task in suite.tasks]
    record: dict[str, Any] = {
        "settings": settings,
        "learn_from": learn_from(suite, team),
        "points": [],
    }
    for episodes, model in sorted(models.items()):
        if episodes not in done:
            manager = SACManager(checkpoint=model, greedy=True)
            goals = manager_goals(manager, hello, team, scenario, seeds, rules)
            manager.close()
            done[episodes] = point(episodes, seeds, goals)
            if on_point is not None:
                on_point(episodes)
        record["points"].append(done[episodes])
        write_json(path, record)  # after every point: an interrupted suite keeps them
    write_json(path, record)
    return record


def curve_settings(suite: Suite) -> dict[str, Any]:
    """What a cached curve was drawn with: a change draws it again."""
    first, end = curve_seeds(suite)
    return {
        "validation_seeds": [first, end],
        "tasks": list(suite.tasks),
        "asking_rule": suite.asking_rule,
        "observe_detections": suite.observe_detections,
    }


def curve_models(suite: Suite, cells: Path, k: int) -> dict[int, Path]:
    """The policies a curve evaluates, by training episodes: the snapshots and the final model."""
    from manager_agent.learning.checkpoints import snapshots

    models = dict(snapshots(cells / SacFiles(k).snapshots))
    final = cells / SacFiles(k).checkpoint
    if final.exists():
        models.setdefault(suite.training_episodes, final)
    return models


def curve_complete(suite: Suite, cells: Path, k: int) -> bool:
    """Whether ``sac-s<k>.curve.json`` holds every point, of these settings."""
    done = _kept_points(cells / SacFiles(k).curve, curve_settings(suite))
    return bool(done) and set(done) == set(curve_models(suite, cells, k))


def _kept_points(path: Path, settings: dict[str, Any]) -> dict[int, dict[str, Any]]:
    kept = read_json(path) if path.exists() else {}
    if kept.get("settings") != settings:
        return {}
    return {p["episodes"]: p for p in kept.get("points", [])}


def learn_from(suite: Suite, team: Any) -> int:
    """The training episode after which the policy chooses (the solo and random phases end)."""
    from manager_agent.policies.sac import SACConfig

    cfg = SACConfig.from_dict(suite.sac)
    return cfg.solo_episodes * len(team.driver_names) + cfg.random_episodes


def point(episodes: int, seeds: list[tuple[str, int]], goals: list[int]) -> dict[str, Any]:
    """One point of a curve: n_g over all validation episodes and per task, with intervals."""
    per_task: dict[str, list[int]] = {}
    for (task, _), g in zip(seeds, goals, strict=True):
        per_task.setdefault(task, []).append(g)

    def rate(gs: list[int]) -> dict[str, Any]:
        lo, hi = wilson(sum(gs), len(gs))
        return {"n": len(gs), "goals": sum(gs), "n_g": sum(gs) / len(gs), "ci95": [lo, hi]}

    return {"episodes": episodes, **rate(goals), "tasks": {t: rate(g) for t, g in per_task.items()}}


def team_curves(cells: Path) -> dict[str, dict[str, Any]]:
    """Every cached curve of a team's cells folder, by SAC control name (``sac-s0``, ...)."""
    return {
        p.name[: -len(CURVE_SUFFIX)]: read_json(p)
        for p in sorted(cells.glob(f"sac-s*{CURVE_SUFFIX}"))
    }


def curve_lines(t: dict[str, Any]) -> list[str]:
    """Markdown lines of a team's learning curves (``t["curves"]``): one row per point."""
    curves = t.get("curves") or {}
    if not curves:
        return []
    lines: list[str] = []
    for name, c in curves.items():
        first, end = c["settings"]["validation_seeds"]
        tasks = c["settings"]["tasks"]
        lines += [
            f"Learning curve of {name}: greedy n_g [95 % Wilson] on validation seeds "
            f"{first}..{end - 1} per task (never test seeds), after each number of training "
            f"episodes; the policy chooses from episode {c['learn_from'] + 1} on.",
            "",
            "| training episodes | " + " | ".join(f"{x} n_g" for x in [*tasks, "all"]) + " |",
            "|---|" + "---|" * (len(tasks) + 1),
        ]
        for p in c["points"]:
            cells = [_rate(p["tasks"][x]) for x in tasks] + [_rate(p)]
            lines.append(f"| {p['episodes']} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _rate(r: dict[str, Any]) -> str:
    return f"{r['n_g']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]"


def curve_figure(plt: Any, t: dict[str, Any]) -> Any | None:
    """A team's learning curves: validation n_g (all tasks) with its 95 % Wilson band against
    training episodes, one line per training seed (the family's colour, a shade per seed, as
    in every suite figure), and where the policy starts choosing. None without curves. Saved
    by ``experiments.suite.figures`` like the other figures (PNG, PDF, SVG)."""
    from experiments.suite.figure_style import colour, seed_shade

    curves = t.get("curves") or {}
    if not any(c["points"] for c in curves.values()):
        return None
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    learn_from_at: set[int] = set()
    for i, (name, c) in enumerate(curves.items()):
        xs = [p["episodes"] for p in c["points"]]
        ys = [p["n_g"] for p in c["points"]]
        shade = seed_shade(colour(name), i)
        ax.plot(xs, ys, marker="o", color=shade, label=f"{name}: greedy n_g")
        ax.fill_between(
            xs,
            [p["ci95"][0] for p in c["points"]],
            [p["ci95"][1] for p in c["points"]],
            color=shade,
            alpha=0.2,
            label=f"{name}: 95 % Wilson interval",
        )
        learn_from_at.add(c["learn_from"])
    for i, x in enumerate(sorted(learn_from_at)):
        ax.axvline(
            x,
            color="grey",
            linestyle="--",
            linewidth=1,
            label="end of the solo and random phases" if i == 0 else None,
        )
    first, end = next(iter(curves.values()))["settings"]["validation_seeds"]
    ax.set_xlim(left=0)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("training episodes (count)")
    ax.set_ylabel("n_g (share of episodes reaching the goal)")
    ax.set_title(
        f"{t['team']}: learning curve (greedy, all tasks)\n"
        f"validation seeds {first}..{end - 1} per task, never test seeds",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return fig

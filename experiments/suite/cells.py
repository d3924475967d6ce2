"""What a suite's cells are made of: the suite folder's records (its scenario, its wall
time), a cell's completeness, the per-task choice, the task-best composition and the
in-process references; ``experiments.suite.plan`` lists the cells and ``.work`` runs one.

A cell is a results file under ``out/cells/<team>/``. A finished cell (every test episode of
the suite's pairs recorded, by the team's current definition: ``holds_test_cell``) is not run
again; an unfinished one is run again from scratch; every cell appears only once complete
(written aside, then renamed: ``records``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from experiments.calibrate import rate, solo_outcomes, task_best
from experiments.references import run_reference
from experiments.suite.curves import curve_seeds
from experiments.suite.records import read_json, write_atomically, write_json
from experiments.suite.spec import Suite
from sim_server.episodes import ScenarioConfig
from sim_server.references import LookaheadBudget
from sim_server.results import read_results
from sim_server.teams import load_team


def claim_scenario(out: Path, suite: Suite) -> str | None:
    """Resuming reuses every finished cell, checkpoint and model in ``out``: they must all
    be of this suite's scenario. Records it in ``out/scenario.json`` (a folder written before
    scenarios were recorded holds the default's). Returns what is wrong, or None; also when
    the SAC learning curves' validation seeds would meet the suite's own seeds."""
    if "sac" in suite.controls:
        try:
            curve_seeds(suite)
        except ValueError as exc:
            return str(exc)
    record = out / "scenario.json"
    mine = suite.build_scenario().config.to_mapping()
    if suite.asking_rule != "every_step":  # a folder of the default rule has no such key
        mine["asking_rule"] = suite.asking_rule
    if suite.observe_detections:
        mine["observe_detections"] = True
    if record.exists():
        theirs = read_json(record)
    elif (out / "cells").exists():
        theirs = ScenarioConfig().to_mapping()
    else:
        theirs = mine
    if theirs != mine:
        return (
            f"{out} holds the results of another scenario, asking rule or observation "
            f"({record}); "
            "use another --out"
        )
    record.write_text(json.dumps(mine, indent=1), encoding="utf-8")
    return None


def add_wall_time(out: Path, seconds: float) -> dict[str, float | int]:
    """The wall time of every invocation that ran in ``out``, this one included: a resumed
    suite reports what all its cells took, not only the last (often empty) invocation."""
    record = out / "wall_time.json"
    past = read_json(record) if record.exists() else {}
    total = {
        "wall_s": past.get("wall_s", 0.0) + seconds,
        "invocations": past.get("invocations", 0) + 1,
    }
    record.write_text(json.dumps(total), encoding="utf-8")
    return total


def cell_complete(path: Path, expected: int) -> bool:
    """Whether ``path`` records at least ``expected`` finished episodes (a cell just run)."""
    if not path.exists():
        return False
    _, eps = read_results(path)
    return sum(e["outcome"] != "aborted" for e in eps) >= expected


def holds_test_cell(path: Path, suite: Suite, team_spec: dict[str, Any]) -> bool:
    """Whether ``path`` is this suite's cell of this team, finished: its finished episodes
    are exactly the suite's (task, seed) pairs, and its run is of this team definition. A
    folder resumed with other test seeds or tasks, or after a team file was edited, runs the
    cell again: reusing it would report another experiment's episodes as this one's."""
    if path.is_dir():
        raise ValueError(f"{path} is a folder where a cell's results go: move it away")
    if not path.exists():
        return False
    runs, eps = read_results(path)
    pairs = {(e.get("task"), e.get("seed")) for e in eps if e.get("outcome") != "aborted"}
    wanted = {(t, s) for s in range(*suite.test_seeds) for t in suite.tasks}
    return pairs == wanted and bool(runs) and runs[-1].get("team_spec") == _plain(team_spec)


def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (tuples as lists), to compare with a file's record."""
    return json.loads(json.dumps(value))


def toml_text(top: dict[str, Any], sac: dict[str, Any]) -> str:
    """A TOML file of ``top``'s keys and, if any, a ``[sac]`` table (a manager config)."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, dict):  # an inline table
            return "{" + ", ".join(f"{json.dumps(k)} = {val(x)}" for k, x in v.items()) + "}"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return json.dumps(v)

    lines = [f"{k} = {val(v)}" for k, v in top.items()]
    if sac:
        lines += ["", "[sac]"] + [f"{k} = {val(v)}" for k, v in sac.items()]
    return "\n".join(lines) + "\n"


#: Where a team's per-task choice is kept, in its cells folder.
CHOICE_FILE = "task-best.choice.json"


def per_task_choice(suite: Suite, team_name: str, cells: Path) -> dict[str, Any]:
    """The better solo driver for each task on the suite's calibration seeds (never test
    seeds), run in-process; kept in :data:`CHOICE_FILE` so that a resumed suite and the
    lookahead's base rule use the same choice."""
    path = cells / CHOICE_FILE
    team, scenario = load_team(team_name), suite.build_scenario()
    kept = choice_kept(suite, cells, team.spec)
    if kept is not None:
        return kept
    seeds = range(*suite.calibration_seeds)
    res = {
        d: {t: solo_outcomes(scenario, team, d, t, seeds) for t in suite.tasks}
        for d in team.driver_names
    }
    record = {
        "choice": task_best(res),
        "team_spec": _plain(team.spec),
        "calibration_seeds": list(suite.calibration_seeds),
        "calibration_n_g": {d: {t: rate(v) for t, v in per.items()} for d, per in res.items()},
    }
    write_json(path, record)
    return record


def choice_kept(suite: Suite, cells: Path, team_spec: dict[str, Any]) -> dict[str, Any] | None:
    """The per-task choice kept in ``cells``, if it was made for this team definition (an
    edited team file chooses again: its solo cells run again too) on the suite's calibration
    seeds."""
    path = cells / CHOICE_FILE
    if not path.exists():
        return None
    kept = read_json(path)
    same = kept.get("team_spec") == _plain(team_spec)
    return kept if same and kept["calibration_seeds"] == list(suite.calibration_seeds) else None


def compose_task_best(suite: Suite, team_name: str, cells: Path, choice: dict[str, Any]) -> None:
    """The per-task choice on the test seeds: each task's episodes are those of the chosen
    driver's solo cell (the same seed gives the same episode, so running it again would
    reproduce them line for line)."""
    path = cells / "task-best.jsonl"
    team = load_team(team_name)
    solo = {d: read_results(cells / f"solo-{d}.jsonl")[1] for d in set(choice["choice"].values())}
    header = {
        "type": "run",
        "team": team.name,
        "team_spec": team.spec,
        "mode": "task-best",
        **choice,
    }
    lines = [json.dumps(header)]
    for task in suite.tasks:
        lines += [json.dumps(e) for e in solo[choice["choice"][task]] if e["task"] == task]
    write_atomically(path, lines)


def lookahead_settings(suite: Suite, choice: dict[str, Any]) -> dict[str, Any]:
    """The lookahead's settings: the per-task choice as its base rule, and its budget."""
    budget = LookaheadBudget(
        suite.lookahead_rollouts,
        suite.lookahead_screen,
        keep_glance=suite.observe_detections,
        holds=suite.lookahead_holds,
    )
    return {"base": choice["choice"], **budget.settings()}


def reference_settings(suite: Suite, settings: dict[str, Any]) -> dict[str, Any]:
    """A reference cell's settings as its header records them: a finished cell is reused
    only if it was run with these (a changed budget, base rule or continuation runs it again)."""
    return {**settings, "asking_rule": suite.asking_rule}


def run_reference_cell(
    suite: Suite,
    team_name: str,
    kind: str,
    settings: dict[str, Any],
    path: Path,
    workers: int,
    on_progress: Callable[[int], None] | None = None,
) -> None:
    """An in-process reference over the test seeds on ``workers`` processes of its own (the
    suite runs cells in threads of one process), written to ``path`` once complete."""
    team, scenario = load_team(team_name), suite.build_scenario().config.to_mapping()
    header = {
        "type": "run",
        "team": team.name,
        "team_spec": team.spec,
        "mode": kind,
        **settings,
        "scenario": scenario,
    }
    jobs = [(task, seed) for seed in range(*suite.test_seeds) for task in suite.tasks]
    lines = [json.dumps(header)]
    for rec in run_reference(kind, team_name, scenario, jobs, settings, workers, isolated=True):
        if kind == "lookahead":
            rec = {**asdict(rec.pop("result")), **rec}
        lines.append(json.dumps({"type": "episode", **rec}))
        if on_progress is not None:
            on_progress(1)
    write_atomically(path, lines)


def ran_with(path: Path, settings: dict[str, Any]) -> bool:
    runs, _ = read_results(path)
    return bool(runs) and all(runs[-1].get(k) == _plain(v) for k, v in settings.items())

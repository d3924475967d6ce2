"""Running a suite's cells: each control case of each team, resumably.

A cell is one results file under ``out/cells/<team>/``: a managed or solo run of the real
programs over Zenoh (``experiments.processes.run_cell``), an in-process reference (lookahead,
oracle) spread over every core, or the per-task choice composed from the solo cells. A
finished cell (every test episode recorded) is not run again; an unfinished one is run again
from scratch; an in-process cell appears only once complete (written aside, then renamed).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from experiments.calibrate import rate, solo_outcomes, task_best
from experiments.processes import run_cell
from experiments.references import run_reference
from experiments.suite.curves import checkpoint_every, evaluate_curve, validation_seeds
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
            validation_seeds(suite)
        except ValueError as exc:
            return str(exc)
    record = out / "scenario.json"
    mine = suite.build_scenario().config.to_mapping()
    if suite.asking_rule != "every_step":  # a folder of the default rule has no such key
        mine["asking_rule"] = suite.asking_rule
    if suite.observe_detections:
        mine["observe_detections"] = True
    if record.exists():
        theirs = json.loads(record.read_text(encoding="utf-8"))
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
    past = json.loads(record.read_text(encoding="utf-8")) if record.exists() else {}
    total = {
        "wall_s": past.get("wall_s", 0.0) + seconds,
        "invocations": past.get("invocations", 0) + 1,
    }
    record.write_text(json.dumps(total), encoding="utf-8")
    return total


def cell_complete(path: Path, expected: int) -> bool:
    if not path.exists():
        return False
    _, eps = read_results(path)
    return sum(e["outcome"] != "aborted" for e in eps) >= expected


def scenario_arguments(suite: Suite, out: Path) -> list[str]:
    """The ``--scenario`` (and ``--asking-rule``) arguments of every cell's simulator: a
    built-in name as it is, a table written once to ``out/scenario.toml``; none for the paper's
    scenario and rule."""
    rule = ["--asking-rule", suite.asking_rule] if suite.asking_rule != "every_step" else []
    rule += ["--observe-detections"] if suite.observe_detections else []
    if isinstance(suite.scenario, str):
        return ["--scenario", suite.scenario, *rule]
    if not suite.scenario:
        return rule
    scenario_file = out / "scenario.toml"
    scenario_file.write_text(_toml(suite.scenario, {}), encoding="utf-8")
    return ["--scenario", str(scenario_file), *rule]


def run_team(suite: Suite, team_name: str, out: Path, bar: tqdm, scenario_args: list[str]) -> None:
    team = load_team(team_name)  # a built-in name or a team file
    cells = out / "cells" / team.name
    cells.mkdir(parents=True, exist_ok=True)
    tasks = ",".join(suite.tasks)

    def cell(name: str, expected: int, **kw: Any) -> None:
        path = cells / f"{name}.jsonl"
        if cell_complete(path, expected):
            bar.update(expected)
            return
        path.unlink(missing_ok=True)
        bar.set_postfix_str(f"{team.name}: {name}")
        code = run_cell(
            team=team_name,
            tasks=tasks,
            results=path,
            on_progress=bar.update,
            quiet=True,
            extra_sim_args=scenario_args,
            fail_fast=True,  # a manager that dies ends the cell at once, not after a wait
            **kw,
        )
        if code != 0 or not cell_complete(path, expected):
            raise RuntimeError(f"cell {team.name}/{name} failed (sim-server exit code {code})")

    if "solo" in suite.controls:
        for driver in team.driver_names:
            cell(f"solo-{driver}", suite.n_test, seeds=suite.seeds_arg, solo=driver)
    if "task-best" in suite.controls or "lookahead" in suite.controls:
        choice = per_task_choice(suite, team_name, cells)
    if "task-best" in suite.controls:
        compose_task_best(suite, team_name, cells, choice)
        bar.update(suite.n_test)
    if "random" in suite.controls:
        cell("random", suite.n_test, seeds=suite.seeds_arg, manager="random", manager_seed=0)
    if "sac" in suite.controls:
        for k in suite.training_seeds:
            ckpt = cells / f"sac-s{k}.pt"
            seeds = suite.training_seed_range(k)
            if not ckpt.exists():
                # Trained into a .part file, renamed once the cell is complete: a failed or
                # interrupted training (whose manager saves on its way out) never passes for
                # a trained manager when the suite resumes.
                part = ckpt.with_name(ckpt.name + ".part")
                part.unlink(missing_ok=True)
                cfg = cells / f"sac-s{k}.train.toml"
                snapshots = cells / f"sac-s{k}.checkpoints"  # for the learning curve
                cfg.write_text(
                    _toml(
                        {
                            "save_path": str(part),
                            "log_path": str(cells / f"sac-s{k}.train.log.jsonl"),
                            "csv_path": str(cells / f"sac-s{k}.train.csv"),
                            "checkpoint_every": checkpoint_every(suite),
                            "checkpoint_dir": str(snapshots),
                        },
                        suite.sac,
                    )
                )
                # a training run starts afresh: nothing of an unfinished one may mix in
                for stale in ("train.jsonl", "train.log.jsonl", "train.csv", "curve.json"):
                    (cells / f"sac-s{k}.{stale}").unlink(missing_ok=True)
                shutil.rmtree(snapshots, ignore_errors=True)
                cell(
                    f"sac-s{k}.train",
                    suite.training_episodes,
                    seeds=f"{seeds.start}:{seeds.stop}",
                    manager="sac",
                    manager_config=cfg,
                    manager_seed=k,
                )
                os.replace(part, ckpt)
                (snapshots / "latest.pt").unlink(missing_ok=True)  # sac-s<k>.pt holds it all
            else:
                bar.update(suite.training_episodes)
            bar.set_postfix_str(f"{team.name}: sac-s{k} learning curve")
            evaluate_curve(suite, team_name, cells, k)
            # the trained policy greedily, and (sac-first) frozen after its first decision
            variants = {"": {}, "-first": {"first_choice": True}}
            for suffix, extra in variants.items():
                if suffix and "sac-first" not in suite.controls:
                    continue
                cfg = cells / f"sac-s{k}{suffix}.eval.toml"
                cfg.write_text(_toml({"checkpoint": str(ckpt), "greedy": True, **extra}, {}))
                cell(
                    f"sac-s{k}{suffix}",
                    suite.n_test,
                    seeds=suite.seeds_arg,
                    manager="sac",
                    manager_config=cfg,
                    manager_seed=k,
                )
    if "sb3" in suite.controls:  # optional (needs the gym and sb3 extras)
        for k in suite.training_seeds:
            model = cells / f"sb3-s{k}.zip"
            if not model.exists():
                bar.set_postfix_str(f"{team.name}: sb3-s{k} training")
                subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "experiments.train_sb3",
                        "--team",
                        team_name,
                        *scenario_args,
                        "--tasks",
                        tasks,
                        "--algo",
                        suite.sb3_algo,
                        "--timesteps",
                        str(suite.sb3_timesteps),
                        "--seed",
                        str(k),
                        "--out",
                        str(model),
                        "--eval-per-task",
                        "0",
                        "--no-progress",
                    ],
                    check=True,
                    stdout=subprocess.DEVNULL,
                )
            cfg = cells / f"sb3-s{k}.eval.toml"
            cfg.write_text(_toml({"model": str(model)}, {}))
            cell(
                f"sb3-s{k}",
                suite.n_test,
                seeds=suite.seeds_arg,
                manager="manager_agent.managers.sb3:SB3Manager",
                manager_config=cfg,
            )
    if "lookahead" in suite.controls:
        budget = LookaheadBudget(
            suite.lookahead_rollouts,
            suite.lookahead_screen,
            keep_glance=suite.observe_detections,
            holds=suite.lookahead_holds,
        )
        settings = {"base": choice["choice"], **budget.settings()}
        run_reference_cell(suite, team_name, "lookahead", settings, cells, bar)
    if "oracle" in suite.controls:
        run_reference_cell(suite, team_name, "oracle", {"budget": suite.oracle_budget}, cells, bar)


def _toml(top: dict[str, Any], sac: dict[str, Any]) -> str:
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


def per_task_choice(suite: Suite, team_name: str, cells: Path) -> dict[str, Any]:
    """The better solo driver for each task on the suite's calibration seeds (never test
    seeds), run in-process; kept in ``task-best.choice.json`` so that a resumed suite and the
    lookahead's base rule use the same choice."""
    path = cells / "task-best.choice.json"
    if path.exists():
        kept = json.loads(path.read_text(encoding="utf-8"))
        if kept["calibration_seeds"] == list(suite.calibration_seeds):
            return kept
    team, scenario = load_team(team_name), suite.build_scenario()
    seeds = range(*suite.calibration_seeds)
    res = {
        d: {t: solo_outcomes(scenario, team, d, t, seeds) for t in suite.tasks}
        for d in team.driver_names
    }
    record = {
        "choice": task_best(res),
        "calibration_seeds": list(suite.calibration_seeds),
        "calibration_n_g": {d: {t: rate(v) for t, v in per.items()} for d, per in res.items()},
    }
    _write_atomically(path, [json.dumps(record, indent=1)])
    return record


def compose_task_best(suite: Suite, team_name: str, cells: Path, choice: dict[str, Any]) -> None:
    """The per-task choice on the test seeds: each task's episodes are those of the chosen
    driver's solo cell (the same seed gives the same episode, so running it again would
    reproduce them line for line)."""
    path = cells / "task-best.jsonl"
    if cell_complete(path, suite.n_test) and _ran_with(path, {"choice": choice["choice"]}):
        return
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
    _write_atomically(path, lines)


def run_reference_cell(
    suite: Suite, team_name: str, kind: str, settings: dict[str, Any], cells: Path, bar: tqdm
) -> None:
    """An in-process reference over the test seeds on every core (``suite.workers``). A
    finished cell is reused only if it was run with these settings (a changed budget, base
    rule or continuation runs it again)."""
    path = cells / f"{kind}.jsonl"
    settings = {**settings, "asking_rule": suite.asking_rule}
    if cell_complete(path, suite.n_test) and _ran_with(path, settings):
        bar.update(suite.n_test)
        return
    team, scenario = load_team(team_name), suite.build_scenario().config.to_mapping()
    bar.set_postfix_str(f"{team.name}: {kind}")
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
    records = run_reference(kind, team_name, scenario, jobs, settings, suite.workers or None)
    for rec in records:
        if kind == "lookahead":
            rec = {**asdict(rec.pop("result")), **rec}
        lines.append(json.dumps({"type": "episode", **rec}))
        bar.update(1)
    _write_atomically(path, lines)


def _ran_with(path: Path, settings: dict[str, Any]) -> bool:
    runs, _ = read_results(path)
    return bool(runs) and all(
        runs[-1].get(k) == json.loads(json.dumps(v)) for k, v in settings.items()
    )


def _write_atomically(path: Path, lines: list[str]) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)

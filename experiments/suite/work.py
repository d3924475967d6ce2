"""Running one cell of the plan in a folder: the team's cells folder on this machine, or a
fresh folder on a Ray node holding the cell's inputs. The same function either way, so that a
cell's files are the same wherever it runs.

Every path a cell writes into a config file or passes to a program is relative to that folder
(the programs run in it), and the team and scenario files are written from their texts into a
private folder beside it: nothing names a path of the machine that planned the suite.
A results file is written as ``<name>.part`` and renamed once every episode is in it.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from experiments.processes import TAIL_LINES, run_cell
from experiments.suite.cells import (
    cell_complete,
    choice_kept,
    compose_task_best,
    lookahead_settings,
    per_task_choice,
    reference_settings,
    run_reference_cell,
)
from experiments.suite.plan import Cell, Context
from sim_server.teams import load_team

Progress = Callable[[int], None] | None
#: A managed cell's simulator waits long for its manager and its replies: cells side by side
#: load the cores (a manager's start, torch's import, can take many seconds), and a reply
#: that timed out would change the episode. A manager that dies ends the cell at once anyway
#: (``fail_fast``). The suite's own ``sim_args`` come after, so they can override these.
MANAGED_ARGS = ("--manager-wait", "300", "--reply-timeout", "60")
#: One torch thread in every cell: the same cell computes the same numbers on a machine of
#: any core count (a reduction over two threads sums in another order than over one, and a
#: Ray worker would run its children on one), and cells side by side do not oversubscribe.
CELL_THREADS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class CellFailed(RuntimeError):
    """A cell ended without all its episodes (its message is the suite's one-line error)."""


def execute(
    cell: Cell,
    folder: Path,
    on_progress: Progress = None,
    stop: threading.Event | None = None,
    workers: int = 1,
) -> dict[str, Any]:
    """Run ``cell`` in ``folder`` (its inputs there); its outputs are left there. ``workers``:
    the processes of a reference's pool. Returns where it ran and its wall time."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hybrid-cell-") as private:
        team, sim_args = materialize(cell.context, Path(private))
        if cell.kind in ("sim", "sac-train"):
            _sim(cell, folder, team, sim_args, on_progress, stop)
        elif cell.kind == "choice":
            per_task_choice(cell.suite, team, folder)
        elif cell.kind == "task-best":
            choice = choice_kept(cell.suite, folder, load_team(team).spec)
            assert choice is not None  # planned after it
            compose_task_best(cell.suite, team, folder, choice)
        elif cell.kind == "curve":
            import torch

            from experiments.suite.curves import evaluate_curve

            torch.set_num_threads(int(CELL_THREADS["OMP_NUM_THREADS"]))
            evaluate_curve(cell.suite, team, folder, cell.job["k"])
        elif cell.kind == "reference":
            _reference(cell, folder, team, workers, on_progress)
        elif cell.kind == "sb3-train":
            _sb3_train(cell, folder, team, sim_args)
        else:
            raise ValueError(f"unknown kind of cell {cell.kind!r}")
    return {"wall_s": time.perf_counter() - t0, "node": platform.node()}


def materialize(ctx: Context, private: Path) -> tuple[str, list[str]]:
    """The ``--team`` value and the scenario and rule arguments (of sim-server and of
    train_sb3), with the team
    and scenario files written from their texts into ``private``."""
    team = ctx.team
    if ctx.team_text is not None:
        team = str(private / Path(ctx.team).name)
        Path(team).write_text(ctx.team_text, encoding="utf-8")
    args = list(ctx.rule_args)
    if ctx.scenario_name is not None:
        args = ["--scenario", ctx.scenario_name, *args]
    elif ctx.scenario_text is not None:
        scenario = private / "scenario.toml"
        scenario.write_text(ctx.scenario_text, encoding="utf-8")
        args = ["--scenario", str(scenario), *args]
    return team, args


def _sim(
    cell: Cell,
    folder: Path,
    team: str,
    sim_args: list[str],
    on_progress: Progress,
    stop: threading.Event | None,
) -> None:
    """A run of the real programs over Zenoh into ``<results>.part``, renamed when complete;
    a SAC training's manager saves into ``<checkpoint>.part``, renamed last."""
    job = cell.job
    prepare(cell, folder)
    config = job.get("config")
    if config:
        (folder / config["name"]).write_text(config["text"], encoding="utf-8")
    results = folder / job["results"]
    part = results.with_name(results.name + ".part")
    part.unlink(missing_ok=True)
    said: deque[str] = deque(maxlen=TAIL_LINES)  # the programs' last lines: why, if it fails
    code = run_cell(
        team=team,
        tasks=",".join(cell.context.tasks),
        seeds=job["seeds"],
        results=Path(part.name),
        solo=job.get("solo"),
        manager=job.get("manager"),
        manager_seed=job.get("manager_seed", 0),
        manager_config=Path(config["name"]) if config else None,
        on_progress=on_progress,
        on_output=said.append,
        extra_sim_args=[
            *sim_args,
            *(MANAGED_ARGS if job.get("manager") else ()),
            *job.get("sim_args", ()),
            *cell.context.sim_extra,
        ],
        fail_fast=True,  # a manager that dies ends the cell at once, not after a wait
        cwd=folder,
        stop_event=stop,
        env=CELL_THREADS,
    )
    if code != 0 or not cell_complete(part, cell.episodes):
        prepare(cell, folder)  # nothing half-written stays: a rerun starts from scratch anyway
        why = next(  # its last word before the summary line (which names the link's stats)
            (x for x in reversed(said) if x.startswith("sim-server: ") and "link " not in x), ""
        )
        why = f": {why.removeprefix('sim-server: ')}" if why else ""
        raise CellFailed(f"cell {cell.key} failed (sim-server exit code {code}{why})")
    os.replace(part, results)
    if cell.kind == "sac-train":
        os.replace(folder / job["part"], folder / job["checkpoint"])
        (folder / job["snapshots"] / "latest.pt").unlink(missing_ok=True)  # the .pt holds it


def prepare(cell: Cell, folder: Path) -> None:
    """Before a cell runs: remove what an unfinished run of it left in ``folder`` (a SAC
    training starts afresh, its learning curve with it: nothing of another run may mix in)."""
    stale = [f"{name}.part" for name in cell.outputs]
    if cell.kind == "sac-train":
        stale += [cell.job["part"], *cell.outputs, *cell.job["stale"]]
    for name in stale:
        target = folder / name
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)


def _reference(cell: Cell, folder: Path, team: str, workers: int, on_progress: Progress) -> None:
    suite, kind = cell.suite, cell.job["reference"]
    if kind == "lookahead":
        choice = choice_kept(suite, folder, load_team(team).spec)
        assert choice is not None  # planned after it
        settings = lookahead_settings(suite, choice)
    else:
        settings = {"budget": suite.oracle_budget}
    settings = reference_settings(suite, settings)
    run_reference_cell(suite, team, kind, settings, folder / cell.outputs[-1], workers, on_progress)


def _sb3_train(cell: Cell, folder: Path, team: str, sim_args: list[str]) -> None:
    """A Stable-Baselines3 manager trained in-process (needs the gym and sb3 extras)."""
    model = folder / cell.job["model"]
    part = model.with_name(model.name + ".part.zip")
    cmd = [sys.executable, "-m", "experiments.train_sb3", "--team", team, *sim_args]
    cmd += ["--tasks", ",".join(cell.context.tasks), "--algo", cell.suite.sb3_algo]
    cmd += ["--timesteps", str(cell.suite.sb3_timesteps), "--seed", str(cell.job["seed"])]
    cmd += ["--out", str(part), "--eval-per-task", "0", "--no-progress"]
    env = {**os.environ, **CELL_THREADS}  # one torch thread: the same model on any node
    done = subprocess.run(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, check=False
    )
    if done.returncode != 0 or not part.exists():
        last = (done.stderr or "").strip().splitlines()
        why = f": {last[-1]}" if last else ""
        raise CellFailed(f"cell {cell.key} failed (train_sb3 exit code {done.returncode}){why}")
    os.replace(part, model)

"""A suite as a list of cells: what each computes, what it needs first, what it reads and
writes in ``out/cells/<team>/``, and whether it is already done there.

Why a plan: an executor (``experiments.suite.executors``) runs the cells that do not depend on
each other at the same time, on this machine or on a Ray cluster, and a cell that runs on
another machine must carry everything it needs (:class:`Context`: the team and scenario
*texts*, not paths) and name every file it reads (``inputs``) and writes (``outputs``, the
one that marks it done last). Whether a cell is done is read from the folder alone
(:func:`is_done`), so a suite resumes whichever executor ran its earlier cells.

The dependencies: task-best needs the solo cells and the per-task choice (``task-best.choice``,
in-process on calibration seeds); a SAC evaluation, its curve and its first-choice variant need
their training; the lookahead needs the per-task choice.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from experiments.suite.cells import (
    CHOICE_FILE,
    choice_kept,
    holds_test_cell,
    lookahead_settings,
    ran_with,
    reference_settings,
    toml_text,
)
from experiments.suite.curves import SacFiles, checkpoint_every, curve_complete
from experiments.suite.spec import Suite
from sim_server.scenarios import builtin_scenario_files
from sim_server.teams import load_team

#: The kinds of cell (``executors.IN_PROCESS`` names those that run Python, not programs).
KINDS = ("sim", "sac-train", "curve", "choice", "task-best", "reference", "sb3-train")


@dataclass(frozen=True)
class Context:
    """What every cell of a team needs to run on any machine."""

    team: str  # the suite's team: a built-in name, or a team file's path (on this machine)
    team_text: str | None  # a team file's text, written beside the cell where it runs
    tasks: tuple[str, ...]
    scenario: dict[str, Any]  # the full ScenarioConfig mapping (for the in-process cells)
    scenario_name: str | None  # a built-in scenario, passed to sim-server by name
    scenario_text: str | None  # else a scenario file's text (None: the paper's scenario)
    rule_args: tuple[str, ...]  # the asking rule and observation (sim-server and train_sb3)
    sim_extra: tuple[str, ...]  # the suite's sim_args, added to every cell's sim-server


@dataclass(frozen=True, eq=False)
class Cell:
    team: str  # the team's folder under out/cells/
    name: str  # e.g. solo-human, sac-s0.train, sac-s0.curve, lookahead
    kind: str  # one of KINDS
    case: str  # the control case it belongs to, for the time profile
    context: Context
    suite: Suite  # with the scenario as a mapping, so that it loads on any machine
    episodes: int = 0  # on the progress bar
    needs: tuple[str, ...] = ()  # names of this team's cells that must be done first
    wide: bool = False  # an in-process reference: its own pool on every core it is given
    inputs: tuple[str, ...] = ()  # files or folders of the team's folder it reads
    outputs: tuple[str, ...] = ()  # what it writes there; the last one marks it done
    job: dict[str, Any] = field(default_factory=dict)  # kind-specific settings

    def __post_init__(self) -> None:
        if self.kind not in KINDS:  # a planner's bug: no executor knows how to run it
            raise ValueError(f"cell {self.team}/{self.name}: unknown kind {self.kind!r}")

    @property
    def key(self) -> str:
        return f"{self.team}/{self.name}"


def context_of(suite: Suite, team: str) -> Context:
    rule = ["--asking-rule", suite.asking_rule] if suite.asking_rule != "every_step" else []
    rule += ["--observe-detections"] if suite.observe_detections else []
    name = text = None
    if isinstance(suite.scenario, str) and suite.scenario in builtin_scenario_files():
        name = suite.scenario
    elif isinstance(suite.scenario, str):
        text = Path(suite.scenario).read_text(encoding="utf-8")
    elif suite.scenario:
        text = toml_text(suite.scenario, {})
    team_text = Path(team).read_text(encoding="utf-8") if team.endswith(".toml") else None
    return Context(
        team=team,
        team_text=team_text,
        tasks=tuple(suite.tasks),
        scenario=suite.build_scenario().config.to_mapping(),
        scenario_name=name,
        scenario_text=text,
        rule_args=tuple(rule),
        sim_extra=tuple(suite.sim_args),
    )


def plan(suite: Suite) -> list[Cell]:
    """Every cell of the suite, team by team, in the order a single worker runs them."""
    portable = dataclasses.replace(suite, scenario=suite.build_scenario().config.to_mapping())
    return [c for team in suite.teams for c in plan_team(suite, portable, team)]


def plan_team(suite: Suite, portable: Suite, team_name: str) -> list[Cell]:
    team = load_team(team_name)
    ctx = context_of(suite, team_name)
    controls = suite.controls
    cells: list[Cell] = []

    def add(name: str, kind: str, case: str, **kw: Any) -> None:
        cells.append(Cell(team.name, name, kind, case, ctx, portable, **kw))

    def sim(name: str, case: str, job: dict[str, Any], **kw: Any) -> None:
        job = {"seeds": suite.seeds_arg, "results": f"{name}.jsonl", **job}
        config = (job["config"]["name"],) if "config" in job else ()
        outputs = (*config, job["results"])
        add(name, "sim", case, episodes=suite.n_test, job=job, outputs=outputs, **kw)

    solos = [f"solo-{d}" for d in team.driver_names]
    if "solo" in controls:
        for driver, name in zip(team.driver_names, solos, strict=True):
            sim(name, "solo", {"solo": driver})
    if "task-best" in controls or "lookahead" in controls:
        add("task-best.choice", "choice", "task-best (calibration)", outputs=(CHOICE_FILE,))
    if "task-best" in controls:
        add(
            "task-best",
            "task-best",
            "task-best",
            episodes=suite.n_test,
            needs=("task-best.choice", *solos),
            inputs=(CHOICE_FILE, *(f"{s}.jsonl" for s in solos)),
            outputs=("task-best.jsonl",),
        )
    if "random" in controls:
        sim("random", "random", {"manager": "random", "manager_seed": 0})
    if "sac" in controls:
        for k in suite.training_seeds:
            _sac_cells(suite, k, add, sim)
    if "sb3" in controls:
        for k in suite.training_seeds:
            model = f"sb3-s{k}.zip"
            add(
                f"sb3-s{k}.train",
                "sb3-train",
                "SB3 training",
                job={"model": model, "seed": k},
                outputs=(model,),
            )
            job = {"manager": "manager_agent.managers.sb3:SB3Manager", "manager_seed": 0}
            cfg = {"name": f"sb3-s{k}.eval.toml", "text": toml_text({"model": model}, {})}
            sim(f"sb3-s{k}", "SB3 evaluation", {**job, "config": cfg}, needs=(f"sb3-s{k}.train",))
    for kind in ("lookahead", "oracle"):
        if kind in controls:
            add(
                kind,
                "reference",
                kind,
                episodes=suite.n_test,
                wide=True,
                needs=("task-best.choice",) if kind == "lookahead" else (),
                inputs=(CHOICE_FILE,) if kind == "lookahead" else (),
                outputs=(f"{kind}.jsonl",),
                job={"reference": kind, "processes": suite.reference_processes},
            )
    return cells


#: Episodes a greedy evaluation runs at once (``sim-server --concurrent``), so that while one
#: waits for its delegation the others step. The same episodes as one at a time: a greedy
#: policy's choice is a function of the event alone, and the cell's manager decides event by
#: event (no ``--batch``: one forward pass per event, whatever else is waiting), so not even
#: the last bit of a logit depends on which episodes run beside it.
EVAL_CONCURRENT = 4


def _sac_cells(suite: Suite, k: int, add: Any, sim: Any) -> None:
    """Training seed ``k``: its training, learning curve, and greedy evaluations."""
    files = SacFiles(k)
    base, ckpt, snaps, curve = files.base, files.checkpoint, files.snapshots, files.curve
    part = f"{ckpt}.part"
    seeds = suite.training_seed_range(k)
    logs = {"log_path": f"{base}.train.log.jsonl", "csv_path": f"{base}.train.csv"}
    settings = {"save_path": part, **logs, "checkpoint_every": checkpoint_every(suite)}
    train_cfg = toml_text({**settings, "checkpoint_dir": snaps}, suite.sac)
    add(
        f"{base}.train",
        "sac-train",
        "SAC training",
        episodes=suite.training_episodes,
        job={
            "seeds": f"{seeds.start}:{seeds.stop}",
            "results": f"{base}.train.jsonl",
            "manager": "sac",
            "manager_seed": k,
            "config": {"name": f"{base}.train.toml", "text": train_cfg},
            "checkpoint": ckpt,
            "part": part,
            "snapshots": snaps,
            # what the old checkpoint made: a new training evaluates itself afresh
            "stale": (curve, f"{base}.jsonl", f"{base}-first.jsonl"),
        },
        outputs=(
            f"{base}.train.toml",
            f"{base}.train.jsonl",
            *logs.values(),
            snaps,
            ckpt,
        ),
    )
    add(
        f"{base}.curve",
        "curve",
        "SAC curve evaluation",
        needs=(f"{base}.train",),
        inputs=(ckpt, snaps, curve),
        outputs=(curve,),
        job={"k": k},
    )
    variants = {"": ("SAC evaluation", {}), "-first": ("sac-first", {"first_choice": True})}
    for suffix, (case, extra) in variants.items():
        if suffix and "sac-first" not in suite.controls:
            continue
        text = toml_text({"checkpoint": ckpt, "greedy": True, **extra}, {})
        sim(
            f"{base}{suffix}",
            case,
            {
                "manager": "sac",
                "manager_seed": k,
                "config": {"name": f"{base}{suffix}.eval.toml", "text": text},
                "sim_args": ["--concurrent", str(EVAL_CONCURRENT)],
            },
            needs=(f"{base}.train",),
            inputs=(ckpt,),
        )


def is_done(cell: Cell, folder: Path) -> bool:
    """Whether ``folder`` (the team's cells) already holds this cell, finished, of these
    settings; read when the cells it needs are done."""
    suite = cell.suite
    if cell.kind == "sim":
        return holds_test_cell(folder / cell.job["results"], suite, _team_spec(cell))
    if cell.kind == "sac-train":
        results = folder / cell.job["results"]
        return trained_with(cell.job, folder) and ran_with(results, {"team_spec": _team_spec(cell)})
    if cell.kind == "sb3-train":
        return (folder / cell.job["model"]).exists()
    if cell.kind == "curve":
        return curve_complete(suite, folder, cell.job["k"])
    if cell.kind == "choice":
        return choice_kept(suite, folder, _team_spec(cell)) is not None
    path, spec = folder / cell.outputs[-1], _team_spec(cell)
    if not holds_test_cell(path, suite, spec):
        return False
    choice = choice_kept(suite, folder, spec)
    if cell.kind == "task-best":
        return choice is not None and ran_with(path, {"choice": choice["choice"]})
    if cell.job["reference"] == "lookahead":
        if choice is None:
            return False
        return ran_with(path, reference_settings(suite, lookahead_settings(suite, choice)))
    return ran_with(path, reference_settings(suite, {"budget": suite.oracle_budget}))


def _team_spec(cell: Cell) -> dict[str, Any]:
    """The definition of the cell's team now (its file read again: it may have been edited)."""
    return load_team(cell.context.team).spec


def trained_with(job: dict[str, Any], folder: Path) -> bool:
    """Whether ``folder`` holds this SAC training: its checkpoint, trained from the same
    manager config (the suite's ``[sac]`` table among it) on the same seeds. A suite whose
    settings changed trains again (and so evaluates again), never reuses another run's."""
    config = folder / job["config"]["name"]
    return (
        (folder / job["checkpoint"]).exists()
        and config.exists()
        and config.read_text(encoding="utf-8") == job["config"]["text"]
        and (folder / job["results"]).exists()
        and ran_with(folder / job["results"], {"seeds": job["seeds"]})
    )


def time_record(cell: Cell, info: dict[str, Any], executor: str, cores: int) -> str:
    """The ``<cell>.time.json`` of a cell that ran: where, how long, on how many cores."""
    record = {
        "cell": cell.name,
        "case": cell.case,
        "wall_s": round(info["wall_s"], 3),
        "cores": cores,
        "executor": executor,
        "node": info.get("node"),
        "episodes": cell.episodes,
    }
    return json.dumps(record, indent=1)

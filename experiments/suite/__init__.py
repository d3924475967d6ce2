"""`hybrid-suite`: the paper's experiments end to end, through the real processes.

    hybrid-suite experiments/suites/paper.toml --out results/paper
    hybrid-suite --quick --out results/quick          # the smoke version (experiments/suites/quick.toml)

For every team of the suite: each driver solo, the per-task choice, the random manager, a SAC
manager trained per training seed (over Zenoh, from the events it receives) and evaluated
greedily (and frozen after its first decision), all on the same test seeds; and the references
that bound delegation, in-process on every core: the lookahead (causal) and the oracle
(clairvoyant). Writes ``results.json`` (everything, with provenance), ``results.md`` (tables
with Wilson intervals, paired McNemar tests, target verdicts, switches within episodes) and
``figures/``. Resumable: a finished cell (a results file with every test episode, of the
team's current definition) is not run again; an unfinished one is run again from scratch.

Cells that do not depend on each other run at the same time (``--workers``, default every
core), or as tasks on a Ray cluster (``--ray ADDRESS``); either can resume the other's folder.

The package: ``spec`` (the suite file), ``plan`` (its cells), ``work`` (running one),
``executors`` (running them all; ``ray_executor``, ``ray_rate``), ``cells`` (what they are made
of), ``curves`` (SAC's learning curves), ``analysis``, ``targets`` (the verdicts), ``report``,
``figures`` (with ``figure_data``, ``figure_legend``, ``figure_style``), ``profile`` (where the
time went).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from experiments.processes import TqdmLogHandler
from experiments.suite.analysis import analyse_team
from experiments.suite.cells import add_wall_time, claim_scenario
from experiments.suite.executors import LocalExecutor, run_cells
from experiments.suite.figures import figures
from experiments.suite.plan import plan
from experiments.suite.profile import time_profile
from experiments.suite.report import VERDICT_WORDS, markdown
from experiments.suite.spec import Suite
from experiments.suite.work import CellFailed
from protocol.process import StopSignals
from protocol.program import ProgramParser, add_common_options, quiet_broken_pipe, setup_logging
from sim_server.results import provenance
from sim_server.teams import load_team

HERE = Path(__file__).parents[1]
QUICK = HERE / "suites" / "quick.toml"

__all__ = ["Suite", "main"]
log = logging.getLogger("experiments.suite")


@quiet_broken_pipe
def main(argv: list[str] | None = None) -> int:
    ap = ProgramParser(prog="hybrid-suite", description=__doc__)
    add_common_options(ap)
    ap.add_argument(
        "suite",
        nargs="?",
        default=None,
        help="suite TOML; paths in it are relative to it (default: experiments/suites/paper.toml)",
    )
    ap.add_argument("--quick", action="store_true", help="the smoke suite (suites/quick.toml)")
    ap.add_argument("--out", default=None, help="output folder (default: results/<suite name>)")
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="cells at once on this machine (default: the suite's [executor] workers, else "
        "every core); an in-process reference takes all of them",
    )
    ap.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help='run every cell as a task on the Ray cluster at ADDRESS ("auto": the one this '
        "machine belongs to); needs the ray extra",
    )
    args = ap.parse_args(argv)
    setup_logging(args, TqdmLogHandler())
    path = QUICK if args.quick else Path(args.suite or HERE / "suites" / "paper.toml")
    try:
        suite = Suite.load(path)
    except OSError as exc:
        log.error("hybrid-suite: %s: %s", path, exc.strerror or exc)
        return 2
    except ValueError as exc:
        log.error("hybrid-suite: %s", exc)
        return 2
    out = Path(args.out or f"results/{suite.name}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        log.error("hybrid-suite: --out %s: %s", out, exc.strerror or exc)
        return 2
    try:
        problem = claim_scenario(out, suite)
    except ValueError as exc:  # a damaged record of the folder
        problem = str(exc)
    if problem:
        log.error("hybrid-suite: %s", problem)
        return 2

    try:
        cells = plan(suite)  # first: a bad plan starts no Ray
        executor = make_executor(args, suite)
    except (ValueError, OSError) as exc:
        log.error("hybrid-suite: %s", exc)
        return 2
    t0 = time.perf_counter()
    StopSignals().arm()  # SIGTERM too unwinds, so a running cell stops its processes
    with tqdm(
        total=sum(c.episodes for c in cells),
        desc=f"suite {suite.name}",
        unit="ep",
        disable=True if args.quiet else None,  # a bar only on a terminal, and not with -q
    ) as bar:
        try:
            run_cells(cells, out, executor, bar)
        except (CellFailed, KeyboardInterrupt, ValueError) as exc:
            # the cells it finished stay, and so does the time it took: a resumed suite's
            # wall time is that of every invocation
            add_wall_time(out, time.perf_counter() - t0)
            if isinstance(exc, CellFailed):  # a cell failed (its manager died, ...)
                log.error("hybrid-suite: %s; the finished cells are kept, run again to resume", exc)
                return 1
            if isinstance(exc, KeyboardInterrupt):  # Ctrl-C or SIGTERM: the cells were stopped
                log.error(
                    "hybrid-suite: interrupted; the finished cells are kept, run again to resume"
                )
                return 130
            log.error("hybrid-suite: %s: %s", out, exc)  # e.g. a cell folder of an older release
            return 2
    try:
        write_report(suite, path, out, executor, time.perf_counter() - t0)
    except (ValueError, OSError) as exc:  # a damaged record the report reads
        log.error("hybrid-suite: %s", exc)
        return 2
    return 0


def write_report(suite: Suite, path: Path, out: Path, executor: Any, wall_s: float) -> None:
    """``results.json``, the figures and ``results.md`` from the finished cells in ``out``."""
    report = {
        "suite": {
            "name": suite.name,
            "file": str(path),
            "sha256": hashlib.sha256(suite.source.encode()).hexdigest(),
            "tasks": suite.tasks,
            "test_seeds": list(suite.test_seeds),
            "train_seed0": suite.train_seed0,
            "train_episodes": suite.train_episodes,
            "training_seeds": suite.training_seeds,
            "oracle_budget": suite.oracle_budget,
            "asking_rule": suite.asking_rule,
            "observe_detections": suite.observe_detections,
            "sim_args": suite.sim_args,  # not checked on resume: docs/deployment.md
            "calibration_seeds": list(suite.calibration_seeds),
            "lookahead": {
                "rollouts": suite.lookahead_rollouts,
                "screen": suite.lookahead_screen,
                "holds": suite.lookahead_holds,
            },
            "sac": suite.sac,
            "scenario": suite.build_scenario().config.to_mapping(),
        },
        "provenance": provenance(),
        "executor": {"kind": executor.name, "slots": executor.slots},
        **add_wall_time(out, wall_s),
        "time_profile": time_profile(out, [load_team(t).name for t in suite.teams]),
        "teams": [analyse_team(suite, team, out) for team in suite.teams],
    }
    (out / "results.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    figures(report, out)
    (out / "results.md").write_text(markdown(report), encoding="utf-8")
    print(f"hybrid-suite: {out / 'results.md'} ({report['wall_s'] / 60:.1f} min)")
    for t in report["teams"]:
        for sac, v in t["targets"].items():
            print(f"  {t['team']} {sac}: target {VERDICT_WORDS[v['verdict']]}")


def make_executor(args: argparse.Namespace, suite: Suite) -> Any:
    """``--ray`` or the suite's ``[executor]`` table; else this machine, ``--workers`` cells
    at once. Ray is imported only for a Ray executor."""
    table = suite.executor
    address = args.ray or (table.get("address", "auto") if table.get("kind") == "ray" else None)
    if address is not None:
        from experiments.suite.ray_executor import RayExecutor

        return RayExecutor(address)
    workers = args.workers if args.workers is not None else table.get("workers", 0)
    if workers < 0:
        raise ValueError(f"--workers must be >= 0, got {workers}")
    return LocalExecutor(workers)


if __name__ == "__main__":
    raise SystemExit(main())

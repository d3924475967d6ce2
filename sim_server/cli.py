"""`sim-server`: run episodes of a team, managed over Zenoh or solo, into a results file.

    sim-server --team night1_none --seeds 0:50 --results out.jsonl --connect tcp/127.0.0.1:7447
    sim-server --team night1_none --solo human --seeds 0:50 --results solo.jsonl   # no Zenoh
    sim-server --scenario t_junction --team night1_none --solo ai --seeds 0:50     # another map
    sim-server render out.jsonl --index 3 --out ep3.gif      # replay a recorded episode
    sim-server describe --team night1_colorblind1            # the hello: drivers, observation
    sim-server --list-teams                                  # the built-in teams and their drivers

``run`` is the default command: ``sim-server --team ...`` is ``sim-server run --team ...``.
Managed, it prints one line at start with the endpoint(s) its Zenoh session listens on
(default ``tcp/127.0.0.1:<free port>``; choose one with ``--listen tcp/HOST:PORT``), which is
where a manager connects.

Seeds: ``A:B`` (A..B-1) or a comma list; every seed runs every task (default: every task the
scenario's map offers). A scenario file is TOML with the keys of ``ScenarioConfig``, e.g.
``map = "t_junction"`` and ``map_options = { closed = "N" }`` (docs/simulator.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import uuid
from typing import Any

import zenoh

from protocol import Hello, KeySpace, SimIdInUseError, SimulatorLink, TransportConfig
from protocol.process import StopSignals, exit_with_parent
from protocol.program import (
    ProgramParser,
    add_common_options,
    positive,
    quiet_broken_pipe,
    setup_logging,
    version,
)
from protocol.transport import listen_endpoints, with_known_ports, zenoh_error_text
from sim_server.arguments import (
    add_asking_rule,
    add_scenario_options,
    check_tasks,
    concurrency,
    parse_seeds,
    parse_tasks,
    seeds_text,
)
from sim_server.episodes import Scenario, load_scenario
from sim_server.server import EpisodeRunner, ManagerUnavailable
from sim_server.teams import load_team
from sim_server.wire import hello_for

log = logging.getLogger("sim_server.cli")


def open_link(
    transport: TransportConfig, keys: KeySpace, hello: Hello, **kwargs: Any
) -> tuple[SimulatorLink, list[str]]:
    """The simulator's link and the endpoints its session listens on. A port chosen here and
    taken by another process before Zenoh binds it (a rare race) is chosen again."""
    for attempt in range(3):
        cfg = with_known_ports(transport)
        try:
            return SimulatorLink.open(cfg, keys, hello, **kwargs), listen_endpoints(cfg)
        except zenoh.ZError as exc:
            if cfg is transport or "in use" not in str(exc) or attempt == 2:
                raise
    raise AssertionError("unreachable")


def run_parser(prog: str = "sim-server run") -> argparse.ArgumentParser:
    ap = ProgramParser(prog=prog, description=__doc__)
    add_common_options(ap)
    add_scenario_options(ap)
    ap.add_argument(
        "--tasks", type=parse_tasks, default=None, help="comma list (default: the map's tasks)"
    )
    ap.add_argument(
        "--seeds", type=parse_seeds, default="0:10", help="A:B (A..B-1) or a comma list"
    )
    ap.add_argument(
        "--results",
        default=None,
        metavar="FILE",
        help="JSON Lines results file, appended to; a pipe or device too (/dev/stdout) "
        "(default: none, nothing is recorded)",
    )
    ap.add_argument(
        "--solo",
        default=None,
        metavar="DRIVER",
        help="no manager: this driver throughout (default: managed over Zenoh)",
    )
    add_asking_rule(ap)
    ap.add_argument(
        "--no-context-estimate",
        action="store_true",
        help="zero the drivers' context features in the observation (ablation)",
    )
    ap.add_argument(
        "--observe-detections",
        action="store_true",
        help="add what each driver detects now to the observation (beyond the paper)",
    )
    ap.add_argument("--sim-id", default=None, help="key-safe id (default: random)")
    ap.add_argument("--prefix", default="hdt", help="key prefix shared with the managers")
    ap.add_argument(
        "--reply-timeout", type=positive(float), default=2.0, help="s to wait for a delegation"
    )
    ap.add_argument(
        "--manager-wait",
        type=positive(float),
        default=15.0,
        help="s to wait for a manager to (re)appear before giving up",
    )
    ap.add_argument(
        "--accept-from",
        default=None,
        metavar="MANAGER_ID",
        help="only this manager id may answer (default: any)",
    )
    ap.add_argument(
        "--concurrent",
        type=concurrency,
        default=1,
        metavar="K",
        help="managed: run K episodes of the plan at once, so that one steps while another "
        "waits for its delegation (deterministic; docs/design.md); a solo run ignores it",
    )
    ap.add_argument(
        "--max-attempts",
        type=positive(int),
        default=5,
        help="stop (exit 3) after this many aborted attempts in a row of one episode",
    )
    TransportConfig.add_arguments(ap)
    return ap


def top_parser() -> argparse.ArgumentParser:
    """The program's own parser: its commands, for ``--help`` and ``--version``."""
    ap = ProgramParser(
        prog="sim-server",
        description=__doc__,
        epilog="Each command has its own --help (sim-server run --help: every option of a run).",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    commands = ap.add_subparsers(title="commands", metavar="{run,render,describe}")
    commands.add_parser("run", help="run episodes into a results file (the default command)")
    commands.add_parser(
        "render", help="replay a recorded episode as GIF, MP4 or PNG (the render extra)"
    )
    commands.add_parser("describe", help="print the hello: drivers, tasks, observation layout")
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "render":
        return render_command(argv[1:])
    if argv and argv[0] == "describe":
        return describe_main(argv[1:])
    if argv and argv[0] == "run":
        return run_main(argv[1:])
    if argv and argv[0] in ("-h", "--help", "--version"):
        top_parser().parse_args(argv[:1])  # prints and exits
    return run_main(argv, prog="sim-server")  # the default command


def render_command(argv: list[str]) -> int:
    """``sim-server render``: its own program (sim_server/render/cli.py), imported only when
    asked for, since it needs the render extra."""
    from sim_server.render.cli import main as render_main

    return render_main(argv)


@quiet_broken_pipe
def run_main(argv: list[str], prog: str = "sim-server run") -> int:
    args = run_parser(prog).parse_args(argv)
    setup_logging(args)
    try:
        team = load_team(args.team)
        scenario = Scenario(load_scenario(args.scenario))
        args.tasks = check_tasks(args.tasks, scenario)
        if args.solo:
            team.index(args.solo)  # a driver of the team, or one line naming them
    except ValueError as exc:
        log.error("sim-server: %s", exc)
        return 2
    episodes = ((task, seed) for seed in args.seeds for task in args.tasks)
    sim_id = args.sim_id or f"sim-{uuid.uuid4().hex[:8]}"
    header = {
        "sim_id": sim_id,
        "team": team.name,
        "team_spec": team.spec,
        "mode": "solo" if args.solo else "managed",
        "solo_driver": args.solo,
        "asking_rule": args.asking_rule,
        "observe_contexts": not args.no_context_estimate,
        "observe_detections": args.observe_detections,
        "scenario": scenario.config.to_mapping(),
        "tasks": args.tasks,
        "seeds": seeds_text(args.seeds),
    }
    if args.concurrent > 1 and not args.solo:  # episodes then finish out of the plan's order
        header["concurrent"] = args.concurrent
    from sim_server.results import ResultsError, ResultsWriter

    runner = EpisodeRunner(
        scenario,
        team,
        None,  # the results writer: opened in the try below, whose cleanup closes it
        asking_rule=args.asking_rule,
        observe_contexts=not args.no_context_estimate,
        observe_detections=args.observe_detections,
        log=log.info,
    )
    # Armed before the results file exists: a stop (a runner's SIGINT) once the file is being
    # made ends in the cleanup below, which takes back a header that no episode followed.
    signals = StopSignals().arm()
    link = None
    code = 0
    try:
        try:
            runner.writer = ResultsWriter(args.results, header) if args.results else None
        except ResultsError as exc:  # one line, and nothing ran
            log.error("sim-server: %s", exc)
            return 2
        exit_with_parent()  # a job's simulator never outlives the job that started it
        if args.solo:
            runner.run_solo(episodes, args.solo)
        else:
            hello = hello_for(
                sim_id,
                team,
                scenario,
                args.asking_rule,
                args.reply_timeout,
                observe_detections=args.observe_detections,
                concurrent=args.concurrent,
                observe_contexts=not args.no_context_estimate,
            )
            transport = TransportConfig.from_namespace(args)
            link, endpoints = open_link(
                transport, KeySpace(args.prefix), hello, accept_from=args.accept_from
            )
            # The one line a manager needs to reach this simulator (protocol/README.md, "Transport").
            where = ", ".join(endpoints) or "no endpoint (client mode)"
            if transport.connect:
                where += f"; connecting to {', '.join(transport.connect)}"
            log.info("sim-server: %s listening on %s (prefix %r)", sim_id, where, args.prefix)
            n = len(args.seeds) * len(args.tasks)
            at_once = f", {args.concurrent} at once" if args.concurrent > 1 else ""
            log.info(
                "sim-server: %s running %d episodes of team %r%s", sim_id, n, team.name, at_once
            )
            runner.run_managed(
                episodes, link, args.manager_wait, args.max_attempts, args.concurrent
            )
    except ManagerUnavailable as exc:
        log.error("sim-server: %s; stopping (%d episodes finished)", exc, runner.stats.finished)
        code = 3
    except ValueError as exc:
        log.error("sim-server: %s", exc)
        code = 2
    except SimIdInUseError as exc:  # two processes, one --sim-id: neither may go on
        log.error("sim-server: %s; stopping (%d episodes finished)", exc, runner.stats.finished)
        code = 2
    except ResultsError as exc:  # e.g. the disk is full: every line written so far stays
        log.error("sim-server: %s; stopping (%d episodes finished)", exc, runner.stats.finished)
        code = 2
    except zenoh.ZError as exc:  # a bad endpoint, a port in use, a client with no router
        log.error("sim-server: Zenoh refused the session: %s", zenoh_error_text(exc))
        code = 2
    except KeyboardInterrupt:
        log.warning("sim-server: interrupted; the results file holds every finished episode")
        code = 130
    finally:
        signals.disarm()  # the link and the results file must close
        if link is not None:
            link.close()
        if runner.writer is not None:
            runner.writer.close()
    st = runner.stats
    log.info(
        "sim-server: %d episodes finished, %d reached the goal, %d attempts aborted%s",
        st.finished,
        st.goals,
        st.aborted,
        f"; link {link.stats}" if link is not None else "",
    )
    return code


@quiet_broken_pipe
def describe_main(argv: list[str]) -> int:
    """Print the hello a simulator of this team would send: drivers, tasks, cues and every
    observation entry with its unit (what a manager in another language needs to know)."""

    ap = ProgramParser(prog="sim-server describe", description=describe_main.__doc__)
    add_common_options(ap)
    add_scenario_options(ap)
    add_asking_rule(ap)
    ap.add_argument(
        "--observe-detections", action="store_true", help="as sim-server's: detects.* entries"
    )
    args = ap.parse_args(argv)
    setup_logging(args)
    try:
        team = load_team(args.team)
        scenario = Scenario(load_scenario(args.scenario))
    except ValueError as exc:
        log.error("sim-server describe: %s", exc)
        return 2
    hello = hello_for(
        "describe", team, scenario, args.asking_rule, observe_detections=args.observe_detections
    )
    print(json.dumps(hello.to_wire(), indent=1, default=list))
    return 0


if __name__ == "__main__":
    sys.exit(main())

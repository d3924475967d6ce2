"""`manager-agent`: serve delegation decisions to simulators over Zenoh.

    manager-agent --manager random --seed 0 --listen tcp/127.0.0.1:7447
    manager-agent --manager always-ai --connect tcp/10.0.0.5:7447 --sims sim-3
    manager-agent --manager my_pkg.mine:MyManager --manager-config mine.toml
    manager-agent --list-managers                # the names --manager takes, entry points too

Runs until Ctrl-C / SIGTERM (or --episodes terminal events), then closes its session cleanly.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import tomllib
import uuid
from collections.abc import Sequence

from manager_agent.agent import Agent
from manager_agent.managers import Manager, load_manager
from manager_agent.managers.loading import manager_kwargs, manager_names
from protocol import KeySpace, ManagerLink, TransportConfig
from protocol.process import StopSignals, exit_with_parent
from protocol.program import (
    ProgramParser,
    add_common_options,
    add_list_option,
    count,
    quiet_broken_pipe,
    setup_logging,
)
from protocol.transport import zenoh_error_text

log = logging.getLogger("manager_agent.cli")


def check_manager_name(spec: str, drivers: Sequence[str]) -> None:
    """Refuse a ``--manager`` that cannot serve a team of ``drivers``, before any process
    starts: one line naming the known ones. An import path is only checked for its shape (the
    manager's own process imports it and says why it cannot)."""
    known = manager_names(drivers)
    if spec in known or (":" in spec and all(spec.partition(":")[::2])):
        return
    raise ValueError(f"unknown manager {spec!r} for drivers {list(drivers)}; known: {known}")


def manager_listing() -> list[str]:
    """``--list-managers``: one name per line (the one definition: :func:`manager_names`)."""
    return manager_names()


def add_manager_options(ap: argparse.ArgumentParser) -> None:
    """``--manager``, ``--manager-config`` and ``--list-managers``, as every program that
    starts a manager takes them."""
    ap.add_argument(
        "--manager",
        default="random",
        help="random | always-<driver> | sac | package.module:Class | an entry point "
        "(--list-managers)",
    )
    ap.add_argument(
        "--manager-config",
        default=None,
        metavar="TOML",
        help="keyword arguments for the manager, a TOML table (default: none)",
    )
    add_list_option(
        ap, "--list-managers", manager_listing, "print the manager names --manager takes and exit"
    )


def parser() -> argparse.ArgumentParser:
    ap = ProgramParser(prog="manager-agent", description=__doc__)
    add_common_options(ap)
    add_manager_options(ap)
    ap.add_argument("--seed", type=int, default=0, help="the manager's seed (every draw it makes)")
    ap.add_argument("--manager-id", default=None, help="key-safe id (default: random)")
    ap.add_argument("--prefix", default="hdt", help="key prefix shared with the simulators")
    ap.add_argument("--sims", default="*", help="serve one simulator id, or * for all")
    ap.add_argument(
        "--batch",
        action="store_true",
        help="batched inference: decide for every simulator waiting at once in one call",
    )
    ap.add_argument(
        "--episodes",
        type=count,
        default=0,
        help="exit after this many terminal events (0: run until stopped)",
    )
    TransportConfig.add_arguments(ap)
    return ap


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    return parser().parse_args(argv)


def serve_batch(link: ManagerLink, agent: Agent, timeout_s: float) -> None:
    """Batched inference: every event waiting now, decided in one call, answered in order
    (while a batch is decided, the events of other simulators gather for the next one)."""
    batch = link.recv_all(timeout_s)
    if batch:
        for got, driver in zip(batch, agent.handle_batch(batch), strict=True):
            link.reply(got.event, driver)


def close_manager(manager: Manager) -> bool:
    """Close (a learning manager saves): False, after one line saying why, if it failed, for
    what it could not save is lost."""
    try:
        manager.close()
    except OSError as exc:
        log.error("manager-agent: closing %s failed: %s", manager.name, exc)
        return False
    return True


@quiet_broken_pipe
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    setup_logging(args)
    try:
        kwargs = manager_kwargs(args.seed, args.manager_config)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        log.error("manager-agent: bad --manager-config %s: %s", args.manager_config, exc)
        return 2
    try:
        manager = load_manager(args.manager, **kwargs)
        transport = TransportConfig.from_namespace(args)
        keys = KeySpace(args.prefix)
    except (ValueError, OSError) as exc:  # OSError: a log or TensorBoard path it cannot open
        log.error("manager-agent: %s", exc)
        return 2
    manager_id = args.manager_id or f"manager-{uuid.uuid4().hex[:8]}"
    agent = Agent(manager, log=log.warning)  # a dropped episode or a failed decision
    signals = StopSignals().arm()
    exit_with_parent()  # a job's manager never outlives the job that started it
    try:
        link = ManagerLink.open(
            transport,
            keys,
            manager_id,
            None if args.batch else agent.handle,  # --batch: pull mode, one call per batch
            sims=args.sims,
            on_sim_lost=agent.sim_lost,
        )
    except KeyboardInterrupt:  # stopped while joining: the session is closed already
        signals.disarm()
        return 0 if close_manager(manager) else 1
    except Exception as exc:
        signals.disarm()
        log.error("manager-agent: cannot open the Zenoh link: %s", zenoh_error_text(exc))
        return 2
    log.info(
        f"manager-agent: {manager_id} serving {args.sims!r} under {args.prefix!r} with {manager.name}"
    )
    try:
        while not (args.episodes and agent.stats.episodes_ended >= args.episodes):
            if args.batch:
                serve_batch(link, agent, timeout_s=0.1)
            else:
                time.sleep(0.1)
    except KeyboardInterrupt:
        pass  # a clean stop: the summary below still prints
    finally:
        signals.disarm()
        link.close()
        closed = close_manager(manager)
    if not closed:
        return 1
    st = agent.stats
    log.info(
        f"manager-agent: {manager_id} done: {st.decisions} decisions, {st.episodes_ended} episodes "
        f"ended ({st.goals} goals), {st.dropped} dropped, link {link.stats}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

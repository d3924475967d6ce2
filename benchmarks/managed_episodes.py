"""What running the manager in another process costs a managed experiment.

    hybrid-bench managed_episodes [--seeds 0:10] [--tasks left,right,straight] [--rounds 3]
                                  [--concurrent 2,4,8] [--team night1_colorblind1] [--check]
                                  [--manager sac --manager-config eval.toml [--batch]] [--json]

Kinds of pass over the same episodes, interleaved in rounds (the order rotates each round) so
that machine noise hits them alike, all in one run:

``inproc``
    sim_server's managed run loop (``EpisodeRunner.run_managed``) with the random manager called
    in-process, through the same ``Agent`` bookkeeping ``manager-agent`` runs; no transport.
``remote``
    the same loop over a real ``SimulatorLink``, answered by a real ``manager-agent --manager
    random`` process over Zenoh on loopback (two processes). Gives the episodes/s ratio.
``paired``
    like ``remote``, and at every decision also one bare Zenoh round trip of the same pattern
    (this process puts the event's bytes, a responder process answers with a delegation-sized
    payload, the wait is the same timed lock wait) and, for attribution, one protocol-only
    round trip (``SimulatorLink.request`` to a ``ManagerLink`` whose handler returns
    ``drivers[0]``: the protocol without ``manager_agent``), in an order that rotates from one
    decision to the next. All three see the same conditions (just after the simulator
    stepped), so remote / bare is the cost of the whole stack per decision.
``remote-kK`` (one per ``--concurrent`` K)
    like ``remote``, with the simulator running K episodes of the plan at once
    (``sim-server --concurrent K``, ``sim_server.server.ConcurrentRun``): while one episode
    waits for its delegation the others step. Also records how long the simulator is blocked
    in each wait (the part of the round trip the stepping did not hide).

Every pass starts from a fresh manager with the same seed (the remote one is a new process per
pass). The default manager draws from the event alone (the built-in ``event-random``), so every
pass, whatever K, plays *identical* episodes: the benchmark checks it (K > 1 finishes them in
another order), and a difference in speed cannot come from different episodes. So does a
greedy SAC from a checkpoint (``--manager sac --manager-config`` a TOML with ``checkpoint``
and ``greedy = true``: the suite's evaluation manager), whose forward pass the in-process arm
pays at every decision and a remote run moves to the manager's core. Targets: p50 of
a remote decision <= 1.5x p50 of the bare round trip; remote episodes/s with concurrent
episodes >= 1.0x in-process (reported). ``--check`` makes a missed round-trip target the exit
status (1).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

from benchmarks.bare import BareRequester, responder_process
from benchmarks.managed_links import (
    EpisodeCollector,
    InProcessLink,
    References,
    TimedLink,
    WaitTimedLink,
    _quiet,
    _serve_reference,
)
from benchmarks.managed_report import Totals, print_report, report, run_queue_s
from experiments.processes import free_port
from manager_agent.agent import Agent
from manager_agent.managers import load_manager
from manager_agent.managers.loading import manager_kwargs
from protocol import (
    MAX_CONCURRENT,
    Delegation,
    Intervention,
    KeySpace,
    SimulatorLink,
    make_hello,
)
from protocol.program import ProgramParser, positive
from protocol.transport import TransportConfig, open_session
from sim_server.arguments import parse_seeds, parse_tasks
from sim_server.episodes import TASKS, Episode, Scenario, ScenarioConfig
from sim_server.episodes.observation import ObservationBuilder
from sim_server.server import EpisodeRunner
from sim_server.teams import load_team
from sim_server.wire import to_event

MANAGER = "event-random"
SIM_ID = "bench-sim"
PROTOCOL_ONLY_ID = "bench-protocol-only-sim"
WARMUP = [("left", 100_000)]  # one episode before each timed pass, outside the timing
ROOT = Path(__file__).resolve().parent.parent


# --- the benchmark ---------------------------------------------------------------------------------


class _Bench:
    def __init__(self, args: argparse.Namespace, manager_kwargs: dict[str, Any]) -> None:
        self.args = args
        self.manager_kwargs = manager_kwargs
        self.team = load_team(args.team)
        self.scenario = Scenario(ScenarioConfig())
        observer = ObservationBuilder(self.scenario, self.team)
        self.hello = make_hello(
            SIM_ID,
            team=self.team.name,
            drivers=self.team.driver_names,
            tasks=TASKS,
            obs_names=observer.names,
            obs_units=observer.units,
            reply_timeout_s=2.0,
        )
        self.episodes = [(t, s) for s in args.seeds for t in args.tasks]
        self.prefix = f"benchme{os.getpid()}"
        self.ref_prefix = f"benchref{os.getpid()}"  # the reference responders: kept apart
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.logs = Path(tempfile.mkdtemp(prefix="managed_episodes-"))
        self.n_managers = 0

    def _run(
        self, link: InProcessLink | TimedLink | WaitTimedLink, totals: Totals, k: int = 1
    ) -> None:
        """One pass: the warm-up episode, then the timed episodes, through sim_server's loop
        (``k`` episodes at once)."""
        collect = EpisodeCollector()
        runner = EpisodeRunner(self.scenario, self.team, collect, log=_quiet)  # type: ignore[arg-type]
        runner.run_managed(WARMUP, link, 5.0, concurrent=k)  # type: ignore[arg-type]
        del collect.played[:]
        if isinstance(link, TimedLink):
            for samples in (link.remote_s, link.bare_s, link.protocol_s):
                samples.clear()
        if isinstance(link, WaitTimedLink):
            link.wait_s.clear()
        q0 = run_queue_s()
        t0, c0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
        runner.run_managed(self.episodes, link, 5.0, concurrent=k)  # type: ignore[arg-type]
        wall, main = time.perf_counter() - t0, time.thread_time() - m0
        totals.add(wall, collect.played)
        if q0 is not None and (q1 := run_queue_s()) is not None:
            totals.asleep_s += wall - main - (q1 - q0)  # neither running nor waiting for a CPU
        totals.cpu_s += time.process_time() - c0  # this process, Zenoh's threads included
        totals.main_s += main  # the run loop's thread alone
        if isinstance(link, TimedLink):
            totals.remote_s += link.remote_s
            totals.bare_s += link.bare_s
            totals.protocol_s += link.protocol_s
        if isinstance(link, WaitTimedLink):
            totals.wait_s += link.wait_s

    def inproc(self, totals: Totals) -> None:
        """One pass with a fresh manager (same seed) called in this process."""
        agent = Agent(load_manager(self.args.manager, **self.manager_kwargs), log=_quiet)
        self._run(InProcessLink(self.hello, agent), totals)

    def remote(
        self, link: SimulatorLink, refs: References | None, totals: Totals, k: int | None = None
    ) -> None:
        """One pass against a fresh manager-agent process (a fresh random stream); ``k``: an arm
        of k episodes at once (None: the remote or paired arm, one at a time)."""
        self.n_managers += 1
        manager_id = f"bench-manager-{self.n_managers}"
        err = open(self.logs / f"{manager_id}.err", "wb")  # noqa: SIM115 - closed below
        proc = subprocess.Popen(
            [
                str(Path(sys.executable).with_name("manager-agent")),
                "--manager",
                self.args.manager,
                "--seed",
                str(self.args.seed),
                "--prefix",
                self.prefix,
                "--connect",
                self.endpoint,
                "--manager-id",
                manager_id,
                "--sims",
                link.hello.sim_id,
                *(
                    ["--manager-config", str(self.args.manager_config)]
                    if self.args.manager_config
                    else []
                ),
                *(["--batch"] if self.args.batch else []),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            if not link.wait_for_manager(30.0, manager_id):
                raise RuntimeError(f"{manager_id} did not come up (log in {self.logs})")
            if k is None:  # the remote and paired arms
                self._run(TimedLink(link, refs), totals)
            else:
                self._run(WaitTimedLink(link), totals, k)
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            err.close()
        # The next pass must wait for *its* manager, not see this one's token linger.
        deadline = time.monotonic() + 10.0
        while manager_id in link.managers_alive() and time.monotonic() < deadline:
            time.sleep(0.01)

    def run(self) -> dict[str, Any]:
        args = self.args
        event_size = len(self._sample_event().encode())
        reply_size = len(
            Delegation.answer(self._sample_event(), "human", "bench-manager-1").encode()
        )
        ks = self.args.concurrent
        modes = {"inproc": Totals(), "remote": Totals(), "paired": Totals()}
        modes |= {f"remote-k{k}": Totals() for k in ks}
        session = open_session(TransportConfig(listen=(self.endpoint,)))
        cmd = [sys.executable, "-m", "benchmarks.managed_episodes", "--serve-reference"]
        cmd += [self.ref_prefix, self.endpoint, str(reply_size)]
        try:
            with responder_process(cmd, session, f"{self.ref_prefix}/bare/stop", ROOT, None):
                bare = BareRequester(session, KeySpace(f"{self.ref_prefix}/bare"))
                payload = b"e" * event_size
                deadline = time.monotonic() + 10.0
                while not bare.request(payload, 0.2):  # until the responder's subscriber is matched
                    if time.monotonic() > deadline:
                        raise RuntimeError("the bare responder does not answer")
                twin_hello = self.hello.replace(sim_id=PROTOCOL_ONLY_ID)
                with contextlib.ExitStack() as stack:
                    link = stack.enter_context(
                        SimulatorLink(session, KeySpace(self.prefix), self.hello)
                    )
                    twin = stack.enter_context(
                        SimulatorLink(session, KeySpace(self.ref_prefix), twin_hello)
                    )
                    # One simulator per K (its hello announces K), each served by its own manager.
                    klinks = {
                        k: stack.enter_context(
                            SimulatorLink(
                                session,
                                KeySpace(self.prefix),
                                self.hello.replace(sim_id=f"{SIM_ID}-k{k}", concurrent=k),
                            )
                        )
                        for k in ks
                    }
                    if not twin.wait_for_manager(30.0):
                        raise RuntimeError("the protocol-only responder did not come up")
                    refs = References(bare, twin)
                    for r in range(args.rounds):
                        order = list(modes)
                        order = order[r % len(order) :] + order[: r % len(order)]
                        for mode in order:
                            if mode == "inproc":
                                self.inproc(modes[mode])
                            elif mode.startswith("remote-k"):
                                k = int(mode.removeprefix("remote-k"))
                                self.remote(klinks[k], None, modes[mode], k)
                            else:
                                self.remote(link, refs if mode == "paired" else None, modes[mode])
                        print(f"  round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
                    link_stats = link.stats
                    for k, klink in klinks.items():
                        modes[f"remote-k{k}"].link = klink.stats
        finally:
            session.close()
        shutil.rmtree(self.logs, ignore_errors=True)  # kept only when a pass failed
        return report(
            modes,
            link_stats,
            (event_size, reply_size),
            team=self.team.name,
            episodes_per_pass=len(self.episodes),
            rounds=args.rounds,
            ks=ks,
        )

    def _sample_event(self) -> Intervention:
        """A start event of this team: the payload size of the bare round trip's check."""
        ep = Episode(self.scenario, self.team, "left", 0)
        return to_event(SIM_ID, 0, ep, ep.next_point())


def _ks(text: str) -> list[int]:
    try:
        ks = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        ks = [0]
    if any(not 1 <= k <= MAX_CONCURRENT for k in ks):
        raise argparse.ArgumentTypeError(
            f"expected a comma list of integers from 1 to {MAX_CONCURRENT}, got {text!r}"
        )
    return sorted(set(ks))


def main(argv: list[str]) -> int:
    parser = ProgramParser(prog="hybrid-bench managed_episodes", description=__doc__)
    parser.add_argument("--team", default="night1_colorblind1", help="built-in team or .toml")
    parser.add_argument("--seeds", type=parse_seeds, default="0:10", help="A:B or a comma list")
    parser.add_argument(
        "--tasks", type=parse_tasks, default="left,right,straight", help="comma list"
    )
    parser.add_argument(
        "--rounds", type=positive(int), default=3, help="rounds of the three passes"
    )
    parser.add_argument(
        "--concurrent",
        type=_ks,
        default="2,4,8",
        metavar="K,K,...",
        help="the remote arms with K episodes at once (empty: none)",
    )
    parser.add_argument(
        "--manager",
        default=MANAGER,
        help="the manager on both sides (the default draws from the event alone: every K "
        "plays the same episodes)",
    )
    parser.add_argument(
        "--manager-config",
        type=Path,
        default=None,
        metavar="TOML",
        help="the manager's keyword arguments on both sides, e.g. a SAC checkpoint with "
        "greedy = true (the suite's evaluation manager: it too decides from the event alone)",
    )
    parser.add_argument(
        "--batch",
        action="store_true",
        help="the remote manager decides every waiting event in one call (manager-agent --batch)",
    )
    parser.add_argument("--seed", type=int, default=0, help="the manager's seed")
    parser.add_argument("--check", action="store_true", help="exit 1 when the target is missed")
    parser.add_argument("--json", action="store_true", help="also print a JSON line")
    parser.add_argument(
        "--serve-reference",
        nargs=3,
        metavar=("PREFIX", "CONNECT", "SIZE"),
        help=argparse.SUPPRESS,
    )
    args = parser.parse_args(argv)
    if args.serve_reference:
        prefix, connect, size = args.serve_reference
        return _serve_reference(prefix, connect, int(size))
    try:
        kwargs = manager_kwargs(args.seed, args.manager_config)  # as manager-agent reads them
        load_manager(args.manager, **kwargs)  # a bad name or config: one line, before any pass
    except (OSError, tomllib.TOMLDecodeError, ValueError) as exc:
        where = f" --manager-config {args.manager_config}" if args.manager_config else ""
        print(f"hybrid-bench managed_episodes: bad --manager{where}: {exc}", file=sys.stderr)
        return 2
    res = _Bench(args, kwargs).run()
    print_report(res)
    if args.json:
        print(json.dumps(res))
    if not res["identical_episodes"]:
        print("managed_episodes: the passes played different episodes", file=sys.stderr)
        return 1
    return 1 if (args.check and not res["target_met"]) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

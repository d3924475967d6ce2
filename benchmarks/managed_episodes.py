"""What running the manager in another process costs a managed experiment.

    hybrid-bench managed_episodes [--seeds 0:10] [--tasks left,right,straight] [--rounds 3]
                                  [--team night1_colorblind1] [--check] [--json]

Three kinds of pass over the same episodes, interleaved in rounds (the order rotates each
round) so that machine noise hits them alike, all in one run:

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

Every pass starts from a fresh random manager with the same seed (the remote one is a new
process per pass), so every pass plays *identical* episodes: the benchmark checks it, and a
difference in speed cannot come from different episodes. Target: p50 of a remote decision
<= 1.5x p50 of the bare round trip. ``--check`` makes a missed target the exit status (1).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.bare import BareRequester
from benchmarks.managed_links import (
    InProcessLink,
    Played,
    References,
    TimedLink,
    _Collect,
    _quiet,
    _serve_reference,
)
from benchmarks.protocol_roundtrip import _pct
from experiments.processes import free_port
from manager_agent.agent import Agent
from manager_agent.managers import load_manager
from protocol import (
    Delegation,
    Intervention,
    KeySpace,
    SimulatorLink,
    make_hello,
)
from protocol.program import ProgramParser, positive
from protocol.transport import TransportConfig, open_session
from sim_server.cli import parse_seeds, parse_tasks
from sim_server.episodes import TASKS, Episode, Scenario, ScenarioConfig
from sim_server.episodes.observation import ObservationBuilder
from sim_server.server import EpisodeRunner
from sim_server.teams import load_team
from sim_server.wire import to_event

TARGET_RATIO = 1.5
SIM_ID = "bench-sim"
PROTOCOL_ONLY_ID = "bench-protocol-only-sim"
WARMUP = [("left", 100_000)]  # one episode before each timed pass, outside the timing
ROOT = Path(__file__).resolve().parent.parent


# --- the benchmark ---------------------------------------------------------------------------------


@dataclass
class Totals:
    """One mode's sums over every timed pass."""

    seconds: float = 0.0
    episodes: int = 0
    decisions: int = 0
    steps: int = 0
    remote_s: list[float] = field(default_factory=list)
    bare_s: list[float] = field(default_factory=list)
    protocol_s: list[float] = field(default_factory=list)
    played: list[list[Played]] = field(default_factory=list)

    def add(self, seconds: float, played: list[Played]) -> None:
        self.seconds += seconds
        self.episodes += len(played)
        self.decisions += sum(len(p.decisions) for p in played)
        self.steps += sum(p.steps for p in played)
        self.played.append(played)


class _Bench:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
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
        self.episodes = [(t, s) for s in parse_seeds(args.seeds) for t in parse_tasks(args.tasks)]
        self.prefix = f"benchme{os.getpid()}"
        self.ref_prefix = f"benchref{os.getpid()}"  # the reference responders: kept apart
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.logs = Path(tempfile.mkdtemp(prefix="managed_episodes-"))
        self.n_managers = 0

    def _run(self, link: InProcessLink | TimedLink, totals: Totals) -> None:
        """One pass: the warm-up episode, then the timed episodes, through sim_server's loop."""
        collect = _Collect()
        runner = EpisodeRunner(self.scenario, self.team, collect, log=_quiet)  # type: ignore[arg-type]
        runner.run_managed(WARMUP, link, 5.0)  # type: ignore[arg-type]
        del collect.played[:]
        if isinstance(link, TimedLink):
            for samples in (link.remote_s, link.bare_s, link.protocol_s):
                samples.clear()
        t0 = time.perf_counter()
        runner.run_managed(self.episodes, link, 5.0)  # type: ignore[arg-type]
        totals.add(time.perf_counter() - t0, collect.played)
        if isinstance(link, TimedLink):
            totals.remote_s += link.remote_s
            totals.bare_s += link.bare_s
            totals.protocol_s += link.protocol_s

    def inproc(self, totals: Totals) -> None:
        """One pass with a fresh manager (same seed) called in this process."""
        agent = Agent(load_manager(self.args.manager, seed=self.args.seed), log=_quiet)
        self._run(InProcessLink(self.hello, agent), totals)

    def remote(self, link: SimulatorLink, refs: References | None, totals: Totals) -> None:
        """One pass against a fresh manager-agent process (a fresh random stream)."""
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
                SIM_ID,
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            if not link.wait_for_manager(30.0, manager_id):
                raise RuntimeError(f"{manager_id} did not come up (log in {self.logs})")
            self._run(TimedLink(link, refs), totals)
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
        modes = {"inproc": Totals(), "remote": Totals(), "paired": Totals()}
        session = open_session(TransportConfig(listen=(self.endpoint,)))
        echo = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "benchmarks.managed_episodes",
                "--serve-reference",
                self.ref_prefix,
                self.endpoint,
                str(reply_size),
            ],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert echo.stdout is not None
            echo.stdout.readline()  # "ready"
            bare = BareRequester(session, KeySpace(f"{self.ref_prefix}/bare"))
            payload = b"e" * event_size
            deadline = time.monotonic() + 10.0
            while not bare.request(payload, 0.2):  # until the responder's subscriber is matched
                if time.monotonic() > deadline:
                    raise RuntimeError("the bare responder does not answer")
            twin_hello = self.hello.replace(sim_id=PROTOCOL_ONLY_ID)
            with (
                SimulatorLink(session, KeySpace(self.prefix), self.hello) as link,
                SimulatorLink(session, KeySpace(self.ref_prefix), twin_hello) as twin,
            ):
                if not twin.wait_for_manager(30.0):
                    raise RuntimeError("the protocol-only responder did not come up")
                refs = References(bare, twin)
                for r in range(args.rounds):
                    order = ["inproc", "remote", "paired"]
                    order = order[r % 3 :] + order[: r % 3]
                    for mode in order:
                        if mode == "inproc":
                            self.inproc(modes[mode])
                        else:
                            self.remote(link, refs if mode == "paired" else None, modes[mode])
                    print(f"  round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
                link_stats = link.stats
            session.put(f"{self.ref_prefix}/bare/stop", b"")
            echo.wait(10)
        finally:
            if echo.poll() is None:
                echo.kill()
                echo.wait()
            session.close()
        shutil.rmtree(self.logs, ignore_errors=True)  # kept only when a pass failed
        return self._report(modes, link_stats, event_size, reply_size)

    def _sample_event(self) -> Intervention:
        """A start event of this team: the payload size of the bare round trip's check."""
        ep = Episode(self.scenario, self.team, "left", 0)
        return to_event(SIM_ID, 0, ep, ep.next_point())

    def _report(
        self, modes: dict[str, Totals], link_stats: Any, event_size: int, reply_size: int
    ) -> dict[str, Any]:
        reference = modes["inproc"].played[0]
        identical = all(p == reference for t in modes.values() for p in t.played)
        us = 1e6
        paired = modes["paired"]
        res: dict[str, Any] = {
            "team": self.team.name,
            "episodes_per_pass": len(self.episodes),
            "rounds": self.args.rounds,
            "event_bytes": event_size,
            "reply_bytes": reply_size,
            "identical_episodes": identical,
            "link": {
                "accepted": link_stats.accepted,
                "timeouts": link_stats.timeouts,
                "no_manager": link_stats.no_manager,
                "rejected": link_stats.rejected,
            },
        }
        for name, t in modes.items():
            res[f"{name}_episodes_per_s"] = t.episodes / t.seconds
            res[f"{name}_decisions"] = t.decisions
            res[f"{name}_ms_per_episode"] = 1e3 * t.seconds / t.episodes
        res["episodes_per_s_ratio"] = res["remote_episodes_per_s"] / res["inproc_episodes_per_s"]
        remote, inproc = modes["remote"], modes["inproc"]
        res["throughput_cost_per_decision_us"] = (
            us * (remote.seconds - inproc.seconds) / remote.decisions
        )
        res["remote_decision_p50_us"] = _pct(remote.remote_s, 0.5) * us
        res["paired_remote_p50_us"] = _pct(paired.remote_s, 0.5) * us
        res["paired_remote_p99_us"] = _pct(paired.remote_s, 0.99) * us
        res["paired_remote_mean_us"] = statistics.fmean(paired.remote_s) * us
        res["paired_bare_p50_us"] = _pct(paired.bare_s, 0.5) * us
        res["paired_bare_p99_us"] = _pct(paired.bare_s, 0.99) * us
        res["paired_bare_mean_us"] = statistics.fmean(paired.bare_s) * us
        res["paired_protocol_only_p50_us"] = _pct(paired.protocol_s, 0.5) * us
        res["paired_protocol_only_mean_us"] = statistics.fmean(paired.protocol_s) * us
        res["decision_p50_ratio"] = res["paired_remote_p50_us"] / res["paired_bare_p50_us"]
        res["decision_mean_ratio"] = res["paired_remote_mean_us"] / res["paired_bare_mean_us"]
        res["protocol_only_p50_ratio"] = (
            res["paired_protocol_only_p50_us"] / res["paired_bare_p50_us"]
        )
        res["target_met"] = res["decision_p50_ratio"] <= TARGET_RATIO
        return res


def _print(res: dict[str, Any]) -> None:
    n = res["episodes_per_pass"]
    print(
        f"managed_episodes: team {res['team']}, {n} episodes per pass, {res['rounds']} rounds "
        f"of inproc/remote/paired (event {res['event_bytes']} B, reply {res['reply_bytes']} B)"
    )
    print(f"  identical episodes in every pass: {'yes' if res['identical_episodes'] else 'NO'}")
    for mode in ("inproc", "remote", "paired"):
        print(
            f"  {mode:<7}: {res[f'{mode}_episodes_per_s']:7.1f} episodes/s "
            f"({res[f'{mode}_ms_per_episode']:6.2f} ms/episode, "
            f"{res[f'{mode}_decisions']} decisions)"
        )
    print(
        f"  episodes/s remote / in-process: {res['episodes_per_s_ratio']:.3f} "
        f"(throughput cost {res['throughput_cost_per_decision_us']:.0f} us per remote decision)"
    )
    print(
        f"  per decision, paired: remote p50 {res['paired_remote_p50_us']:6.1f} us "
        f"(p99 {res['paired_remote_p99_us']:6.1f}, mean {res['paired_remote_mean_us']:6.1f})"
    )
    print(
        f"                        bare   p50 {res['paired_bare_p50_us']:6.1f} us "
        f"(p99 {res['paired_bare_p99_us']:6.1f}, mean {res['paired_bare_mean_us']:6.1f})"
    )
    print(
        f"               protocol-only   p50 {res['paired_protocol_only_p50_us']:6.1f} us "
        f"(mean {res['paired_protocol_only_mean_us']:6.1f}; ratio to bare "
        f"{res['protocol_only_p50_ratio']:.3f}: the links without manager_agent)"
    )
    print(
        f"  remote decision / bare round trip: p50 {res['decision_p50_ratio']:.3f}, "
        f"mean {res['decision_mean_ratio']:.3f} (target p50 <= {TARGET_RATIO}: "
        f"{'met' if res['target_met'] else 'MISSED'}); link {res['link']}"
    )


def main(argv: list[str]) -> int:
    parser = ProgramParser(prog="hybrid-bench managed_episodes", description=__doc__)
    parser.add_argument("--team", default="night1_colorblind1", help="built-in team or .toml")
    parser.add_argument("--seeds", default="0:10", help="A:B or a comma list")
    parser.add_argument("--tasks", default="left,right,straight", help="comma list")
    parser.add_argument(
        "--rounds", type=positive(int), default=3, help="rounds of the three passes"
    )
    parser.add_argument("--manager", default="random", help="the manager on both sides")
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
    res = _Bench(args).run()
    _print(res)
    if args.json:
        print(json.dumps(res))
    if not res["identical_episodes"]:
        print("managed_episodes: the passes played different episodes", file=sys.stderr)
        return 1
    return 1 if (args.check and not res["target_met"]) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

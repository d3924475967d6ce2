"""Scale: episodes/s of N simulators against one manager through one router.

    hybrid-bench scale [--sims 1,2,4] [--episodes-per-sim 90] [--manager random] [--no-acl]
                       [--hosts loopback|netns] [--delay-ms 0,2] [--delay-by netem|relay]
                       [--rounds 3] [--sim-arg ARGS] [--json]

For each N the deployment topology runs as local processes (``deploy/router.py`` with the
ACL config, one ``manager-agent``, N ``sim-server`` in client mode, each its own seeds). The
rate is measured between the first episode line written by any simulator and the moment the
last simulator exits, so process start-up (imports, Box2D, session opening) is left out: it
is the steady rate at which the manager serves N simulators at once. Every run is also
reconciled exactly (experiments.soak.reconcile), so a fast run that lost messages fails.

``--hosts netns`` puts every program on its own network host (``experiments/netns.py``, needs
root): the router in a hub namespace, the manager and each simulator in a namespace of its own
with a veth pair to the hub, real TCP across them, no other route. For each N the loopback
case runs first, in the same run, as the baseline; ``--delay-ms`` adds ``tc netem`` delays
(one-way, every link; a decision crosses four links) where the kernel has netem. The
namespaces separate the network, not the CPU: every process still shares this machine's cores.
``--delay-by relay`` makes the delays with a user-space TCP relay on the hub instead
(``experiments/delay_relay.py``), for kernels without netem; its arms are compared with its own
0 ms arm (``--delay-ms 0,2``) as well as with the direct netns and loopback arms.
``--sim-arg`` passes arguments through to every ``sim-server`` (e.g. ``--sim-arg
"--concurrent 4"``). The namespaces are named after this process and removed on every exit
(Ctrl-C, SIGTERM, an error); those of a killed earlier run are removed at the next start.

``ms/decision`` is each simulator's wall time per decision in the steady window (N / the
decisions per second): one decision interval stepped plus one round trip through the router;
the difference between the hosts is what the network path adds.

What limits it on a small machine: every simulator, the manager and the router are separate
processes, so beyond the core count they share CPU; the manager serves events one at a time
(ManagerLink dispatch lock), so it saturates first when decisions are expensive.
"""

from __future__ import annotations

import json
import shlex
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks import tcp_rtt
from benchmarks.scale_rows import LOOPBACK, Arm, against_relay_0, line, rates, schedule, summary
from experiments.netns import Hosts, NetnsUnavailable, sweep_stale
from experiments.processes import count_episodes, free_port
from experiments.soak import reconcile
from experiments.topology import Stack, client_config, manager_summary, parse_stats
from protocol.program import ProgramParser, int_list, positive

TASKS = "left,right,straight"
PROG = "hybrid-bench scale"


def sim_roles(n: int) -> list[str]:
    return [f"sim-{i}" for i in range(n)]


def wraps(hosts: Hosts | None, n: int) -> dict[str, list[str]]:
    """Stack.wrap for the arm: every program's ``ip netns exec`` prefix (none on loopback)."""
    if hosts is None:
        return {}
    return {"router": hosts.wrap(), "manager": hosts.wrap("manager")} | {
        sid: hosts.wrap(sid) for sid in sim_roles(n)
    }


def start_relay(stack: Stack, hosts: Hosts, n: int, delay_ms: float) -> None:
    """The delay relay on the hub, on every host's link at the stack's port, in front of the
    router (which then listens on the hub's loopback only); returns once it listens."""
    listen = [f"{hosts.hub_address(r)}:{stack.port}" for r in ["manager", *sim_roles(n)]]
    argv = [sys.executable, "-m", "experiments.delay_relay", "--to", f"127.0.0.1:{stack.port}"]
    argv += [a for addr in listen for a in ("--listen", addr)] + ["--delay-ms", str(delay_ms)]
    stack.start("relay", argv, role="router").wait_text("relay: ready", 20.0)


def run_once(
    n: int,
    per_sim: int,
    manager: str,
    acl: bool,
    log_dir: Path,
    batch: bool = False,
    *,
    arm: Arm = LOOPBACK,
    hosts: Hosts | None = None,
    sim_args: tuple[str, ...] = (),
    round_: int = 0,
) -> dict[str, object]:
    """One measurement with ``n`` simulators of ``per_sim`` episodes each, on ``hosts`` (the
    netns hosts, whose delay is already set) or on loopback (None)."""
    seeds_per_sim = per_sim // len(TASKS.split(","))
    name = f"n{n}-r{round_}-{arm.label.replace(' ', '')}"
    results = [log_dir / f"{name}-sim-{i}.jsonl" for i in range(n)]
    on_hosts = hosts is not None
    with Stack(log_dir / name, acl=acl, wrap=wraps(hosts, n)) as stack:
        if hosts is not None and arm.relay:
            stack.router(listen_host="127.0.0.1")
            start_relay(stack, hosts, n, arm.delay_ms)
        else:
            stack.router(listen_host="0.0.0.0" if on_hosts else None)
        mgr = stack.manager(
            manager,
            "--seed",
            "0",
            *(["--batch"] if batch else []),
            connect_host=hosts.hub_address("manager") if hosts else None,
        )
        sims = [
            stack.sim(
                sid,
                "--reply-timeout",
                "10",
                *sim_args,
                seeds=f"{1000 + i * seeds_per_sim}:{1000 + (i + 1) * seeds_per_sim}",
                tasks=TASKS,
                results=results[i],
                connect_host=hosts.hub_address(sid) if hosts else None,
            )
            for i, sid in enumerate(sim_roles(n))
        ]
        first = None
        while any(s.running() for s in sims):
            if first is None and any(count_episodes(r) for r in results):
                first = (time.monotonic(), sum(count_episodes(r) for r in results))
            time.sleep(0.01)
        end = time.monotonic()
        codes = [s.popen.wait() for s in sims]
        if first is None:
            last = [s.err().strip().splitlines()[-1] for s in sims if s.err().strip()]
            raise RuntimeError(
                f"N={n} {arm.label}: no episode was recorded (exit codes {codes}): "
                + " | ".join(last)
            )
        mgr.stop()
        counts, bad = reconcile(
            results,
            [parse_stats(s.err(), "SimulatorStats") for s in sims],
            manager_summary(mgr.err()),
        )
    total = counts["episodes (results files)"]
    return {
        "sims": n,
        "hosts": arm.hosts,
        "delay_ms": arm.delay_ms,
        "relay": arm.relay,
        "episodes": total,
        "decisions": counts["decisions (manager)"],
        **rates(total, counts["decisions (manager)"], n, first, end),
        "reconciled": not bad and not any(codes),
        "mismatches": bad,
    }


def _delays(text: str) -> list[float]:
    try:
        ds = [float(x) for x in text.split(",")]
    except ValueError:
        ds = []
    if not ds or min(ds) < 0 or max(ds) > 10_000:
        raise ValueError(f"--delay-ms: a comma list of delays in ms, 0..10000, got {text!r}")
    return ds


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def probe(hosts: Hosts) -> str:
    """The bare TCP round trip on loopback and from a simulator's host to the hub (veth), as
    one line: the network path's own share of a decision."""
    loop = tcp_rtt.measure([], [], "127.0.0.1", free_port())
    veth = tcp_rtt.measure(hosts.wrap(), hosts.wrap("sim-0"), hosts.hub_address("sim-0"), 7000)
    return (
        f"{PROG}: bare TCP round trip (600 B / 100 B): loopback p50 {loop[0]:.0f} us "
        f"(p99 {loop[1]:.0f}), simulator host -> hub p50 {veth[0]:.0f} us (p99 {veth[1]:.0f}); "
        "a decision crosses two such links"
    )


def measure(args: Any, ns: list[int], arms: list[Arm], log_dir: Path) -> list[dict[str, Any]]:
    """Every (N, round, arm) run (``schedule``); the netns hosts are made once for the largest
    N and removed however this ends. Each row's ``vs_loopback``: its episodes/s over the
    loopback row of the same N and round."""
    sim_args = tuple(a for text in args.sim_arg for a in shlex.split(text))
    rows: list[dict[str, Any]] = []
    bases: dict[tuple[int, int], dict[str, Any]] = {}
    hosts = None
    try:
        if any(a.hosts == "netns" for a in arms):
            for stale in sweep_stale():
                print(f"{PROG}: removed namespace {stale} of an earlier run", file=sys.stderr)
            hosts = Hosts(["manager", *sim_roles(max(ns))]).open()
            if not args.json:
                print(probe(hosts), flush=True)
            if any(a.delay_ms > 0 and not a.relay for a in arms):
                hosts.set_delay(max(a.delay_ms for a in arms))  # fails early without netem
            if not args.json:
                print(
                    f"{PROG}: netns hosts {hosts.tag}*: router on the hub, the manager and each "
                    "simulator on a host of its own (veth, real TCP); they still share this "
                    "machine's cores",
                    flush=True,
                )
        for n, round_, arm in schedule(ns, arms, args.rounds):
            on = hosts if arm.hosts == "netns" else None
            netem = 0.0 if arm.relay else arm.delay_ms
            if on is not None and on.delay_ms != netem:
                on.set_delay(netem)
            row = run_once(
                n,
                args.episodes_per_sim,
                args.manager,
                not args.no_acl,
                log_dir,
                args.batch,
                arm=arm,
                hosts=on,
                sim_args=sim_args,
                round_=round_,
            )
            row["round"] = round_
            base = row if arm.hosts == "loopback" else bases[(n, round_)]
            bases[(n, round_)] = base
            if base is not row and base["episodes_per_s"]:
                row["vs_loopback"] = round(row["episodes_per_s"] / base["episodes_per_s"], 3)
            rows.append(row)
            if not args.json:
                print(line(row, base), flush=True)
    finally:
        if hosts is not None:
            hosts.close()
    return against_relay_0(rows)


def main(argv: list[str] | None = None) -> int:
    ap = ProgramParser(prog=PROG, description=__doc__)
    ap.add_argument(
        "--sims", type=int_list(1), default="1,2,4", help="comma list of simulator counts"
    )
    ap.add_argument(
        "--episodes-per-sim", type=positive(int), default=90, help="a multiple of 3 (tasks)"
    )
    ap.add_argument("--manager", default="random", help="the manager-agent's --manager")
    ap.add_argument("--no-acl", action="store_true", help="an open router, no credentials")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--batch", action="store_true", help="the manager decides in batches")
    ap.add_argument(
        "--hosts",
        choices=("loopback", "netns"),
        default="loopback",
        help="netns: also every program on its own network-namespace host (root), against "
        "loopback in the same run",
    )
    ap.add_argument(
        "--delay-ms",
        default="0",
        help="with --hosts netns: comma list of one-way link delays, one arm each",
    )
    ap.add_argument(
        "--delay-by",
        choices=("netem", "relay"),
        default="netem",
        help="how a delay is made: tc netem (the kernel's), or a user-space TCP relay on the "
        "hub (where the kernel has no netem; its 0 ms arm is the baseline)",
    )
    ap.add_argument(
        "--rounds", type=positive(int), default=1, help="repetitions of every arm, interleaved"
    )
    ap.add_argument(
        "--sim-arg",
        action="append",
        default=[],
        metavar="ARGS",
        help="arguments for every sim-server, shell-split (repeatable)",
    )
    args = ap.parse_args(argv)
    ns = args.sims
    try:
        delays = _delays(args.delay_ms)
    except ValueError as exc:
        ap.error(str(exc))
    if args.hosts == "loopback" and delays != [0.0]:
        ap.error("--delay-ms needs --hosts netns (loopback has no link to delay)")
    missing = [
        sid for sid in sim_roles(max(ns)) if not args.no_acl and not client_config(sid).exists()
    ]
    if missing:
        ap.error(
            f"no ACL identity for {missing[0]} in deploy/clients (deploy/generate.py --sims "
            f"{max(ns)}), or use --no-acl"
        )
    arms = [LOOPBACK]
    if args.hosts == "netns" and args.delay_by == "relay":
        arms += [Arm("netns")] + [Arm("netns", d, relay=True) for d in delays]
    elif args.hosts == "netns":
        arms += [Arm("netns", d) for d in delays]
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with tempfile.TemporaryDirectory(prefix="scale") as tmp:
            rows = measure(args, ns, arms, Path(tmp))
    except NetnsUnavailable as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; its processes and namespaces are removed", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        print(f"{PROG}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, old_term)
    if args.json:
        print(json.dumps(rows, indent=2))
    elif args.rounds > 1 or len(arms) > 1:
        print("medians over rounds (ratio: each round's arm / its loopback run, median):")
        for m in summary(rows):
            ratio = "" if m["vs_loopback"] is None else f", {m['vs_loopback']:.3f}x loopback"
            if m["vs_loopback_ci"]:
                ratio += " (mean's 95 % CI {:.2f}-{:.2f})".format(*m["vs_loopback_ci"])
            if m["vs_relay_0"] is not None:
                ratio += (
                    f", {m['vs_relay_0']:.3f}x relay 0 ms, "
                    f"{m['added_ms_per_decision']:+.2f} ms/decision"
                )
            print(
                f"  N={m['sims']} {m['arm']:19s}: {m['episodes_per_s']:7.2f} episodes/s, "
                f"{m['ms_per_decision']:6.3f} ms/decision{ratio} ({m['rounds']} rounds, "
                f"reconciled={m['reconciled']})"
            )
    return 0 if all(r["reconciled"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

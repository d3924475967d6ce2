"""SAC training speed: one team's training in-process as the suite's SAC cell runs it (660
episodes: 20 solo per driver, 20 random, 16 gradient steps after each learning episode), its
wall time and ms per update (wall and CPU: on a shared machine the CPU time is the steadier
figure), against another source tree's code in the same run.

    hybrid-bench sac_training [--team distracted_none] [--episodes 660] [--seed 0]
                              [--rounds 3] [--against TREE]

Each training runs in its own process (this file as a script, with ``TREE`` or this tree first
on PYTHONPATH, so each side imports its own code); the two sides alternate (ABBA), so a load
that changes during the run weighs on both. Each training's checkpoint state is digested (every
tensor's bytes, the replay and the random streams; the wall time and the config dict left
out: ``digest``): equal digests say
both trees trained the same networks bit for bit. Target (docs/benchmarks.md): a SAC cell's
CPU work down enough for the one-seed paper suite to take <= 8 min on 2 cores.
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

THIS_TREE = Path(__file__).resolve().parents[1]
SOLO, RANDOM = 20, 20  # the suite's schedule: solo episodes per driver, then random ones


def digest(value: object, h: hashlib._Hash | None = None) -> str:
    """A hash of a checkpoint state: tensors and arrays by their bytes, the rest by repr.
    Left out: ``wall_s`` (a time, different by nature) and ``config`` (a setting added at its
    default would differ by name alone; whatever a setting changes shows in the nets, the
    optimizers, the replay and the streams, which are hashed)."""
    import numpy as np
    import torch

    h = h or hashlib.sha256()
    if isinstance(value, dict):
        for k in sorted(value, key=repr):
            if k not in ("wall_s", "config"):
                h.update(repr(k).encode())
                digest(value[k], h)
    elif isinstance(value, list | tuple):
        for v in value:
            digest(v, h)
    elif isinstance(value, torch.Tensor):
        h.update(value.detach().contiguous().numpy().tobytes())
    elif isinstance(value, np.ndarray):
        h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(repr(value).encode())
    return h.hexdigest()


def train_once(team_name: str, episodes: int, seed: int) -> dict[str, object]:
    """One training in this process (with whatever code is on the path): its times and digest."""
    from experiments.train_inprocess import train
    from manager_agent.policies.sac_manager import SACManager
    from sim_server.episodes import Scenario
    from sim_server.teams import load_team

    manager = SACManager(seed=seed, solo_episodes=SOLO, random_episodes=RANDOM)
    inner, spent, cpu = manager.train, [0.0], [0.0]

    def timed(steps: int) -> dict[str, float]:
        t, c = time.perf_counter(), time.process_time()
        out = inner(steps)
        spent[0] += time.perf_counter() - t
        cpu[0] += time.process_time() - c
        return out

    manager.train = timed  # type: ignore[method-assign]
    t0, c0 = time.perf_counter(), time.process_time()
    train(manager, load_team(team_name), Scenario(), episodes)
    wall, total_cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "wall_s": wall,
        "cpu_s": total_cpu,
        "update_s": spent[0],
        "update_cpu_s": cpu[0],
        "updates": manager.updates,
        "digest": digest(manager.state()),
    }


def run_side(tree: Path, team: str, episodes: int, seed: int) -> dict[str, object]:
    """A training in a fresh process with ``tree``'s code."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    args = [sys.executable, __file__, "--one", team, str(episodes), str(seed)]
    done = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"training with {tree} failed: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.splitlines()[-1])


def spread(values: list[float]) -> str:
    return f"min {min(values):.3f} / median {statistics.median(values):.3f} / max {max(values):.3f}"


def main(argv: list[str]) -> int:
    from protocol.program import ProgramParser, positive

    ap = ProgramParser(prog="hybrid-bench sac_training", description=__doc__)
    ap.add_argument("--team", default="distracted_none", help="team name or file")
    ap.add_argument("--episodes", type=positive(int), default=660, help="episodes per training")
    ap.add_argument("--seed", type=int, default=0, help="the manager's seed (both sides)")
    ap.add_argument("--rounds", type=positive(int), default=3, help="trainings per side")
    ap.add_argument("--against", type=Path, default=None, metavar="TREE", help="baseline tree")
    args = ap.parse_args(argv)
    from sim_server.teams import load_team

    try:
        drivers = len(load_team(args.team).driver_names)
    except ValueError as exc:
        ap.error(str(exc))
    if args.episodes <= (before := SOLO * drivers + RANDOM):  # no update before these
        ap.error(f"--episodes must be > {before} ({SOLO} solo per driver, {RANDOM} random)")
    if args.against is not None and not (args.against / "manager_agent").is_dir():
        ap.error(f"--against {args.against}: not a source tree of this project (no manager_agent)")
    sides = {"this": THIS_TREE, **({"against": args.against} if args.against else {})}
    runs: dict[str, list[dict]] = {name: [] for name in sides}
    load = [os.getloadavg()[0]]
    for r in range(args.rounds):
        order = list(sides) if r % 2 == 0 else list(sides)[::-1]
        for name in order:
            runs[name].append(run_side(sides[name], args.team, args.episodes, args.seed))
        load.append(os.getloadavg()[0])
    result: dict[str, object] = {"team": args.team, "episodes": args.episodes, "load": load}
    for name, rs in runs.items():
        per = {"wall_s": [float(x["wall_s"]) for x in rs], "cpu_s": [float(x["cpu_s"]) for x in rs]}
        for key, spent in (("ms_per_update", "update_s"), ("cpu_ms_per_update", "update_cpu_s")):
            per[key] = [1e3 * float(x[spent]) / max(1, int(x["updates"])) for x in rs]
        print(f"{name} ({sides[name]}):")
        for key, values in per.items():
            print(f"  {key}: {spread(values)}")
        result[name] = {**per, "digests": sorted({str(x["digest"]) for x in rs})}
    if args.against:
        this, other = result["this"], result["against"]
        for key in ("wall_s", "cpu_s", "ms_per_update", "cpu_ms_per_update"):
            ratio = statistics.median(this[key]) / statistics.median(other[key])
            result[f"{key}_ratio"] = ratio
            print(f"{key} ratio (this / against, medians): {ratio:.3f}")
        result["identical"] = this["digests"] == other["digests"] and len(this["digests"]) == 1
        print(f"trained networks identical: {result['identical']}")
    print(f"load average (1 min) over the run: {', '.join(f'{x:.2f}' for x in load)}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--one"]:
        team, episodes, seed = sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
        print(json.dumps(train_once(team, episodes, seed)))
        raise SystemExit(0)
    raise SystemExit(main(sys.argv[1:]))

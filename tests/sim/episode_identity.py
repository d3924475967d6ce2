"""Episode identity across code versions: record a reference set of episodes with one version
of ``sim_server`` and compare it with another's, record for record (docs/benchmarks.md, "Where a
simulator step's time goes"). Not a test module: the set takes minutes to hours.

    PYTHONPATH=<code A> python tests/sim/episode_identity.py record A.pkl SEEDS REF_SEEDS [SCENARIOS]
    PYTHONPATH=<code B> python tests/sim/episode_identity.py record B.pkl SEEDS REF_SEEDS [SCENARIOS]
    python tests/sim/episode_identity.py compare A.pkl B.pkl     # exit 1 when any record differs

SEEDS per (scenario, team, task, asking rule, observe_detections) (grid: a sixth, at least 6);
REF_SEEDS per (scenario, team, task) of lookahead and oracle episodes (0: none); SCENARIOS a
comma list (default four_way,t_junction,grid). Every built-in team; decisions: the first driver,
the second, or a hash of (seed, point) in turn by seed. Per episode: the layout, every point
(seq, step, t, cues, onsets, driver, observation vector, terminal, outcome), every field of the
result, a snapshot / restore detour every fifth seed, and for seeds 0 and 1 every step's state
key, cues and detections; of a lookahead episode its result and contested points (the rollouts it
ran are reported, not compared: an exact saving may drop them). Keep the pickles outside the
repository.
"""

import hashlib
import pickle
import sys
import time
from dataclasses import asdict


def compare(a_path: str, b_path: str) -> int:
    with open(a_path, "rb") as f:
        a = pickle.load(f)
    with open(b_path, "rb") as f:
        b = pickle.load(f)

    def records(x: dict) -> set:  # what a lookahead cost may drop ("rollouts") is not a record
        return {k for k in x if k[0] != "rollouts"}

    for x in (a, b):  # a set recorded before 16 Dec 2026 kept the rollouts in the record
        for k, v in x.items():
            if k[0] == "lookahead" and len(v) == 3:
                x[k] = (v[0], v[2])

    if records(a) != records(b):
        print(f"different record sets: {len(records(a))} vs {len(records(b))}")
        return 1
    bad = [k for k in records(a) if a[k] != b[k]]
    ra, rb = (sum(v for k, v in x.items() if k[0] == "rollouts") for x in (a, b))
    print(f"{len(records(a))} records, {len(bad)} differ; lookahead rollouts {ra} vs {rb}")
    for k in bad[:5]:
        print("differs:", k)
    return 1 if bad else 0


def record(argv: list[str]) -> None:
    import sim_server
    from sim_server.episodes import Episode, Scenario, load_scenario
    from sim_server.references.lookahead import LookaheadBudget, lookahead
    from sim_server.references.oracle import oracle
    from sim_server.teams import builtin_team_files, load_team

    out = argv[0]
    n_seeds = int(argv[1])
    n_ref = int(argv[2])
    scenario_names = argv[3].split(",") if len(argv) > 3 else ["four_way", "t_junction", "grid"]
    teams_ = sorted(builtin_team_files())
    print(sim_server.__file__, file=sys.stderr)

    def mix(*xs):
        return int.from_bytes(hashlib.blake2b(repr(xs).encode(), digest_size=8).digest(), "little")

    def pt(p):
        return (
            p.seq,
            p.step,
            p.t,
            p.cues,
            tuple(sorted(p.onsets.items())),
            p.driver,
            p.obs,
            p.terminal,
            p.outcome,
        )

    def res(r):
        return repr(asdict(r))

    def decide_fn(seed, team, mode):
        names = team.driver_names
        if mode < len(names):
            return lambda p: names[mode]
        return lambda p: names[mix(seed, p.seq, p.step) % len(names)]

    def stepper(log):
        def on_step(ep, cues):
            log.append((ep.state_key(), cues, tuple(ep.detections(3)), ep.controller_index))

        return on_step

    records = {}
    t0 = time.time()
    scens = {n: Scenario(load_scenario(n)) for n in scenario_names}
    teams = {n: load_team(n) for n in teams_}
    for sn, sc in scens.items():
        for tn, team in teams.items():
            for task in sc.tasks:
                for rule in ("every_step", "periodic"):
                    for det in (False, True):
                        for seed in range(n_seeds if sn != "grid" else max(6, n_seeds // 6)):
                            mode = seed % 3
                            log = [] if seed < 2 else None
                            ep = Episode(
                                sc,
                                team,
                                task,
                                seed,
                                asking_rule=rule,
                                observe_detections=det,
                                on_step=stepper(log) if log is not None else None,
                            )
                            lay = (
                                *tuple((c.id, c.path.name, c.s, c.v, c.color) for c in ep.cars),
                                ep.s_goal,
                                ep.max_steps,
                            )
                            d = decide_fn(seed, team, mode)
                            pts = []
                            p = ep.next_point()
                            pts.append(pt(p))
                            k = 0
                            while not p.terminal:
                                if seed % 5 == 4 and k == 2:  # snapshot / restore detour
                                    snap = ep.snapshot()
                                    ep.delegate(team.driver_names[1])
                                    q = ep.next_point()
                                    pts.append(("detour", pt(q)))
                                    ep.restore(snap)
                                    pts.append(("key", ep.state_key()))
                                ep.delegate(d(p))
                                p = ep.next_point()
                                pts.append(pt(p))
                                k += 1
                            records[(sn, tn, task, rule, det, seed)] = (
                                lay,
                                pts,
                                res(ep.result()),
                                log,
                            )
            print(sn, tn, len(records), round(time.time() - t0), file=sys.stderr, flush=True)
    # references
    for sn in [n for n in ("four_way", "t_junction") if n in scens and n_ref]:
        sc = scens[sn]
        for tn in ("night1_colorblind1", "night1_fog1", "none_colorblind2"):
            team = teams[tn]
            for task in sc.tasks:
                for seed in range(n_ref):
                    for kg in (False, True):
                        ep = Episode(
                            sc, team, task, seed, asking_rule="periodic", observe_detections=kg
                        )
                        lr = lookahead(
                            ep,
                            team.driver_names[seed % 2],
                            LookaheadBudget(rollouts=2, screen=1, keep_glance=kg, holds=(0, 10)),
                        )
                        records[("lookahead", sn, tn, task, seed, kg)] = (
                            res(lr.result),
                            lr.contested,
                        )
                        records[("rollouts", sn, tn, task, seed, kg)] = lr.rollouts
                    ep = Episode(sc, team, task, seed)
                    o = oracle(ep, budget=60)
                    records[("oracle", sn, tn, task, seed)] = (
                        o.verdict,
                        o.expansions,
                        o.delegations,
                        res(ep.result()) if ep.done else None,
                    )
        print("refs", sn, len(records), round(time.time() - t0), file=sys.stderr, flush=True)
    with open(out, "wb") as f:
        pickle.dump(records, f)
    print("episodes", len(records), "s", round(time.time() - t0))


if __name__ == "__main__":
    if sys.argv[1:2] == ["compare"]:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    if sys.argv[1:2] == ["record"]:
        record(sys.argv[2:])
        sys.exit(0)
    sys.exit(__doc__)

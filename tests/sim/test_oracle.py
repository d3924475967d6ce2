"""The oracle: a bound that every solo driver's success lies under, whose found sequences
replay to the goal, and whose budget makes an unknown, never a verdict."""

from sim_server.episodes import Episode, Scenario
from sim_server.references.oracle import oracle
from sim_server.teams import load_team

SC = Scenario()
TEAM = load_team("night1_colorblind1")


def solo(task, seed, driver):
    return Episode(SC, TEAM, task, seed).run(lambda _p: driver).outcome == "goal"


def test_oracle_covers_every_solo_success_and_its_sequence_replays():
    for task in ("left", "straight"):
        for seed in range(700_000, 700_015):
            res = oracle(Episode(SC, TEAM, task, seed), budget=20_000)
            assert res.verdict in ("success", "failure")
            if solo(task, seed, "human") or solo(task, seed, "ai"):
                assert res.verdict == "success", (task, seed)
            if res.verdict == "success" and res.delegations:
                it = iter(res.delegations)
                replay = Episode(SC, TEAM, task, seed).run(lambda _p, it=it: next(it))
                assert replay.outcome == "goal"


def test_a_spent_budget_is_unknown():
    for seed in range(700_000, 700_030):
        res = oracle(Episode(SC, TEAM, "left", seed), budget=1)
        if res.verdict == "unknown":
            assert res.expansions == 1 and res.delegations == ()
            return
    raise AssertionError("no episode needed more than one expansion")

"""The lookahead, a causal bound: branches re-keyed to fresh draws, a choice that leaves the
episode as it was, per-task choice on a biased team, and never above what the oracle allows."""

import pytest

from sim_server.episodes import Episode, Scenario
from sim_server.perception import stream_seed
from sim_server.references import LookaheadBudget, lookahead, oracle
from sim_server.references.lookahead import choose
from sim_server.teams import load_team

SC = Scenario()
MIXED = load_team("night1_colorblind1")
BIASED = load_team("none_colorblind1")
SEEDS = range(710_000, 710_012)  # outside every test, training and calibration range


def test_stream_seeds_are_distinct_and_never_the_episodes_own():
    seeds = {stream_seed(s, j) for s in range(50) for j in range(1, 50)}
    assert len(seeds) == 50 * 49
    assert not seeds & set(range(50))
    with pytest.raises(ValueError, match="stream"):
        stream_seed(3, 0)


def test_rekeyed_draws_change_the_future_and_restore_brings_the_own_draws_back():
    """From the branch on, fresh draws: some episodes end otherwise; restoring the snapshot
    replays the episode's own future exactly."""
    changed = 0
    for seed in SEEDS:
        own = Episode(SC, MIXED, "left", seed).run(lambda _p: "ai")
        ep = Episode(SC, MIXED, "left", seed)
        ep.next_point()
        snap = ep.snapshot()
        ep.delegate("ai")
        ep.rekey_draws(1)
        point = ep.next_point()
        while not point.terminal:
            ep.delegate("ai")
            point = ep.next_point()
        changed += ep.result().steps != own.steps or ep.result().outcome != own.outcome
        ep.restore(snap)
        ep.delegate("ai")
        point = ep.next_point()
        while not point.terminal:
            ep.delegate("ai")
            point = ep.next_point()
        replay = ep.result()
        assert (replay.outcome, replay.steps) == (own.outcome, own.steps)
    assert changed > 0


def test_choose_leaves_the_episode_as_it_found_it():
    ep = Episode(SC, MIXED, "straight", SEEDS[0])
    ep.next_point()
    key = ep.state_key()
    pick, n, _ = choose(ep, "ai", LookaheadBudget(rollouts=4, screen=2))
    assert pick in MIXED.driver_names and n >= 2 * 2
    assert ep.state_key() == key


def test_lookahead_is_reproducible_and_under_the_oracle():
    budget = LookaheadBudget(rollouts=6, screen=2)
    for seed in SEEDS[:6]:
        a = lookahead(Episode(SC, MIXED, "left", seed), {"left": "ai"}, budget)
        b = lookahead(Episode(SC, MIXED, "left", seed), "ai", budget)
        assert a.result == b.result and a.rollouts == b.rollouts
        if a.result.outcome == "goal":
            assert oracle(Episode(SC, MIXED, "left", seed), budget=20_000).verdict == "success"


def test_on_a_biased_team_it_keeps_the_error_free_driver():
    """Ties go to the base rule, and the error-free driver is never beaten on the same draws."""
    budget = LookaheadBudget(rollouts=6, screen=2)
    for task in ("left", "straight"):
        for seed in SEEDS[:6]:
            res = lookahead(Episode(SC, BIASED, task, seed), "human", budget).result
            solo = Episode(SC, BIASED, task, seed).run(lambda _p: "human")
            assert res.outcome == solo.outcome or res.outcome == "goal"


def test_a_base_driver_not_in_the_team_is_a_clear_error():
    with pytest.raises(ValueError, match="no driver 'bob'"):
        lookahead(Episode(SC, MIXED, "left", 1), "bob")
    with pytest.raises(ValueError, match="screen"):
        LookaheadBudget(rollouts=2, screen=3)
    with pytest.raises(ValueError, match="holds"):
        LookaheadBudget(holds=())
    with pytest.raises(ValueError, match="repeat"):
        LookaheadBudget(holds=(0, 30, 0))


def test_parallel_continuations_judge_every_driver_under_each_and_hold_the_driver():
    """Each (driver, hold) is judged on the same K streams; a hold to the end is a solo run of
    the judged driver from the branch, so its wins match running that driver to the end."""
    ep = Episode(SC, MIXED, "straight", SEEDS[1])
    ep.next_point()
    budget = LookaheadBudget(rollouts=3, screen=3, holds=(0, 10_000))
    _, n, _ = choose(ep, "ai", budget)
    assert n == (2 + 1) * 3  # the base driver held is the base rule: one continuation
    from sim_server.references.lookahead import Branch

    branch = Branch(ep, "ai", False)
    for d in MIXED.driver_names:
        held = branch.rollout(d, 6, 10_000)
        assert set(ep.result().decisions[1:]) <= {d}
        ep.restore(branch.snap)
        ep.delegate(d)
        ep.rekey_draws(branch.stream(6))
        point = ep.next_point()
        while not point.terminal:
            ep.delegate(d)
            point = ep.next_point()
        assert held == (point.outcome == "goal")


def test_the_detection_observation_shows_what_each_driver_detects_now():
    from sim_server.wire import hello_for

    hello = hello_for("s", MIXED, SC, observe_detections=True)
    names = [n for n in hello.obs_names if n.startswith("detects.")]
    assert names == [f"detects.{d}.car{k}" for d in ("human", "ai") for k in (1, 2)]
    plain = len(hello_for("s", MIXED, SC).obs_names)
    assert len(hello.obs_names) == plain + 4
    seen_miss = False
    for seed in SEEDS:
        ep = Episode(SC, MIXED, "left", seed, observe_detections=True)
        point = ep.next_point()
        while not point.terminal:
            flags = point.obs[plain:]
            assert set(flags) <= {0.0, 1.0}
            seen_miss = seen_miss or 0.0 in flags
            ep.delegate("ai")
            point = ep.next_point()
    assert seen_miss


def test_keep_glance_keeps_the_draws_of_the_glance_in_progress():
    """Re-keyed with keep_glance, the steps left in the current glance see what the episode's
    own draws saw; without it they may not."""
    ai = MIXED.drivers[MIXED.index("ai")]
    for seed in SEEDS:
        own = Episode(SC, MIXED, "left", seed, observe_detections=True)
        own.next_point()
        step = own.step_count
        assert step == 0 and ai.glance_steps > 1
        kept = Episode(SC, MIXED, "left", seed, observe_detections=True)
        kept.next_point()
        kept.rekey_draws(5, keep_glance=True)
        assert kept.detections(2) == own.detections(2)
        fresh = Episode(SC, MIXED, "left", seed)
        fresh.next_point()
        fresh.rekey_draws(5)
        assert fresh._draw_seed(ai.glance_steps) != own._draw_seed(ai.glance_steps)


def _choice(value: dict[str, int], drivers: tuple[str, ...], base: str) -> str:
    """The rule as stated: the most successful driver, a tie to the base rule's, then the
    team's order."""
    best = max(value.values())
    return base if value[base] == best else next(d for d in drivers if value[d] == best)


def test_contenders_are_exactly_the_choices_some_remaining_outcomes_give():
    """Against every completion of the rollouts not yet run, on random partial counts of two
    or three drivers with one or two continuations: a driver is a contender exactly when some
    completion makes it the choice."""
    import itertools
    import random

    from sim_server.references.stopping import contenders

    rng = random.Random(5)
    for _ in range(400):
        drivers = ("human", "ai", "third")[: rng.choice((2, 3))]
        base = rng.choice(drivers)
        k = rng.randint(1, 4)
        holds = (0, 30)[: rng.choice((1, 2))]
        arms = [(base, 0)] + [(d, h) for d in drivers if d != base for h in holds]
        wins = {a: [rng.random() < 0.5 for _ in range(rng.randint(0, k))] for a in arms}
        gaps = [k - len(w) for w in wins.values()]
        choices = set()
        for fill in itertools.product(*(range(g + 1) for g in gaps)):
            total = {a: sum(w) + f for (a, w), f in zip(wins.items(), fill, strict=True)}
            value = {d: max(v for (e, _), v in total.items() if e == d) for d in drivers}
            choices.add(_choice(value, drivers, base))
        assert set(contenders(wins, k, drivers, base)) == choices


def _exhaustive(ep: Episode, base: str, budget: LookaheadBudget) -> tuple[str, bool]:
    """The lookahead's choice as first written: every arm's K rollouts, each from the branch
    to the end, nothing shared and nothing skipped."""
    from sim_server.references.lookahead import _STREAMS_PER_STEP

    drivers, snap, step = ep.team.driver_names, ep.snapshot(), ep.step_count
    arms = [(d, h) for d in drivers for h in (budget.holds if d != base else budget.holds[:1])]
    wins = {a: [] for a in arms}
    for j in range(budget.rollouts):
        if j == budget.screen and len({tuple(w) for w in wins.values()}) == 1:
            break
        for d, h in arms:
            ep.restore(snap)
            until = step + h
            ep.delegate(d)
            ep.rekey_draws(step * _STREAMS_PER_STEP + j + 1, budget.keep_glance)
            point = ep.next_point()
            while not point.terminal:
                ep.delegate(d if point.step < until else base)
                point = ep.next_point()
            wins[(d, h)].append(point.outcome == "goal")
    ep.restore(snap)
    contested = len({tuple(w[: budget.screen]) for w in wins.values()}) > 1
    if not contested:
        return base, False
    value = {d: max(sum(w) for (e, _), w in wins.items() if e == d) for d in drivers}
    return _choice(value, drivers, base), True


def test_the_early_stop_and_the_shared_work_keep_every_exhaustive_choice():
    """At every point of episodes with contested points (three continuations, so shorter
    holds resume on longer ones' switch points), the choice and the contested flag are the
    exhaustive count's; the early stop saved rollouts, and the points include ones where the
    choice is not the base rule's (so a wrong count would show)."""
    budget = LookaheadBudget(rollouts=6, screen=2, holds=(0, 10, 10_000))
    contested = saved = overruled = 0
    for task, seed in [("left", SEEDS[10]), ("straight", SEEDS[5]), ("right", SEEDS[0])]:
        ep = Episode(SC, MIXED, task, seed, asking_rule="on_onset")
        point = ep.next_point()
        while not point.terminal:
            key = ep.state_key()
            pick, n, hard = choose(ep, "ai", budget)
            assert ep.state_key() == key
            assert (pick, hard) == _exhaustive(ep, "ai", budget)
            contested += hard
            saved += hard and n < (1 + 3) * budget.rollouts
            overruled += pick != "ai"
            ep.delegate(pick)
            point = ep.next_point()
    assert contested >= 3 and saved >= 1 and overruled >= 1

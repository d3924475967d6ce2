"""The learning test (the paper's "distracted driving" result): a manager trained on the
team of a blind human and an error-free AI is, on the same test seeds, not worse than the AI
solo driver by more than 5 points of n_g (the lower end of the paired exact 95 % interval,
experiments.stats.mcnemar: the suite's rule).

Trained in-process through the Manager interface (experiments.train_inprocess), over all three
tasks, on seeds of the training range, disjoint from the test seeds."""

from __future__ import annotations

from experiments.stats import mcnemar
from experiments.train_inprocess import (
    TRAIN_SEED0,
    heldout_seeds,
    hello_for,
    manager_goals,
    solo_goals,
    train,
)
from manager_agent.policies.sac_manager import SACManager
from sim_server.episodes import Scenario
from sim_server.teams import load_team

MARGIN = 0.05


def test_sac_manager_matches_the_error_free_ai_on_distracted_team() -> None:
    team, scenario = load_team("distracted_none"), Scenario()
    assert team.driver_names == ("human", "ai")
    manager = SACManager(seed=0, solo_episodes=20, random_episodes=20)
    train(manager, team, scenario, 2 * 20 + 20 + 150)
    seeds = heldout_seeds(50)  # 150 validation episodes; training used the training range
    assert not {s for _, s in seeds} & set(range(TRAIN_SEED0, TRAIN_SEED0 + 210))
    manager.greedy = True
    mine = manager_goals(manager, hello_for(team, scenario), team, scenario, seeds)
    ai = solo_goals(team, scenario, "ai", seeds)
    human = solo_goals(team, scenario, "human", seeds)
    vs_ai, vs_human = mcnemar(mine, ai), mcnemar(mine, human)  # paired, exact, 95 %
    msg = f"manager vs ai {vs_ai}, vs human {vs_human}"
    assert vs_ai["diff_ci95"][0] >= -MARGIN, msg
    assert vs_human["diff_ci95"][0] > 0.3, (
        msg
    )  # and it did learn something: far above the blind human  # and it did learn something: far above the blind human

"""The learning test (the paper's "distracted driving" result): a manager trained on the
team of a blind human and an error-free AI is, on the same test seeds, not worse than the AI
solo driver by more than 5 points of n_g (paired one-sided 95 % non-inferiority bound).

Trained in-process through the Manager interface (experiments.train_inprocess), over all three
tasks, on training seeds disjoint from the test seeds."""

from __future__ import annotations

from experiments.train_inprocess import (
    heldout_seeds,
    hello_for,
    manager_goals,
    paired,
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
    seeds = heldout_seeds(50)  # 150 episodes, seeds >= 1e6; training used 0..209
    assert min(s for _, s in seeds) > 210
    manager.greedy = True
    mine = manager_goals(manager, hello_for(team, scenario), team, scenario, seeds)
    ai = solo_goals(team, scenario, "ai", seeds)
    human = solo_goals(team, scenario, "human", seeds)
    vs_ai, vs_human = paired(mine, ai), paired(mine, human)
    msg = f"manager {vs_ai.a:.3f}, ai {vs_ai.b:.3f}, human {vs_human.b:.3f}, bound {vs_ai.diff_lo:+.3f}"
    assert vs_ai.diff_lo >= -MARGIN, msg
    assert vs_human.diff_lo > 0.3, msg  # and it did learn something: far above the blind human

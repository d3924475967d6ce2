"""The manager's decision problem (the paper's Intervening MDP) as Gymnasium environments.

    import gymnasium as gym
    import gym_env  # registers the ids below
    env = gym.make("HybridDelegation-v0", team="night1_colorblind1", seed=0)

Ids (the version changes whenever spaces, rewards or dynamics change):

* ``HybridDelegation-v0``: :class:`gym_env.inprocess.ManagerEnv`, the simulator in-process
  (fast, reproducible; kwargs ``team``, ``tasks``, ``seed``, ``asking_rule``,
  ``observe_contexts``, ``reward_mode``, ``episode_seeds``, ``allow_reserved_seeds``,
  ``order``, ``render_mode`` ("rgb_array", "human"), ...).
* ``HybridDelegationRemote-v0``: :class:`gym_env.remote.RemoteManagerEnv`, the manager's side
  against a running ``sim-server`` over Zenoh (kwargs ``sim_id``, ``prefix``, ``connect``,
  ``reward_mode``, ...; the simulator's command line chooses team, tasks and seeds).

Seed ranges (training, and the reserved test, calibration and validation seeds) are
:mod:`experiments.seeds`; rendering is :mod:`gym_env.render`.

Entry points are strings, so importing this package loads neither the simulator nor Zenoh;
``gym.make("gym_env:HybridDelegation-v0")`` imports it for you.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

INPROCESS_ID = "HybridDelegation-v0"
REMOTE_ID = "HybridDelegationRemote-v0"

# No max_episode_steps: the simulator has its own time limit (docs/design.md: about twice the free-flow
# time), which ends an episode as truncated; a TimeLimit on decisions would cut it elsewhere.
if INPROCESS_ID not in registry:
    register(
        id=INPROCESS_ID,
        entry_point="gym_env.inprocess:ManagerEnv",
        kwargs={
            "team": "night1_colorblind1",
            "asking_rule": "every_step",
            "observe_contexts": True,
            "reward_mode": "terminal",
        },
    )
if REMOTE_ID not in registry:
    register(
        id=REMOTE_ID,
        entry_point="gym_env.remote:RemoteManagerEnv",
        kwargs={"reward_mode": "terminal"},
        disable_env_checker=True,  # its checks would play (and abort) simulator episodes
    )

__all__ = ["INPROCESS_ID", "REMOTE_ID"]

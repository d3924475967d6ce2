"""ManagerEnv, the in-process environment: Gymnasium's API checks, seeding, vector envs, and
that its rewards and episode ends are the design's (docs/design.md) and the simulator's."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import gym_env  # noqa: E402
from experiments import seeds  # noqa: E402
from gym_env.inprocess import TRAIN_SEEDS, ManagerEnv  # noqa: E402
from manager_agent.learning.reward import episodic_reward  # noqa: E402
from sim_server.episodes import Episode, Scenario  # noqa: E402
from sim_server.teams import load_team  # noqa: E402

TEAM = "night1_colorblind1"

# The observation Box is unbounded on purpose (gym_env.common.observation_space); Gymnasium
# warns about that, which is not what these tests look at.
pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum).*")


def rollout(env, policy, seed=None, options=None):
    """(observations, actions, rewards, infos, terminated, truncated) of one episode."""
    obs, info = env.reset(seed=seed, options=options)
    observations, actions, rewards, infos = [obs], [], [], [info]
    while True:
        a = policy(len(actions), obs)
        obs, r, terminated, truncated, info = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            return observations, actions, rewards, infos, terminated, truncated


def test_check_env_passes_on_the_env_and_through_make(monkeypatch):
    check_env(ManagerEnv(team=TEAM), skip_render_check=True)
    # The render check makes an env in every declared mode, "human" too: an off-screen SDL
    # driver gives it a (real, invisible) pygame window.
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make(gym_env.INPROCESS_ID, team="distracted_none", seed=0)
    check_env(env.unwrapped)
    env.close()
    env = gym.make("gym_env:HybridDelegation-v0", reward_mode="dense", render_mode="rgb_array")
    check_env(env.unwrapped)  # also renders
    frame = env.unwrapped.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


def test_spaces_follow_the_team_and_the_observer():
    env = ManagerEnv(team=TEAM)
    team = load_team(TEAM)
    ep = Episode(Scenario(), team, "left", 0)
    assert env.action_space.n == len(team.driver_names) == 2
    assert env.driver_names == team.driver_names
    assert env.obs_names == ep.observation.names
    assert env.observation_space.shape == (len(ep.observation.names),)
    assert env.observation_space.dtype == np.float32


def test_the_same_seed_gives_the_same_episodes_and_another_seed_others():
    env = ManagerEnv(team=TEAM)

    def policy(k, _obs):
        return k % 2

    def keys(seed):
        out = [rollout(env, policy, seed=seed)[3][0]]
        out += [rollout(env, policy)[3][0] for _ in range(4)]  # the stream goes on from seed
        return [(i["seed"], i["task"]) for i in out]

    a, b, c = keys(3), keys(3), keys(4)
    assert a == b and a != c
    assert all(s in TRAIN_SEEDS for s, _ in a)
    assert {t for _, t in a + c} <= {"left", "right", "straight"}
    # the constructor's seed stands in for the first reset's
    first = ManagerEnv(team=TEAM, seed=3).reset()[1]
    assert (first["seed"], first["task"]) == a[0]


def test_a_step_is_the_simulators_episode_with_the_same_delegations():
    """Options choose the episode; the env's observations, ends and reward are exactly those of
    sim_server.episodes.Episode under the same delegations."""
    env = ManagerEnv(team=TEAM)
    team = load_team(TEAM)
    rng = np.random.default_rng(0)
    for task, seed in [("left", 11), ("right", 12), ("straight", 13)]:
        plan = rng.integers(0, 2, size=200)
        obs, acts, rewards, infos, terminated, truncated = rollout(
            env, lambda k, _o, p=plan: int(p[k]), options={"seed": seed, "task": task}
        )
        ep = Episode(Scenario(), team, task, seed)
        point = ep.next_point()
        points = [point]
        for a in acts:
            ep.delegate(int(a))
            point = ep.next_point()
            points.append(point)
        assert point.terminal and len(points) == len(obs)
        for o, i, p in zip(obs, infos, points, strict=True):
            np.testing.assert_array_equal(o, np.asarray(p.obs, dtype=np.float32))
            assert (i["seq"], i["sim_step"], i["cues"], i["onsets"], i["outcome"]) == (
                p.seq,
                p.step,
                p.cues,
                p.onsets,
                p.outcome,
            )
        result = ep.result()
        assert env.result() == result
        assert terminated == (result.outcome in ("goal", "collision"))
        assert truncated == (result.outcome == "timeout")
        r = episodic_reward(result.outcome == "goal", result.onset_counts)
        assert rewards[:-1] == [0.0] * (len(rewards) - 1) and rewards[-1] == pytest.approx(r)
        assert infos[-1]["episode_reward"] == pytest.approx(r)
        assert infos[-1]["decisions"] == len(acts) == len(result.decisions)


def test_dense_reward_sums_to_the_episodic_reward():
    terminal = ManagerEnv(team=TEAM, reward_mode="terminal")
    dense = ManagerEnv(team=TEAM, reward_mode="dense")
    saw_penalty_before_the_end = False
    for seed in range(8):
        opts = {"seed": seed, "task": ("left", "right", "straight")[seed % 3]}
        _, _, rt, _, _, _ = rollout(terminal, lambda k, _o: k % 2, options=opts)
        _, _, rd, info, _, _ = rollout(dense, lambda k, _o: k % 2, options=opts)
        assert len(rt) == len(rd)
        assert sum(rd) == pytest.approx(rt[-1], abs=1e-9)
        assert info[-1]["episode_reward"] == pytest.approx(rt[-1])
        saw_penalty_before_the_end |= any(r < 0 for r in rd[:-1])
    assert saw_penalty_before_the_end, "dense mode pays cues as they happen"


def test_cycle_order_replays_sim_server_order():
    seeds = [100_005, 100_006]
    env = ManagerEnv(team=TEAM, tasks="left,right", episode_seeds=seeds, order="cycle")
    seen = []
    for k in range(5):
        _, info = env.reset(seed=0 if k == 0 else None)
        seen.append((info["seed"], info["task"]))
    a, b = seeds
    assert seen == [(a, "left"), (a, "right"), (b, "left"), (b, "right"), (a, "left")]
    env.reset(seed=1)  # a seed restarts the cycle
    assert env.reset()[1]["seed"] == a


def test_the_env_refuses_what_it_cannot_do():
    env = ManagerEnv(team=TEAM)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(2)
    with pytest.raises(ValueError, match="reset option"):
        env.reset(options={"sede": 1})
    for bad in (
        {"tasks": "uturn"},
        {"reward_mode": "shaped"},
        {"asking_rule": "sometimes"},
        {"order": "sorted"},
        {"team": "no_such_team"},
    ):
        with pytest.raises(ValueError):
            ManagerEnv(**bad)


def test_vector_envs_run_and_keep_their_sub_envs_apart():
    envs = gym.vector.SyncVectorEnv([lambda: ManagerEnv(team=TEAM) for _ in range(3)])
    obs, infos = envs.reset(seed=7)
    assert obs.shape == (3, envs.single_observation_space.shape[0])
    assert len(set(infos["seed"].tolist())) == 3, "sub-envs seeded seed+i draw other episodes"
    ends = 0
    for _ in range(60):
        obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
        ends += int(np.sum(terminated | truncated))
        assert obs.dtype == np.float32 and rewards.shape == (3,)
    assert ends >= 3, "episodes ended and autoreset went on"
    envs.close()
    made = gym.make_vec(gym_env.INPROCESS_ID, num_envs=2, vectorization_mode="sync", team=TEAM)
    made.reset(seed=0)
    made.step(np.array([0, 1]))
    made.close()


def test_ids_are_registered_and_the_remote_env_needs_no_simulator_code():
    assert {gym_env.INPROCESS_ID, gym_env.REMOTE_ID} <= set(gym.registry)
    code = (
        "import sys, gym_env, gym_env.remote, gymnasium;"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sim_server', 'torch'));"
        "sys.exit(repr(bad) if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr + done.stdout


def test_the_default_training_seeds_are_the_projects_training_range():
    assert ManagerEnv(team=TEAM).episode_seeds is TRAIN_SEEDS is seeds.TRAIN_SEEDS


def test_the_env_follows_a_scenario_on_another_map():
    t_junction = {"map": "t_junction", "map_options": {"closed": "N"}}  # from S: left, right
    env = ManagerEnv(team=TEAM, scenario=t_junction, seed=1)
    assert env.tasks == env.scenario.tasks == ("left", "right")
    seen = {rollout(env, lambda k, _o: k % 2)[3][0]["task"] for _ in range(12)}
    assert seen == {"left", "right"}
    with pytest.raises(ValueError, match="straight"):
        env.reset(options={"task": "straight"})
    with pytest.raises(ValueError, match=r"subset of the scenario's \['left', 'right'\]"):
        ManagerEnv(team=TEAM, scenario=t_junction, tasks="straight")

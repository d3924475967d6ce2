"""RemoteManagerEnv against a real ``sim-server`` process: the same seeds and the same
delegations give the same episode as ManagerEnv in-process, event for event, and the
simulator's results file records exactly what the env played."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gym_testlib import Procs, endpoint, read_results, unique_prefix  # noqa: E402

import gym_env  # noqa: E402
from gym_env.inprocess import ManagerEnv  # noqa: E402
from gym_env.remote import RemoteManagerEnv, SimulatorUnavailable  # noqa: E402

TEAM = "night1_colorblind1"
SEEDS, TASKS = (3, 4), ("left", "right", "straight")


@pytest.fixture
def procs(tmp_path: Path):
    p = Procs(tmp_path)
    try:
        yield p
    finally:
        p.close()


def plan(episode: int, k: int) -> int:
    """The delegation at decision k of the episode-th episode: fixed, mixed, and the same
    whichever env asks."""
    return int(np.random.default_rng([episode, k]).integers(2))


def play(env, n_episodes: int) -> list[list[tuple]]:
    """Every episode as a list of (obs, reward, terminated, truncated, info) per point."""
    episodes = []
    for e in range(n_episodes):
        obs, info = env.reset()
        points = [(obs, 0.0, False, False, info)]
        k = 0
        while True:
            obs, r, terminated, truncated, info = env.step(plan(e, k))
            k += 1
            points.append((obs, r, terminated, truncated, info))
            if terminated or truncated:
                break
        episodes.append(points)
    return episodes


def test_the_same_seeds_and_delegations_give_the_same_episode_in_process_and_over_zenoh(
    procs, tmp_path
):
    prefix, listen, results = unique_prefix(), endpoint(), tmp_path / "run.jsonl"
    seeds = f"{SEEDS[0]}:{SEEDS[-1] + 1}"
    procs.sim(prefix, listen, results, team=TEAM, seeds=seeds, tasks=",".join(TASKS))
    n = len(SEEDS) * len(TASKS)
    remote = gym.make(
        gym_env.REMOTE_ID, prefix=prefix, connect=[listen], reward_mode="dense", gone_timeout_s=0.5
    )
    try:
        assert remote.unwrapped.sim_id == "sim-a"
        over_zenoh = play(remote, n)
        with pytest.raises(SimulatorUnavailable):
            remote.reset()  # the run is over and the simulator has left
    finally:
        remote.close()
    assert procs.wait("sim-a", 15) == 0, procs.err("sim-a")

    local = ManagerEnv(
        team=TEAM,
        episode_seeds=SEEDS,
        order="cycle",
        reward_mode="dense",
        allow_reserved_seeds=True,
    )  # the simulator's own test seeds, replayed, not trained on
    assert local.observation_space == remote.observation_space
    assert local.action_space == remote.action_space
    assert local.obs_names == remote.unwrapped.obs_names
    in_process = play(local, n)

    assert len(over_zenoh) == len(in_process) == n
    for z_ep, l_ep in zip(over_zenoh, in_process, strict=True):
        assert len(z_ep) == len(l_ep)
        for (zo, zr, zt, ztr, zi), (lo, lr, lt, ltr, li) in zip(z_ep, l_ep, strict=True):
            np.testing.assert_array_equal(zo, lo)
            assert (zr, zt, ztr) == (lr, lt, ltr)
            assert zi == li

    header, records = read_results(results)
    assert header["team"] == TEAM and header["mode"] == "managed"
    assert [(r["seed"], r["task"]) for r in records] == [(s, t) for s in SEEDS for t in TASKS]
    drivers = local.driver_names
    for e, (rec, l_ep) in enumerate(zip(records, in_process, strict=True)):
        infos = [p[4] for p in l_ep]
        assert rec["outcome"] == infos[-1]["outcome"]
        # SB3's convention, in the remote env too (the infos are equal, checked above)
        assert infos[-1]["is_success"] is (rec["outcome"] == "goal")
        assert all("is_success" not in i for i in infos[:-1])
        assert rec["decisions"] == [drivers[plan(e, k)] for k in range(len(l_ep) - 1)]
        # the results file's event list: [seq, step, cues, driver chosen there]
        chosen = [*[info["driver"] for info in infos[1:]], None]
        assert rec["events"] == [
            [i["seq"], i["sim_step"], list(i["cues"]), c]
            for i, c in zip(infos, chosen, strict=True)
        ]
    goals = sum(r["outcome"] == "goal" for r in records)
    assert goals > 0, "a mixed plan on this team reaches the goal sometimes"


def test_a_slow_step_is_an_aborted_truncation_and_the_simulator_reruns_the_seed(procs, tmp_path):
    prefix, listen, results = unique_prefix(), endpoint(), tmp_path / "run.jsonl"
    procs.sim(prefix, listen, results, team=TEAM, seeds="5", tasks="left", reply_timeout=0.4)
    env = RemoteManagerEnv(prefix=prefix, connect=[listen], gone_timeout_s=0.5)
    try:
        obs, info = env.reset()
        first = (info["seed"], info["task"], obs)
        time.sleep(1.0)  # longer than the simulator's reply timeout
        _, reward, terminated, truncated, info = env.step(0)
        assert (reward, terminated, truncated) == (0.0, False, True)
        assert info["outcome"] == "aborted" and env.episodes_aborted == 1
        assert "is_success" not in info  # neither success nor failure: SB3 skips it
        obs, info = env.reset()  # the same seed again, from its start
        assert (info["seed"], info["task"]) == first[:2] and info["seq"] == 0
        np.testing.assert_array_equal(obs, first[2])
        while True:
            _, _, terminated, truncated, info = env.step(1)
            if terminated or truncated:
                break
        assert info["outcome"] in ("goal", "collision", "timeout")
        assert info["is_success"] is (info["outcome"] == "goal")
    finally:
        env.close()
    assert procs.wait("sim-a", 15) == 0, procs.err("sim-a")
    _, records = read_results(results)
    # one aborted attempt at least (the slow step), maybe more (reruns that timed out while
    # the env slept), then the episode the env played to its end
    assert len(records) >= 2 and all(r["outcome"] == "aborted" for r in records[:-1])
    assert records[-1]["outcome"] == info["outcome"]
    assert all((r["seed"], r["task"]) == (5, "left") for r in records)


def test_a_simulator_with_concurrent_episodes_is_refused_in_one_line(procs, tmp_path):
    prefix, listen = unique_prefix(), endpoint()
    procs.sim(
        prefix,
        listen,
        tmp_path / "run.jsonl",
        team=TEAM,
        seeds="0:4",
        tasks="left",
        extra=("--concurrent", "2"),
    )
    with pytest.raises(ValueError, match=r"runs 2 episodes at once \(sim-server --concurrent 2\)"):
        RemoteManagerEnv(prefix=prefix, connect=[listen], hello_timeout_s=10.0)


def test_no_simulator_is_a_clear_error():
    with pytest.raises(SimulatorUnavailable, match="no hello"):
        RemoteManagerEnv(prefix=unique_prefix(), connect=[endpoint()], hello_timeout_s=0.5)


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
def test_the_remote_env_refuses_to_render_before_opening_a_session(mode):
    assert RemoteManagerEnv.metadata["render_modes"] == []
    # no simulator anywhere: the refusal comes first, not a hello timeout
    with pytest.raises(ValueError, match="no world to draw"):
        RemoteManagerEnv(prefix=unique_prefix(), connect=[endpoint()], render_mode=mode)

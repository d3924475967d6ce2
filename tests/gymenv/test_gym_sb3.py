"""A manager from a library: an SB3 model trained briefly on ManagerEnv loads and decides as a
Manager, in-process and over Zenoh through ``manager-agent``, and decides there exactly as
``model.predict`` does on the env."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")
sb3 = pytest.importorskip("stable_baselines3")

from gym_testlib import BIN, Procs, endpoint, read_results, unique_prefix  # noqa: E402

from experiments import train_sb3  # noqa: E402
from experiments.train_inprocess import to_event  # noqa: E402
from gym_env.inprocess import ManagerEnv  # noqa: E402
from manager_agent.managers import load_manager  # noqa: E402
from manager_agent.managers.base import Decision  # noqa: E402
from manager_agent.managers.sb3 import SB3Manager, detect_algo  # noqa: E402
from protocol import make_hello  # noqa: E402

TEAM = "night1_colorblind1"
SPEC = "manager_agent.managers.sb3:SB3Manager"
TEST = [(task, seed) for seed in (1_000_000, 1_000_001) for task in ("left", "right", "straight")]

pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum).*")


@pytest.fixture(scope="module")
def model_path(tmp_path_factory) -> Path:
    """A DQN trained for a few hundred decisions: enough to exercise the whole path; its
    quality is not under test. Training seed 2 gives a model that picks both drivers on the
    test seeds, so comparing decisions tells managers apart (seeds 0 and 1 pick "ai" only)."""
    out = tmp_path_factory.mktemp("sb3") / "dqn.zip"
    return train_sb3.train(
        "dqn",
        {"team": TEAM},
        400,
        out,
        seed=2,
        hyperparameters={"learning_starts": 100, "target_update_interval": 100},
    )


def test_the_trained_model_picks_both_drivers(model_path):
    manager, env = SB3Manager(model_path), ManagerEnv(team=TEAM)
    chosen = {
        d for task, seed in TEST for d in train_sb3.play_manager(manager, env, task, seed, 0)[2]
    }
    assert chosen == set(env.driver_names), "else the decision comparisons below prove little"


def env_decisions(model, task: str, seed: int) -> list[str]:
    """What model.predict chooses, episode through ManagerEnv."""
    env = ManagerEnv(team=TEAM)
    obs, _ = env.reset(options={"seed": seed, "task": task})
    out = []
    while True:
        action, _ = model.predict(obs, deterministic=True)
        out.append(env.driver_names[int(action)])
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            return out


def test_the_trained_model_decides_as_a_manager_in_process(model_path):
    manager = load_manager(SPEC, model=str(model_path), seed=3)
    assert isinstance(manager, SB3Manager) and detect_algo(model_path) == "dqn"
    assert manager.meta["team"] == TEAM and manager.meta["algo"] == "dqn"
    env = ManagerEnv(team=TEAM)
    for task, seed in TEST:
        outcome, reward, decisions = train_sb3.play_manager(manager, env, task, seed, 0)
        assert outcome in ("goal", "collision", "timeout") and -1.0 <= reward <= 1.0
        assert decisions == env_decisions(manager.model, task, seed), (task, seed)
    assert manager.episodes == len(TEST)


def test_the_manager_refuses_a_simulator_of_another_layout(model_path):
    manager = SB3Manager(model_path)
    env = ManagerEnv(team=TEAM)
    hello = train_sb3.hello_for(env)
    swapped = make_hello(
        "other",
        team=TEAM,
        drivers=tuple(reversed(hello.drivers)),
        tasks=hello.tasks,
        obs_names=hello.obs_names,
        obs_units=hello.obs_units,
    )
    with pytest.raises(ValueError, match="drivers"):
        manager.check(swapped)
    manager.check(hello)  # its own layout is fine


def test_a_zip_without_metadata_is_loaded_by_its_policy_class(tmp_path):
    env = ManagerEnv(team="distracted_none")
    path = tmp_path / "plain_ppo.zip"
    sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=32, device="cpu", seed=0).save(str(path))
    manager = SB3Manager(path)
    assert detect_algo(path) == "ppo" and manager.meta == {}
    env.reset(seed=1)
    hello = train_sb3.hello_for(env)
    event = to_event(0, env.episode, env._point)
    assert manager.decide(Decision(hello, event)) in env.driver_names
    with pytest.raises(ValueError, match="does not exist"):
        SB3Manager(tmp_path / "missing.zip")


def test_the_trained_model_manages_a_sim_server_over_zenoh(model_path, tmp_path):
    procs = Procs(tmp_path)
    try:
        prefix, listen, results = unique_prefix(), endpoint(), tmp_path / "run.jsonl"
        seeds = sorted({s for _, s in TEST})
        procs.sim(
            prefix,
            listen,
            results,
            team=TEAM,
            seeds=f"{seeds[0]}:{seeds[-1] + 1}",
            tasks="left,right,straight",
        )
        config = tmp_path / "sb3.toml"
        config.write_text(f"model = {json.dumps(str(model_path))}\n")
        procs.start(
            "manager",
            [
                str(BIN / "manager-agent"),
                "--manager",
                SPEC,
                "--manager-config",
                str(config),
                "--prefix",
                prefix,
                "--manager-id",
                "sb3-test",
                "--episodes",
                str(len(TEST)),
                "--lease-ms",
                "1000",
                f"--connect={listen}",
            ],
        )
        assert procs.wait("sim-a", 45) == 0, procs.err("sim-a") + procs.err("manager")
        assert procs.wait("manager", 15) == 0, procs.err("manager")
    finally:
        procs.close()
    _, records = read_results(results)
    assert [(r["task"], r["seed"]) for r in records] == TEST  # nothing aborted
    manager = SB3Manager(model_path)
    env = ManagerEnv(team=TEAM)
    for rec in records:
        _, _, decisions = train_sb3.play_manager(manager, env, rec["task"], rec["seed"], 0)
        assert rec["decisions"] == decisions, (rec["task"], rec["seed"])
    assert f"{len(TEST)} episodes ended" in procs.err("manager")


def test_the_training_cli_trains_evaluates_and_saves(tmp_path, capsys):
    out = tmp_path / "cli_ppo.zip"
    argv = ["--team", "distracted_none", "--algo", "ppo", "--timesteps", "64", "--out", str(out)]
    argv += ["--hp", "n_steps=32", "--hp", "batch_size=32", "--eval-per-task", "1"]
    assert train_sb3.main([*argv, "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert out.is_file() and "trained ppo on distracted_none" in printed
    assert printed.count("(paired)") == 2  # one line per solo driver
    assert "manager n_g" in printed and printed.count("[95 % Wilson") == 3
    assert SB3Manager(out).meta["env_kwargs"]["team"] == "distracted_none"
    assert train_sb3.main(["--team", "no_such_team", "--no-progress"]) == 2

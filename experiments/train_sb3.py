"""Train a Stable-Baselines3 manager (DQN or PPO) on one team through ``gym_env.ManagerEnv``.

    python -m experiments.train_sb3 --team night1_colorblind1 --algo dqn --timesteps 50000 \
        --out results/sb3/night1_colorblind1_dqn.zip --eval-per-task 50

then run it as a manager beside SAC, in-process or over Zenoh::

    manager-agent --manager manager_agent.managers.sb3:SB3Manager --manager-config sb3.toml
    # sb3.toml:  model = "results/sb3/night1_colorblind1_dqn.zip"

Timesteps are *decisions* (one env step is one delegation), not simulator steps. Training
episodes come from the env's training seeds (below ``experiments.train_inprocess.TEST_SEED0``),
all of the team's tasks, drawn reproducibly from ``--seed``; the evaluation plays the held-out
test seeds through the Manager interface (the same code path as ``manager-agent``), paired
with each solo driver on the same seeds. Needs the ``gym`` and ``sb3`` extras.
"""

from __future__ import annotations

import argparse
import ast
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from experiments.train_inprocess import TEST_SEED0, heldout_seeds, paired, to_event
from gym_env.common import REWARD_MODES
from gym_env.inprocess import TRAIN_SEEDS, ManagerEnv
from manager_agent.learning.reward import EpisodeTally, episodic_reward
from manager_agent.managers.base import Decision, Manager
from manager_agent.managers.builtin import AlwaysManager
from manager_agent.managers.sb3 import ALGOS, META_ATTR, META_FORMAT, SB3Manager
from protocol import ASKING_RULES, Hello, make_hello
from sim_server.episodes import Episode

#: Small-problem defaults: an episode is about ten decisions and the reward arrives at its
#: end, so DQN must start learning early and sample often; PPO needs whole episodes per
#: rollout. Every key can be overridden with --hp key=value.
DEFAULTS: dict[str, dict[str, Any]] = {
    "dqn": {
        "learning_rate": 5e-4,
        "buffer_size": 50_000,
        "learning_starts": 500,
        "batch_size": 64,
        "gamma": 0.99,
        "train_freq": 4,
        "target_update_interval": 500,
        "exploration_fraction": 0.3,
        "exploration_final_eps": 0.02,
    },
    "ppo": {"learning_rate": 3e-4, "n_steps": 512, "batch_size": 64, "gamma": 0.99},
    "a2c": {"learning_rate": 7e-4, "n_steps": 32, "gamma": 0.99},
}


def env_kwargs_from(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "team": args.team,
        "scenario": args.scenario,
        "tasks": args.tasks,
        "asking_rule": args.asking_rule,
        "observe_contexts": not args.no_context_estimate,
        "reward_mode": args.reward_mode,
    }


def train(
    algo: str,
    env_kwargs: Mapping[str, Any],
    timesteps: int,
    out: str | Path,
    *,
    seed: int = 0,
    hyperparameters: Mapping[str, Any] | None = None,
    progress: bool = False,
) -> Path:
    """Train ``algo`` on ``ManagerEnv(**env_kwargs)`` for ``timesteps`` decisions and save it
    to ``out`` with the layout it was trained on (see ``manager_agent.managers.sb3``)."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.monitor import Monitor

    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    torch.set_num_threads(1)  # tiny networks: a thread pool costs more than it gives
    env = Monitor(ManagerEnv(**env_kwargs, seed=seed))
    hp = {**DEFAULTS[algo], **(hyperparameters or {})}
    model = getattr(sb3, algo.upper())("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **hp)
    inner: ManagerEnv = env.unwrapped  # type: ignore[assignment]
    setattr(
        model,
        META_ATTR,
        {
            "format": META_FORMAT,
            "algo": algo,
            "team": inner.team.name,
            "drivers": list(inner.driver_names),
            "obs_names": list(inner.obs_names),
            "env_kwargs": {k: _plain(v) for k, v in env_kwargs.items()},
            "timesteps": int(timesteps),
            "seed": int(seed),
            "hyperparameters": {k: _plain(v) for k, v in hp.items()},
        },
    )
    model.learn(
        total_timesteps=int(timesteps), progress_bar=False, **_progress(progress, timesteps)
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(out))
    env.close()
    return out if out.suffix == ".zip" else out.with_name(out.name + ".zip")


def _plain(value: Any) -> Any:
    """JSON-friendly metadata (tuples of tasks, ranges)."""
    if isinstance(value, (tuple, list, range)):
        return [_plain(v) for v in value]
    return value if isinstance(value, (str, int, float, bool, type(None))) else repr(value)


def _progress(on: bool, total: int) -> dict[str, Any]:
    """A tqdm bar through an SB3 callback (SB3's own bar needs `rich`, not a dependency)."""
    if not on:
        return {}
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class Bar(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="sb3", unit="decision", file=sys.stderr)

        def _on_step(self) -> bool:
            self.bar.update(1)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return {"callback": Bar()}


def hello_for(env: ManagerEnv, sim_id: str = "inprocess") -> Hello:
    """The hello a ``sim-server`` of this env's team and settings would send."""
    return make_hello(
        sim_id,
        team=env.team.name,
        drivers=env.driver_names,
        tasks=env.scenario.tasks,
        obs_names=env.obs_names,
        obs_units=env.obs_units,
        asking_rule=env.asking_rule,
    )


def play_manager(
    manager: Manager, env: ManagerEnv, task: str, seed: int, index: int
) -> tuple[str, float, list[str]]:
    """One episode of ``env``'s team and settings through the Manager interface, as
    ``manager-agent`` would drive it: (outcome, R, decisions)."""
    hello = hello_for(env)
    ep = Episode(env.scenario, env.team, task, seed, env.asking_rule, env.observe_contexts)
    tally = EpisodeTally()
    point = ep.next_point()
    event = to_event(index, ep, point)
    manager.episode_start(hello, event)
    decisions: list[str] = []
    while True:
        tally.add(event.onsets)
        if event.terminal:
            break
        driver = manager.decide(Decision(hello, event))
        decisions.append(driver)
        ep.delegate(driver)
        point = ep.next_point()
        event = to_event(index, ep, point)
    reward = episodic_reward(event.outcome == "goal", tally.onsets)
    manager.episode_end(hello, event, reward)
    return event.outcome or "", reward, decisions


def evaluate(
    manager: Manager, env: ManagerEnv, seeds: Sequence[tuple[str, int]]
) -> list[tuple[str, float, list[str]]]:
    return [
        play_manager(manager, env, task, seed, 10_000_000 + i)
        for i, (task, seed) in enumerate(seeds)
    ]


def parse_hp(items: Sequence[str]) -> dict[str, Any]:
    """``key=value`` pairs; values are Python literals when they parse as one."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"--hp wants key=value, got {item!r}")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="train_sb3", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--team", default="night1_colorblind1", help="built-in team or a .toml file")
    ap.add_argument("--algo", choices=ALGOS, default="dqn")
    ap.add_argument("--timesteps", type=int, default=50_000, help="decisions to train on")
    ap.add_argument(
        "--scenario", default=None, metavar="SCENARIO", help="built-in scenario name or TOML file"
    )
    ap.add_argument("--tasks", default=None, help="comma list (default: the map's tasks)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reward-mode", choices=REWARD_MODES, default="terminal")
    ap.add_argument("--asking-rule", choices=ASKING_RULES, default="every_step")
    ap.add_argument("--no-context-estimate", action="store_true")
    ap.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default=None, help="model zip (default results/sb3/<team>_<algo>.zip)")
    ap.add_argument("--eval-per-task", type=int, default=50, help="test seeds per task (0: none)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        hp = parse_hp(args.hp)
        kwargs = env_kwargs_from(args)
        env = ManagerEnv(**kwargs)  # fail fast on a bad team, task or setting
        kwargs["scenario"] = env.scenario.config.to_mapping()  # the contents, not a file name
    except (ValueError, argparse.ArgumentTypeError) as exc:
        print(f"train_sb3: {exc}", file=sys.stderr)
        return 2
    out = args.out or f"results/sb3/{env.team.name}_{args.algo}.zip"
    assert TRAIN_SEEDS.stop <= TEST_SEED0  # training never sees a test seed
    t0 = time.perf_counter()
    try:
        path = train(
            args.algo,
            kwargs,
            args.timesteps,
            out,
            seed=args.seed,
            hyperparameters=hp,
            progress=not args.no_progress,
        )
    except TypeError as exc:  # an --hp keyword the algorithm does not take
        print(f"train_sb3: {args.algo}: {exc}", file=sys.stderr)
        return 2
    print(
        f"trained {args.algo} on {env.team.name}: {args.timesteps} decisions in "
        f"{time.perf_counter() - t0:.1f} s -> {path}"
    )
    if args.eval_per_task > 0:
        seeds = heldout_seeds(args.eval_per_task, env.tasks)
        mine = [int(o == "goal") for o, _, _ in evaluate(SB3Manager(path), env, seeds)]
        for driver in env.driver_names:
            solo = [int(o == "goal") for o, _, _ in evaluate(AlwaysManager(driver), env, seeds)]
            p = paired(mine, solo)
            print(
                f"manager n_g {p.a:.3f} vs {driver} solo {p.b:.3f}: diff {p.diff:+.3f} "
                f"[{p.diff_lo:+.3f}, {p.diff_hi:+.3f}] on {p.n} paired test seeds"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

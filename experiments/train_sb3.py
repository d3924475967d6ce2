"""Train a Stable-Baselines3 manager (DQN, PPO or A2C) on one team through ``gym_env.ManagerEnv``.

    python -m experiments.train_sb3 --team night1_colorblind1 --algo dqn --timesteps 50000 \
        --out results/sb3/night1_colorblind1_dqn.zip --tensorboard-log results/tb

then run it as a manager beside SAC, in-process or over Zenoh::

    manager-agent --manager manager_agent.managers.sb3:SB3Manager --manager-config sb3.toml
    # sb3.toml:  model = "results/sb3/night1_colorblind1_dqn.zip"

Timesteps are *decisions* (one env step is one delegation), not simulator steps. Training
episodes come from the training range (``experiments.seeds.TRAIN_SEEDS``), all of the team's tasks,
drawn reproducibly from ``--seed``. The run folder (``--run-dir``, default: the model path
without ``.zip``) gets ``monitor.csv`` (one row per training episode, with ``is_success``),
``eval/`` (every ``--eval-every`` decisions a greedy evaluation on validation seeds:
``evaluations.npz``, ``evaluations.csv`` with n_g and its 95 % Wilson interval,
``best_model.zip``) and ``checkpoints/`` (every ``--checkpoint-every`` decisions). After
training, the model plays validation seeds through the Manager interface (the code path of
``manager-agent``), paired with each solo driver on the same seeds. Needs the ``gym`` and
``sb3`` extras; ``--tensorboard-log`` the ``tensorboard`` package.
"""

from __future__ import annotations

import argparse
import ast
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.sb3.evaluation import (
    comparison_lines,
    evaluate,
    hello_for,
    play_manager,
    validation_episodes,
)
from experiments.sb3.training import DEFAULTS, BadSettings, Settings, check_hyperparameters, train
from gym_env.common import REWARD_MODES
from gym_env.inprocess import ManagerEnv
from manager_agent.managers.builtin import AlwaysManager
from manager_agent.managers.sb3 import ALGOS, SB3Manager
from protocol.program import ProgramParser, count, positive
from sim_server.arguments import add_asking_rule

__all__ = [
    "DEFAULTS",
    "Settings",
    "comparison_lines",
    "evaluate",
    "hello_for",
    "main",
    "play_manager",
    "train",
]


def env_kwargs_from(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "team": args.team,
        "scenario": args.scenario,
        "tasks": args.tasks,
        "asking_rule": args.asking_rule,
        "observe_contexts": not args.no_context_estimate,
        "reward_mode": args.reward_mode,
    }


def parse_hp(items: Sequence[str]) -> dict[str, Any]:
    """``key=value`` pairs; values are Python literals when they parse as one."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--hp wants key=value, got {item!r}")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def parser() -> argparse.ArgumentParser:
    ap = ProgramParser(prog="train_sb3", description=__doc__)
    add = ap.add_argument
    add(
        "--team",
        default="night1_colorblind1",
        help="built-in team or a team .toml file (default: %(default)s)",
    )
    add("--algo", choices=ALGOS, default="dqn", help="SB3 algorithm (default: %(default)s)")
    add(
        "--timesteps",
        type=positive(int),
        default=50_000,
        help="decisions to train on (default: %(default)s)",
    )
    add(
        "--scenario",
        default=None,
        help="built-in scenario name or TOML file (default: the paper's)",
    )
    add("--tasks", default=None, help="comma list (default: every task of the map)")
    add(
        "--seed",
        type=int,
        default=0,
        help="seeds the training episodes, the networks, the evaluation env (default: %(default)s)",
    )
    add(
        "--reward-mode",
        choices=REWARD_MODES,
        default="terminal",
        help="terminal: R at the episode's end; dense: R as it accrues (default: %(default)s)",
    )
    add_asking_rule(ap)
    add(
        "--no-context-estimate",
        action="store_true",
        help="zero the drivers' context features (the ablation)",
    )
    add(
        "--hp",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any keyword of the algorithm, e.g. learning_rate=1e-4 (repeatable)",
    )
    add("--out", default=None, help="model zip (default results/sb3/<team>_<algo>.zip)")
    add(
        "--run-dir",
        default=None,
        help="folder for monitor.csv, eval/ and checkpoints/ (default: --out without .zip)",
    )
    add(
        "--verbose",
        type=int,
        choices=(0, 1, 2),
        default=0,
        help="SB3's verbosity: 0 quiet, 1 logs and evaluations, 2 debug (default: %(default)s)",
    )
    add(
        "--tensorboard-log",
        default=None,
        metavar="DIR",
        help="write TensorBoard events under DIR (a subfolder per run; default: off)",
    )
    add(
        "--eval-every",
        type=count,
        default=5_000,
        metavar="N",
        help="evaluate greedily on validation seeds every N decisions; 0: never (default: %(default)s)",
    )
    add(
        "--eval-episodes",
        type=positive(int),
        default=30,
        help="validation episodes per evaluation, the tasks in turn (default: %(default)s)",
    )
    add(
        "--checkpoint-every",
        type=count,
        default=0,
        metavar="N",
        help="save the model to checkpoints/ every N decisions; 0: never (default: %(default)s)",
    )
    add(
        "--eval-per-task",
        type=count,
        default=50,
        help="validation seeds per task for the final paired comparison; 0: none (default: %(default)s)",
    )
    add("--no-progress", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        hp = parse_hp(args.hp)
        try:
            check_hyperparameters(args.algo, hp)
        except ImportError:
            raise ValueError(
                "needs Stable-Baselines3: pip install 'hybrid-delegation[sb3]'"
            ) from None
        if args.tensorboard_log is not None:
            try:
                import tensorboard  # noqa: F401
            except ImportError:
                raise ValueError(
                    "--tensorboard-log needs the tensorboard package: "
                    "pip install 'hybrid-delegation[tensorboard]'"
                ) from None
        kwargs = env_kwargs_from(args)
        env = ManagerEnv(**kwargs)  # fail fast on a bad team, task or setting
        kwargs["scenario"] = env.scenario.config.to_mapping()  # the contents, not a file name
        out = Path(args.out or f"results/sb3/{env.team.name}_{args.algo}.zip")
        run_dir = Path(args.run_dir) if args.run_dir else out.with_suffix("")
        for path in (run_dir, *((Path(args.tensorboard_log),) if args.tensorboard_log else ())):
            if path.exists() and not path.is_dir():
                raise ValueError(f"{str(path)!r} exists and is not a folder")
        settings = Settings(
            run_dir,
            verbose=args.verbose,
            tensorboard_log=args.tensorboard_log,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            checkpoint_every=args.checkpoint_every,
            progress=not args.no_progress,
        )
    except ValueError as exc:
        print(f"train_sb3: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        path = train(
            args.algo,
            kwargs,
            args.timesteps,
            out,
            seed=args.seed,
            hyperparameters=hp,
            settings=settings,
        )
    except BadSettings as exc:  # a value the algorithm refuses (its own checks)
        print(f"train_sb3: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    done = SB3Manager(path).model.num_timesteps  # PPO and A2C round up to whole rollouts
    asked = "" if done == args.timesteps else f" (--timesteps {args.timesteps})"
    print(
        f"trained {args.algo} on {env.team.name}: {done} decisions{asked} in "
        f"{wall:.1f} s -> {path} (run folder {run_dir})"
    )
    if args.eval_per_task > 0:
        seeds = validation_episodes(args.eval_per_task * len(env.tasks), env.tasks)
        mine = [o == "goal" for o, _, _ in evaluate(SB3Manager(path), env, seeds)]
        solos = {
            d: [o == "goal" for o, _, _ in evaluate(AlwaysManager(d), env, seeds)]
            for d in env.driver_names
        }
        print("\n".join(comparison_lines(mine, solos)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

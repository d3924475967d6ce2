"""Training a Stable-Baselines3 manager on ``gym_env.ManagerEnv``: the algorithm's settings,
the run folder (``monitor.csv``, validation evaluations, checkpoints, TensorBoard) and the
metadata the SB3 manager checks. The command line is ``experiments.train_sb3``.

Nothing here imports SB3 or torch at module level: both come with the ``sb3`` extra, and
``experiments`` must load without them.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from experiments.seeds import validation_seeds
from gym_env.inprocess import ManagerEnv
from manager_agent.managers.sb3 import ALGOS, META_ATTR, META_FORMAT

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
#: Algorithm keywords that have their own flag (an --hp for them would be a second source).
FLAGGED: Mapping[str, str] = {
    "policy": "(always MlpPolicy)",
    "env": "(the team's ManagerEnv)",
    "seed": "--seed",
    "verbose": "--verbose",
    "tensorboard_log": "--tensorboard-log",
}


def check_hyperparameters(algo: str, hp: Mapping[str, Any]) -> None:
    """Raise ValueError for a keyword the algorithm does not take or that has its own flag,
    before anything is built or written."""
    import stable_baselines3 as sb3

    for key in hp:
        if key in FLAGGED:
            raise ValueError(f"--hp {key}: set it with {FLAGGED[key]}")
    params = inspect.signature(getattr(sb3, algo.upper()).__init__).parameters
    unknown = sorted(set(hp) - set(params))
    if unknown:
        raise ValueError(f"--hp: {algo} takes no keyword {', '.join(unknown)}")


class BadSettings(ValueError):
    """The algorithm refused its settings (an --hp value) before anything was written."""


class Settings:
    """What a training run writes besides the model, and how loudly it speaks."""

    def __init__(
        self,
        run_dir: str | Path | None = None,
        *,
        verbose: int = 0,
        tensorboard_log: str | Path | None = None,
        eval_every: int = 0,
        eval_episodes: int = 30,
        checkpoint_every: int = 0,
        progress: bool = False,
    ) -> None:
        """``run_dir``: where ``monitor.csv``, ``eval/`` and ``checkpoints/`` go (None: no
        monitor file, and evaluation and checkpoints need one). ``eval_every`` and
        ``checkpoint_every`` count decisions (0: off)."""
        if verbose not in (0, 1, 2):
            raise ValueError(f"verbose must be 0, 1 or 2, got {verbose!r}")
        for name, value, low in (
            ("eval_every", eval_every, 0),
            ("eval_episodes", eval_episodes, 1),
            ("checkpoint_every", checkpoint_every, 0),
        ):
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if run_dir is None and (eval_every or checkpoint_every):
            raise ValueError("evaluations and checkpoints need a run folder (run_dir)")
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.verbose, self.progress = verbose, progress
        self.tensorboard_log = None if tensorboard_log is None else str(tensorboard_log)
        self.eval_every, self.eval_episodes = eval_every, eval_episodes
        self.checkpoint_every = checkpoint_every


def train(
    algo: str,
    env_kwargs: Mapping[str, Any],
    timesteps: int,
    out: str | Path,
    *,
    seed: int = 0,
    hyperparameters: Mapping[str, Any] | None = None,
    progress: bool = False,
    settings: Settings | None = None,
) -> Path:
    """Train ``algo`` on ``ManagerEnv(**env_kwargs)`` for ``timesteps`` decisions and save it
    to ``out`` with the layout it was trained on (see ``manager_agent.managers.sb3``).
    ``settings``: the run folder, logging, evaluation and checkpoints (default: none)."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.monitor import Monitor

    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    settings = settings or Settings(progress=progress)
    hp = {**DEFAULTS[algo], **(hyperparameters or {})}
    check_hyperparameters(algo, hyperparameters or {})
    torch.set_num_threads(1)  # tiny networks: a thread pool costs more than it gives
    inner = ManagerEnv(**env_kwargs, seed=seed)
    # Built on an env that writes nothing, so a bad value (an --hp) leaves no files behind;
    # the monitored env replaces it once the model exists.
    try:
        model = getattr(sb3, algo.upper())(
            "MlpPolicy",
            Monitor(inner),
            **{"device": "cpu", **hp},
            seed=seed,
            verbose=settings.verbose,
            tensorboard_log=settings.tensorboard_log,
        )
    except (TypeError, ValueError, AssertionError) as exc:  # SB3 checks values with assert
        raise BadSettings(f"{algo}: {exc}") from None
    setattr(model, META_ATTR, _meta(algo, inner, env_kwargs, timesteps, seed, hp))
    if settings.tensorboard_log is None:  # SB3's own logger would leave an empty /tmp/SB3-*
        model.set_logger(_console_logger(settings.verbose))
    if settings.run_dir is not None:
        settings.run_dir.mkdir(parents=True, exist_ok=True)
        monitor = str(settings.run_dir / "monitor.csv")
        model.set_env(Monitor(inner, monitor, info_keywords=("is_success",)))
    model.learn(
        total_timesteps=int(timesteps),
        callback=_callbacks(algo, env_kwargs, seed, timesteps, settings),
        tb_log_name=f"{inner.team.name}_{algo}_s{seed}",
        progress_bar=False,
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(out))
    model.get_env().close()
    return out if out.suffix == ".zip" else out.with_name(out.name + ".zip")


def _console_logger(verbose: int) -> Any:
    """SB3's logger without a folder: stdout at ``verbose`` >= 1, else nothing. SB3 builds
    its default one in a fresh temporary folder per ``learn()`` and never removes it."""
    import sys

    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    return Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else [])


def _meta(
    algo: str,
    env: ManagerEnv,
    env_kwargs: Mapping[str, Any],
    timesteps: int,
    seed: int,
    hp: Mapping[str, Any],
) -> dict[str, Any]:
    """What the SB3 manager checks a simulator's hello against (``manager_agent.managers.sb3``)."""
    return {
        "format": META_FORMAT,
        "algo": algo,
        "team": env.team.name,
        "drivers": list(env.driver_names),
        "obs_names": list(env.obs_names),
        "env_kwargs": {k: _plain(v) for k, v in env_kwargs.items()},
        "timesteps": int(timesteps),
        "seed": int(seed),
        "hyperparameters": {k: _plain(v) for k, v in hp.items()},
    }


def _plain(value: Any) -> Any:
    """JSON-friendly metadata (tuples of tasks, ranges)."""
    if isinstance(value, (tuple, list, range)):
        return [_plain(v) for v in value]
    return value if isinstance(value, (str, int, float, bool, type(None))) else repr(value)


def _callbacks(
    algo: str, env_kwargs: Mapping[str, Any], seed: int, total: int, settings: Settings
) -> list[Any]:
    """The run's SB3 callbacks: progress bar, validation evaluations, checkpoints."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    from experiments.sb3.callbacks import ProgressBar, ValidationEval

    out: list[Any] = []
    if settings.progress:
        out.append(ProgressBar(total))
    run = settings.run_dir
    if run is not None and settings.eval_every:
        out.append(
            ValidationEval(
                _eval_env(env_kwargs, settings.eval_episodes, seed),
                run / "eval",
                eval_every=settings.eval_every,
                episodes=settings.eval_episodes,
                verbose=settings.verbose,
            )
        )
    if run is not None and settings.checkpoint_every:
        out.append(
            CheckpointCallback(
                settings.checkpoint_every,
                str(run / "checkpoints"),
                name_prefix=algo,
                verbose=settings.verbose,
            )
        )
    return out


def _eval_env(env_kwargs: Mapping[str, Any], n_episodes: int, seed: int) -> Any:
    """A second env that plays :func:`validation_episodes` in order: validation seeds are
    reserved, so it says so (``allow_reserved_seeds``); it never trains."""
    from stable_baselines3.common.monitor import Monitor

    env = ManagerEnv(
        **env_kwargs,
        episode_seeds=validation_seeds(n_episodes),  # the cycle's first n: validation_episodes
        order="cycle",
        allow_reserved_seeds=True,
        seed=seed,
    )
    return Monitor(env)

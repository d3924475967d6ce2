"""A manager from a library: a saved Stable-Baselines3 model decides who drives.

    manager-agent --manager manager_agent.managers.sb3:SB3Manager --manager-config sb3.toml

with ``sb3.toml``::

    model = "results/sb3/night1_colorblind1_dqn.zip"
    # algo = "dqn"            # only for a zip not written by experiments/train_sb3.py
    # deterministic = true

The model is trained on :mod:`gym_env` (``experiments/train_sb3.py``), whose observation is the
event's ``obs`` vector and whose action i is ``hello.drivers[i]``; so deciding is one
``model.predict(obs)``. ``stable_baselines3`` is imported when the manager is built, never at
module import, so listing managers does not need the ``sb3`` extra. The manager does not learn
online (SB3 trains through its own loop on the env); ``episode_end`` only counts.

A zip written by ``train_sb3`` carries the layout it was trained on (team, drivers,
observation names) as the model attribute ``hybrid_delegation``, and so do the checkpoints and
the best model of its run folder (``checkpoints/*.zip``, ``eval/best_model.zip``: SB3 saves the
attribute with the model); the manager checks every hello against it, so a model is never
silently applied to a team or observation layout it has not seen (a different driver order
would swap every decision).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any, Final

import numpy as np

from manager_agent.managers.base import Decision, Manager
from protocol import Hello, Intervention

#: The model attribute (saved in the zip's data) that says what the model was trained on.
META_ATTR: Final = "hybrid_delegation"
META_FORMAT: Final = 1
#: Algorithms whose models can drive a Discrete action (the ones SB3 ships that take one).
ALGOS: Final = ("dqn", "ppo", "a2c")


def read_meta(path: str | Path) -> dict[str, Any]:
    """The zip's ``hybrid_delegation`` metadata and the names of its saved attributes, read
    without building the model (so without knowing its class yet)."""
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data").decode("utf-8"))
    meta = data.get(META_ATTR) if isinstance(data.get(META_ATTR), dict) else {}
    return {"meta": meta, "keys": frozenset(data)}


def detect_algo(path: str | Path) -> str:
    """The algorithm of a saved model: from train_sb3's metadata, else from the attributes
    only one of the algorithms saves (SB3 writes no class name: PPO and A2C even share their
    policy class). Pass ``algo`` explicitly for anything else."""
    info = read_meta(path)
    algo = info["meta"].get("algo")
    if not algo:
        keys = info["keys"]
        if "target_update_interval" in keys:
            algo = "dqn"
        elif "clip_range" in keys:
            algo = "ppo"
        elif "gae_lambda" in keys:
            algo = "a2c"
    if algo not in ALGOS:
        raise ValueError(
            f"cannot tell the algorithm of {str(path)!r} (found {algo!r}); "
            f"pass algo = one of {list(ALGOS)}"
        )
    return str(algo)


def load_model(path: str | Path, algo: str | None = None, device: str = "cpu") -> Any:
    """Load a saved SB3 model of ``algo`` (detected when None) on ``device``."""
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:
        raise ValueError(
            "the SB3 manager needs the 'sb3' extra: pip install '.[sb3]' "
            f"(stable-baselines3 beside the installed torch): {exc}"
        ) from None
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SB3 model {str(path)!r} does not exist")
    name = (algo or detect_algo(path)).lower()
    if name not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {name!r}")
    cls = getattr(sb3, name.upper())
    return cls.load(str(path), device=device)


class SB3Manager(Manager):
    """Decides with ``model.predict(obs, deterministic=...)`` of a saved SB3 model."""

    name = "sb3"

    def __init__(
        self,
        model: str | Path,
        algo: str | None = None,
        deterministic: bool = True,
        device: str = "cpu",
        threads: int | None = 1,
        check_layout: bool = True,
    ) -> None:
        """``model``: the zip path. ``threads``: torch threads (1: a tiny MLP answers faster
        without a pool, and the result does not depend on the machine's core count; None
        leaves torch alone). ``check_layout``: compare hellos with the model's metadata.
        It takes no ``seed`` (the loader passes none): prediction is deterministic unless
        ``deterministic`` is false, and then SB3's own seeding applies."""
        if threads is not None:
            import torch

            torch.set_num_threads(int(threads))
        self.path = Path(model)
        self.model = load_model(self.path, algo, device)
        self.deterministic = bool(deterministic)
        self.check_layout = bool(check_layout)
        meta = getattr(self.model, META_ATTR, None)
        self.meta: dict[str, Any] = dict(meta) if isinstance(meta, dict) else {}
        space = self.model.action_space
        if not hasattr(space, "n"):
            raise ValueError(f"{self.path}: the model's action space {space} is not Discrete")
        self.n_actions = int(space.n)
        self.n_obs = int(np.prod(self.model.observation_space.shape))
        self._checked: dict[str, Hello] = {}
        self.episodes = 0
        self.name = f"sb3:{self.path.name}"

    def check(self, hello: Hello) -> None:
        """Raise ValueError when the simulator's layout is not the model's."""
        if self._checked.get(hello.sim_id) is hello:
            return
        if len(hello.drivers) != self.n_actions:
            raise ValueError(
                f"{self.path.name}: {self.n_actions} actions, but simulator {hello.sim_id!r} "
                f"has drivers {list(hello.drivers)}"
            )
        if len(hello.obs_names) != self.n_obs:
            raise ValueError(
                f"{self.path.name}: observations of {self.n_obs} entries, but simulator "
                f"{hello.sim_id!r} sends {len(hello.obs_names)}"
            )
        if self.check_layout and self.meta:
            for key, have in (("drivers", hello.drivers), ("obs_names", hello.obs_names)):
                want = self.meta.get(key)
                if want is not None and tuple(want) != tuple(have):
                    raise ValueError(
                        f"{self.path.name} was trained with other {key} than simulator "
                        f"{hello.sim_id!r} has (team {self.meta.get('team')!r} vs "
                        f"{hello.team!r}); set check_layout = false to override"
                    )
        self._checked[hello.sim_id] = hello

    def episode_start(self, hello: Hello, event: Intervention) -> None:
        self.check(hello)

    def decide(self, decision: Decision) -> str:
        self.check(decision.hello)
        obs = np.asarray(decision.obs, dtype=np.float32)
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return decision.drivers[int(np.asarray(action).reshape(-1)[0])]

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        self.episodes += 1

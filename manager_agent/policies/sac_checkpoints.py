"""The SAC manager's checkpoints: what a file holds to resume exactly, and how it is read back.

Apart from the manager so that its decisions and learning read on their own; the file format
and the atomic writes are ``manager_agent.learning.checkpoints``. :class:`SACCheckpoints` is a
mixin of :class:`~manager_agent.policies.sac_manager.SACManager`: it reads and sets the
manager's nets, replay, config, seed, schedule position, random stream, clock and the hello
its nets were built for (``built``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from manager_agent.learning import checkpoints as ckpt

#: 2: the replay's contents, the random streams, seed and wall time; 3: the network's input
#: (``input_dim``) may differ from the obs (``obs_dim``): the ``features`` setting; 4: the
#: hello the network was built for (``obs_names``, ``obs_units``, ``asking_rule``:
#: ``checkpoints.check_hello``).
#: Formats 2 and 3 still load (their input is the obs; only its length is checked).
CHECKPOINT_FORMAT = 4
READS_FORMATS = (2, 3, 4)


class SACCheckpoints:
    """``state``/``save``, the periodic ``checkpoint`` and its snapshot, and ``_restore``."""

    def state(self, replay: bool = True) -> dict[str, Any]:
        """Everything to resume exactly: state dicts, config, seed, schedule position, random
        streams and (``replay``) the replay's contents; without them, a policy snapshot."""
        assert self.nets is not None and self.replay is not None
        n = self.nets
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.cfg.to_dict(),
            "seed": self.seed,
            "obs_dim": self.obs_dim,
            "input_dim": n.input_dim,
            "drivers": list(self.drivers),
            **self.built,
            "episodes_done": self.episodes_done,
            "updates": self.updates,
            "wall_s": self._wall(),
            **ckpt.nets_state(n),
            "replay": ckpt.replay_state(self.replay) if replay else self.replay.config(),
            "rng": ckpt.rng_state(self._rng),
        }

    def save(self, path: str | Path) -> None:
        """A full checkpoint, atomically (never a half-written file)."""
        ckpt.save_atomically(self.state(), path)

    def checkpoint(self) -> None:
        """The periodic checkpoint: latest.pt, then the policy snapshot (the logs flushed
        first, so they never lag behind what a resumed run continues from)."""
        assert self.checkpoint_dir is not None
        self._log.flush()
        self.save(self.checkpoint_dir / ckpt.LATEST)
        self._snapshot()

    def _snapshot(self) -> None:
        """This episode count's policy snapshot (again on resume, if a kill came before it)."""
        assert self.checkpoint_dir is not None
        path = self.checkpoint_dir / ckpt.snapshot_name(self.episodes_done)
        if not path.exists():
            ckpt.save_atomically(self.state(replay=False), path)

    def _restore(self, path: Path, st: dict[str, Any]) -> None:
        obs_dim = int(st["obs_dim"])
        self._build(obs_dim, tuple(st["drivers"]), int(st.get("input_dim", obs_dim)))
        self.built = {k: st[k] for k in ckpt.BUILT_FOR if k in st}
        n = self.nets
        assert n is not None and self.replay is not None
        ckpt.restore_nets(n, st)
        self.episodes_done, self.updates = int(st["episodes_done"]), int(st["updates"])
        self._t0 -= float(st["wall_s"])
        ckpt.restore_rng(self._rng, st["rng"])
        if "obs" in st["replay"]:
            ckpt.restore_replay(self.replay, st["replay"])
        elif not self.greedy:
            raise ValueError(
                f"checkpoint {path} is a policy snapshot without its replay: evaluate it "
                f"(greedy = true) or resume training from {ckpt.LATEST}"
            )

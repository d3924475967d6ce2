"""Checkpoint files of a trainer: written atomically, read as plain data, resumable exactly.

Why apart from the algorithm: what makes a resumed run continue *exactly* as an uninterrupted
one (the replay's contents and sum tree, every random stream) is bookkeeping that does not
belong in the SAC code, and a file that a kill can cut short must never replace a good one.

* :func:`save_atomically` writes a temporary file beside the target, then ``os.replace`` (atomic
  on POSIX): a reader sees the old checkpoint or the new one, never half of one.
* :func:`read_checkpoint` loads with ``weights_only=True`` (a checkpoint cannot run code) and
  checks the format number: an old or foreign file is one clear error.
* :func:`nets_state` / :func:`restore_nets`: every network's and optimizer's state dict and
  log(alpha), by the attribute names :data:`NETS` and :data:`OPTIMIZERS`;
* :func:`replay_state` / :func:`restore_replay`: a prioritized replay's filled rows, its tree,
  cursor, schedule position and generator state; :func:`rng_state` / :func:`restore_rng`: the
  trainer's own ``random.Random`` and torch's generator.
* A checkpoint folder holds ``latest.pt`` (everything; replaced every time) and
  ``episode-NNNNNN.pt`` snapshots (the policy without the replay: small, for learning curves).
"""

from __future__ import annotations

import os
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from protocol import Hello, unit_head

LATEST = "latest.pt"
_SNAPSHOT = re.compile(r"episode-(\d+)\.pt")
#: The networks and the optimizers a checkpoint holds, by their attribute names on SACNets.
NETS = ("actor", "q1", "q2", "q1_targ", "q2_targ")
OPTIMIZERS = ("actor_opt", "critic_opt", "alpha_opt")


def check_periodic(every: object, folder: object) -> None:
    """Periodic checkpoints need both a period (an integer >= 0; 0: none) and a folder."""
    if not isinstance(every, int) or isinstance(every, bool) or every < 0:
        raise ValueError(f"checkpoint_every must be an integer >= 0, got {every!r}")
    if bool(every) != bool(folder):
        raise ValueError("checkpoint_every and checkpoint_dir go together (one needs the other)")


def ready_folder(folder: str | Path) -> Path:
    """The periodic checkpoints' folder, created now: a path that cannot hold them (a file, a
    folder without permission) is one line at the start, not a failure at the first one."""
    path = Path(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"checkpoint_dir {str(path)!r}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ValueError(f"checkpoint_dir {str(path)!r} is not writable")
    return path


#: What a network keeps of the hello it was built for, to check every later one against
#: (:func:`check_hello`); a format-4 checkpoint holds them.
BUILT_FOR = ("obs_names", "obs_units", "asking_rule")


def built_for(hello: Hello) -> dict[str, Any]:
    """The :data:`BUILT_FOR` fields of ``hello``, as plain data (lists, not tuples)."""
    return {k: list(v) if isinstance(v := getattr(hello, k), tuple) else v for k in BUILT_FOR}


def check_hello(
    hello: Hello, drivers: tuple[str, ...], obs_dim: int, built: dict[str, Any], training: bool
) -> None:
    """A hello against what a manager's network was built for: its ``drivers``, ``obs_dim``
    and ``built``'s ``obs_names``, ``obs_units`` and ``asking_rule`` (the hello it first met, or
    a format-4 checkpoint's; an older file holds none, and only the length is checked). Names
    and units (their heads, ``protocol.unit_head``: a reworded description changes nothing),
    not only their count: two layouts of one length (detections on or off, another speed
    scale, a zeroed context estimate) mean different things to the network. ``training``: a
    learner also refuses another asking rule (one run would learn from two kinds of decision
    point); an evaluation may deliberately run under another."""
    who = f"simulator {hello.sim_id}"
    if tuple(hello.drivers) != drivers:
        raise ValueError(
            f"{who} has drivers {list(hello.drivers)}; this manager's are {list(drivers)}"
        )
    names = tuple(built.get("obs_names") or ())
    if names and tuple(hello.obs_names) != names:
        gone = [n for n in names if n not in hello.obs_names]
        new = [n for n in hello.obs_names if n not in names]
        what = (
            f"lacks {_some(gone)}"
            if gone
            else f"adds {_some(new)}"
            if new
            else "has the same entries in another order"
        )
        raise ValueError(f"{who}'s observation {what} against this manager's network")
    units = tuple(map(unit_head, built.get("obs_units") or ()))
    heads = tuple(map(unit_head, hello.obs_units))
    if units and heads != units:
        i = next(i for i, (a, b) in enumerate(zip(heads, units, strict=True)) if a != b)
        raise ValueError(
            f"{who}'s observation entry {hello.obs_names[i]!r} has unit {hello.obs_units[i]!r}; "
            f"this manager's network learned it as {units[i]!r}"
        )
    if not names and len(hello.obs_names) != obs_dim:
        raise ValueError(
            f"{who} has {len(hello.obs_names)} observations; this manager's network takes {obs_dim}"
        )
    rule = built.get("asking_rule")
    if training and rule and hello.asking_rule != rule:
        raise ValueError(
            f"{who} asks under rule {hello.asking_rule!r}; this manager learns under {rule!r} "
            "(evaluate with greedy = true to run it under another rule)"
        )


def _some(names: list[str]) -> str:
    """The first name, and how many more: ``'a' and 2 more``."""
    return f"{names[0]!r}" + (f" and {len(names) - 1} more" if len(names) > 1 else "")


def clear_stale(folder: str | Path) -> None:
    """Remove the temporary files a killed writer left (the checkpoints themselves are whole)."""
    for tmp in Path(folder).glob(".*.pt.*.tmp"):
        tmp.unlink(missing_ok=True)


def snapshot_name(episodes: int) -> str:
    return f"episode-{episodes:06d}.pt"


def snapshots(folder: str | Path) -> list[tuple[int, Path]]:
    """The snapshots in ``folder`` as (episodes, path), by episode count."""
    found = []
    for p in Path(folder).glob("episode-*.pt"):
        m = _SNAPSHOT.fullmatch(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def resolve(path: str | Path) -> Path:
    """A checkpoint file, or a checkpoint folder's ``latest.pt``."""
    path = Path(path)
    return path / LATEST if path.is_dir() else path


def save_atomically(state: dict[str, Any], path: str | Path) -> None:
    """``torch.save`` to a temporary file in the same folder, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_checkpoint(path: str | Path, fmt: int | tuple[int, ...]) -> dict[str, Any]:
    """The checkpoint's dict; one-line ValueErrors for a missing, foreign or old file.
    ``fmt``: the format, or the formats, this version reads."""
    formats = (fmt,) if isinstance(fmt, int) else tuple(fmt)
    try:
        st = torch.load(path, weights_only=True)
    except OSError as exc:
        raise ValueError(f"checkpoint {path}: {exc.strerror}") from None
    except Exception as exc:  # not a torch file, or one that is not plain data
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"checkpoint {path}: not a SAC checkpoint ({text})") from None
    if not isinstance(st, dict) or st.get("format") not in formats:
        found = st.get("format") if isinstance(st, dict) else type(st).__name__
        raise ValueError(
            f"checkpoint {path}: format {found!r} is not supported (this version reads "
            f"{_either('format', formats)}): train again, or load it with the version that "
            "wrote it"
        )
    return st


def nets_state(nets: Any) -> dict[str, Any]:
    """Every network's and optimizer's state dict, then log(alpha), in that order."""
    return {
        **{name: getattr(nets, name).state_dict() for name in (*NETS, *OPTIMIZERS)},
        "log_alpha": nets.log_alpha.detach().clone(),
    }


def restore_nets(nets: Any, st: dict[str, Any]) -> None:
    """The inverse of :func:`nets_state`, in place."""
    for name in (*NETS, *OPTIMIZERS):
        getattr(nets, name).load_state_dict(st[name])
    with torch.no_grad():
        nets.log_alpha.copy_(st["log_alpha"])


def replay_state(replay: Any) -> dict[str, Any]:
    """Everything a ``PrioritizedReplay`` needs to continue exactly (filled rows only)."""
    n = replay.size
    return {
        **replay.config(),
        "size": n,
        "cursor": replay.cursor,
        "obs": torch.from_numpy(replay.obs[:n].copy()),
        "next_obs": torch.from_numpy(replay.next_obs[:n].copy()),
        "actions": torch.from_numpy(replay.actions[:n].copy()),
        "rewards": torch.from_numpy(replay.rewards[:n].copy()),
        "dones": torch.from_numpy(replay.dones[:n].copy()),
        "tree": torch.from_numpy(replay.tree.nodes.copy()),
        "rng": replay.rng.bit_generator.state,
    }


def restore_replay(replay: Any, st: dict[str, Any]) -> None:
    """The inverse of :func:`replay_state`, into a replay built with the same settings."""
    n = int(st["size"])
    if n > replay.capacity or st["tree"].shape != replay.tree.nodes.shape:
        raise ValueError("checkpoint: its replay does not fit this replay's capacity")
    for name in ("obs", "next_obs", "actions", "rewards", "dones"):
        getattr(replay, name)[:n] = st[name].numpy()
    replay.tree.nodes[:] = st["tree"].numpy()
    replay.size, replay.cursor = n, int(st["cursor"])
    replay.samples, replay.max_priority = int(st["samples"]), float(st["max_priority"])
    replay.rng = np.random.default_rng()
    replay.rng.bit_generator.state = st["rng"]


def rng_state(rng: random.Random) -> dict[str, Any]:
    """The trainer's random streams: its own generator and torch's default one."""
    version, internal, gauss = rng.getstate()
    return {
        "python": [version, list(internal), gauss],
        "torch": torch.get_rng_state(),
    }


def restore_rng(rng: random.Random, st: dict[str, Any]) -> None:
    version, internal, gauss = st["python"]
    rng.setstate((version, tuple(internal), gauss))
    torch.set_rng_state(st["torch"])


def _either(what: str, values: tuple[int, ...]) -> str:
    """``format 3``, ``formats 2 or 3``, ``formats 2, 3 or 4``."""
    if len(values) == 1:
        return f"{what} {values[0]}"
    return f"{what}s {', '.join(map(str, values[:-1]))} or {values[-1]}"

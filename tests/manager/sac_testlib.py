"""Shared by the SAC checkpoint, log and reproducibility tests: a small SAC manager trained
in-process on a real simulator (enough episodes for gradient updates, a few seconds)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import torch

from experiments.train_inprocess import train
from manager_agent.learning.checkpoints import NETS
from manager_agent.policies.sac_manager import SACManager
from protocol import Intervention
from sim_server.episodes import Scenario
from sim_server.teams import load_team

TEAM = "distracted_none"
SMALL = {
    "solo_episodes": 1,
    "random_episodes": 2,
    "hidden": 16,
    "batch_size": 16,
    "updates_per_episode": 4,
}
EPISODES = 13  # 2 solo + 2 random + 9 learning episodes: 36 gradient steps
# the same run as a train_inprocess command line
CLI = [
    "--team",
    TEAM,
    "--solo",
    "1",
    "--random",
    "2",
    "--learn",
    "9",
    "--test-per-task",
    "1",
    *("--set", "hidden=16", "--set", "batch_size=16", "--set", "updates_per_episode=4"),
]


def trained(seed: int, episodes: int = EPISODES, **kw: Any) -> SACManager:
    """A manager trained on episodes 0 .. episodes - 1 (seed k for episode k)."""
    m = SACManager(seed=seed, **{**SMALL, **kw})
    train(m, load_team(TEAM), Scenario(), episodes, start=m.episodes_done)
    return m


def resume(m: SACManager, episodes: int = EPISODES) -> SACManager:
    train(m, load_team(TEAM), Scenario(), episodes, start=m.episodes_done)
    return m


def same_nets(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Bit-identical parameters of every net (two state() or checkpoint dicts)."""
    return all(
        a[name].keys() == b[name].keys()
        and all(torch.equal(a[name][k], b[name][k]) for k in a[name])
        for name in NETS
    ) and torch.equal(a["log_alpha"], b["log_alpha"])


def csv_rows(path: Path, without: tuple[str, ...] = ("wall_s",)) -> list[dict[str, str]]:
    """A CSV log's rows without the columns that differ between runs by nature (wall time)."""
    with open(path, encoding="utf-8", newline="") as f:
        return [{k: v for k, v in row.items() if k not in without} for row in csv.DictReader(f)]


def synthetic_event(
    sim_id: str, episode: int, seq: int, obs: tuple[float, ...], terminal: bool = False
) -> Intervention:
    """An event of a synthetic 'left' episode: the start at seq 0, a speed cue after, a goal
    at the end (for tests of the manager's bookkeeping that need no simulator)."""
    return Intervention(
        sim_id=sim_id,
        episode=episode,
        seed=episode,
        task="left",
        seq=seq,
        step=seq * 10,
        t=float(seq),
        cues=("goal",) if terminal else (("start",) if seq == 0 else ("speed",)),
        onsets={},
        driver=None if seq == 0 else "ai",
        obs=obs,
        terminal=terminal,
        outcome="goal" if terminal else None,
    )

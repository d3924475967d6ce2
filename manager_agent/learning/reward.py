"""The manager's episodic reward (docs/design.md, "The manager's reward"; paper Table 3):

    R = 1{goal reached} - tanh(sum_x n_x * c_x / delta)

with n_x the number of *onsets* of cue x in the episode (a violation lasting several steps counts
once), the costs c_x of the cue vocabulary (``protocol.CUE_COSTS``: speed 5, proximity 20,
collision 75) and delta = 300. The manager computes it itself from the ``onsets`` of the events
it received: the simulator sends no reward.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from protocol import CUE_COSTS


@dataclass(frozen=True)
class RewardConfig:
    costs: Mapping[str, float] = field(default_factory=lambda: dict(CUE_COSTS))
    delta: float = 300.0


def episodic_reward(
    goal: bool, onsets: Mapping[str, int], cfg: RewardConfig | None = None
) -> float:
    cfg = cfg or RewardConfig()
    penalty = sum(n * cfg.costs.get(cue, 0.0) for cue, n in onsets.items())
    return (1.0 if goal else 0.0) - math.tanh(penalty / cfg.delta)


class EpisodeTally:
    """Accumulates one episode's cue onsets from its events, in order."""

    def __init__(self) -> None:
        self.onsets: dict[str, int] = {}
        self.decisions = 0

    def add(self, onsets: Mapping[str, int]) -> None:
        for cue, n in onsets.items():
            self.onsets[cue] = self.onsets.get(cue, 0) + int(n)

"""What the in-process and the remote environment share: spaces, reward, info, episode ends.

Kept free of ``sim_server`` on purpose: the remote environment plays the manager's side and,
like ``manager_agent``, must work with nothing but the protocol (docs/design.md: "the manager process must
be able to run with no access to the simulator's code or state").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np
from gymnasium import spaces

from manager_agent.learning.reward import EpisodeTally, RewardConfig, episodic_reward

#: ``reward_mode`` values. "terminal": the episodic reward R (docs/design.md) at the terminal step, 0
#: before (the paper's signal). "dense": the same R spread over the steps as it accrues (the
#: change of -tanh(penalty / delta) at each step, plus 1 at a goal), so the undiscounted return
#: of every episode is exactly R, but a cue costs at the step that caused it.
REWARD_MODES: Final = ("terminal", "dense")

#: Outcomes that end an episode as an MDP termination (an absorbing state); a timeout is a
#: truncation (the time limit cut the episode, the state itself is not terminal); an aborted
#: remote episode is a truncation too (it was cut short by the transport, never learned from).
TERMINATING: Final = frozenset({"goal", "collision"})
TRUNCATING: Final = frozenset({"timeout", "aborted"})

OBS_DTYPE: Final = np.float32


def observation_space(n_obs: int) -> spaces.Box:
    """Unbounded: the simulator keeps most entries in [-1, 1], but its context features and a
    speeding car's speed are not clipped, and a false bound would make check_env (and any
    algorithm that trusts the bounds) wrong rather than merely loose."""
    return spaces.Box(low=-np.inf, high=np.inf, shape=(n_obs,), dtype=OBS_DTYPE)


def action_space(drivers: Sequence[str]) -> spaces.Discrete:
    """Action i is the i-th driver of the team (the team file's order, the hello's order)."""
    if not drivers:
        raise ValueError("a team needs at least one driver")
    return spaces.Discrete(len(drivers))


def action_index(space: spaces.Discrete, action: int | np.integer) -> int:
    """The driver index an action names; a ValueError for a value that is not one of the
    space's integers (``1.5``, ``-1``, ``n``): both envs accept the same actions."""
    if not space.contains(np.int64(action)) or int(action) != action:
        raise ValueError(f"action must be an int in [0, {space.n}), got {action!r}")
    return int(action)


def reset_seed(seed: int | None, init_seed: int | None, seeded: bool) -> int | None:
    """The seed a ``reset`` uses: its own; else, at the first reset of an env not seeded yet,
    the constructor's, so that ``gymnasium.make(..., seed=s)`` alone is reproducible."""
    return init_seed if seed is None and not seeded else seed


def to_obs(values: Sequence[float]) -> np.ndarray:
    """The observation as Gymnasium wants it: a fresh float32 array (never a view a caller
    could mutate behind the episode's back)."""
    return np.asarray(values, dtype=OBS_DTYPE).copy()


def reward_config(value: RewardConfig | Mapping[str, Any] | None) -> RewardConfig:
    """A RewardConfig from itself, a mapping (``costs``, ``delta``) or None (the design's)."""
    if value is None or isinstance(value, RewardConfig):
        return value or RewardConfig()
    known = {"costs", "delta"}
    unknown = sorted(set(value) - known)
    if unknown:
        raise ValueError(f"unknown reward parameter(s) {unknown}; known: {sorted(known)}")
    base = RewardConfig()
    return RewardConfig(
        costs=dict(value.get("costs", base.costs)), delta=float(value.get("delta", base.delta))
    )


class RewardTracker:
    """One episode's cue onsets and the reward each step pays, in either ``reward_mode``.

    The manager computes its reward itself from the onsets the events carry (the simulator
    sends none), exactly as ``manager_agent.agent.Agent`` does, so a model trained here sees the
    reward a manager over Zenoh would compute.
    """

    def __init__(self, mode: str = "terminal", cfg: RewardConfig | None = None) -> None:
        if mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {list(REWARD_MODES)}, got {mode!r}")
        self.mode = mode
        self.cfg = cfg or RewardConfig()
        self.tally = EpisodeTally()
        self._paid = 0.0  # dense mode: -tanh(penalty/delta) already paid out

    def start(self, onsets: Mapping[str, int]) -> None:
        """A new episode, with the onsets of its start event."""
        self.tally = EpisodeTally()
        self.tally.add(onsets)
        self._paid = 0.0

    def step(self, onsets: Mapping[str, int], outcome: str | None) -> float:
        """Add the onsets of the event that ended this step; the reward for the step."""
        self.tally.add(onsets)
        self.tally.decisions += 1
        if outcome == "aborted":
            return 0.0  # nothing to learn from; what dense mode paid already stays paid
        done = outcome is not None
        if self.mode == "terminal":
            return self.episode_reward(outcome == "goal") if done else 0.0
        owed = episodic_reward(False, self.tally.onsets, self.cfg)  # -tanh(penalty/delta)
        reward = owed - self._paid
        self._paid = owed
        if outcome == "goal":
            reward += 1.0
        return float(reward)

    def episode_reward(self, goal: bool) -> float:
        """R of the episode so far (docs/design.md, "The manager's reward")."""
        return episodic_reward(goal, self.tally.onsets, self.cfg)


def event_info(
    *,
    seed: int,
    task: str,
    seq: int,
    step: int,
    t: float,
    cues: Sequence[str],
    onsets: Mapping[str, int],
    driver: str | None,
    outcome: str | None,
) -> dict[str, Any]:
    """The ``info`` of a reset or step: what the event said besides the observation. Only
    plain values, so vector envs can stack them and a results log can store them."""
    return {
        "seed": int(seed),
        "task": str(task),
        "seq": int(seq),
        "sim_step": int(step),
        "t": float(t),
        "cues": tuple(cues),
        "onsets": dict(onsets),
        "driver": driver,
        "outcome": outcome,
    }


def terminal_info(info: dict[str, Any], tracker: RewardTracker, outcome: str) -> dict[str, Any]:
    """Add the episode's summary to the info of its last step.

    ``is_success`` is Stable-Baselines3's convention (read by its ``Monitor`` ``info_keywords``,
    its rollout logger and ``EvalCallback``): True iff the goal was reached, so n_g reaches
    SB3's logs as ``success_rate``. An aborted remote attempt gets no ``is_success``: it is
    neither a success nor a failure of the policy, and SB3 skips episodes without the key.
    """
    info["episode_reward"] = (
        0.0 if outcome == "aborted" else tracker.episode_reward(outcome == "goal")
    )
    info["onset_counts"] = dict(tracker.tally.onsets)
    info["decisions"] = tracker.tally.decisions
    info["goal"] = outcome == "goal"
    if outcome != "aborted":
        info["is_success"] = outcome == "goal"
    return info


def episode_flags(outcome: str | None) -> tuple[bool, bool]:
    """(terminated, truncated) for an event's outcome (None: the episode goes on)."""
    if outcome is None:
        return False, False
    if outcome in TERMINATING:
        return True, False
    if outcome in TRUNCATING:
        return False, True
    raise ValueError(f"unknown outcome {outcome!r}")

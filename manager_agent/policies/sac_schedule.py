"""The SAC manager's schedule (docs/design.md, "Training"), as pure functions of its position:
which phase an episode belongs to, the random stream it draws from, and the action its phase
imposes, so that the manager's class keeps only its bookkeeping.

Phases: ``solo:<driver>`` (``solo_episodes`` per driver, in hello order: always that driver),
``random`` (``random_episodes``: a uniformly random driver at each decision), ``learn``
(sampled from pi), and two that take no place in the schedule: ``greedy`` (evaluation) and
``partial`` (an episode joined mid-way, never learned from).
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

#: Phases of episodes the manager never learns from, which take no place in the schedule.
UNCOUNTED = ("greedy", "partial")


@dataclass
class Trace:
    """One open episode: its observations and chosen action indices, in order, and the random
    stream of its draws (random driver, sampling from pi)."""

    phase: str
    rng: random.Random
    obs: list[tuple[float, ...]] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    first: int | None = None  # the episode's first action (kept throughout with first_choice)


def phase_at(
    position: int, drivers: tuple[str, ...], solo_episodes: int, random_episodes: int
) -> str:
    """The phase of the episode at schedule ``position`` (no hello yet, so no ``drivers``: the
    solo phases are unknown, and the first phase is reported)."""
    if not drivers:
        return "solo" if solo_episodes > 0 else "random"
    n_solo = solo_episodes * len(drivers)
    if position < n_solo:
        return f"solo:{drivers[position // solo_episodes]}"
    if position < n_solo + random_episodes:
        return "random"
    return "learn"


def episode_rng(seed: int, position: int, task: str, episode_seed: int) -> random.Random:
    """The episode's own random stream, a function of the manager's seed, the schedule
    position and the episode's task and seed: an attempt the simulator aborts and runs again
    (a late reply under load) replays the same draws, so a dropped attempt never shifts the
    draws of every later episode (which made runs irreproducible)."""
    return random.Random(f"{seed}/{position}/{task}/{episode_seed}")


def imposed_action(trace: Trace, drivers: tuple[str, ...], first_choice: bool) -> int | None:
    """The action the episode's phase imposes (None: the policy decides): its first choice
    again with ``first_choice``, the phase's driver when solo, a uniform draw when random."""
    if first_choice and trace.first is not None:
        return trace.first
    if trace.phase.startswith("solo:"):
        return drivers.index(trace.phase[5:])
    if trace.phase == "random":
        return trace.rng.randrange(len(drivers))
    return None

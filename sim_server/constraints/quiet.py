"""A cheap test that no cue fires at a step: most steps of an episode, where the episode can
skip building a :class:`~sim_server.constraints.cues.Situation` and running the detectors.

:class:`QuietTest` is the detectors of ``cues.VIOLATIONS`` and ``cues.TERMINALS`` specialised to
one episode (its team car, goal, horizon and parameters), with what they look up once a step
read once per episode: the team path's speed limit plus tolerance on each stretch between
section changes, the goal's arc length less the threshold. It does the detectors' own
floating-point comparisons on the same values, and the proximity cue's distances as
:func:`~sim_server.cars.interaction.contact` computes them (any meeting closer than the safe
distance is the closest one's being closer), so it answers True exactly when every detector
answers False: tests/sim/test_quiet.py checks it against the detectors on random states of
every path pair of the three maps.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

from sim_server.cars.car import Car
from sim_server.cars.interaction import CROSS, Meeting
from sim_server.parameters import DrivingParams

_hypot = math.hypot


class QuietTest:
    """``quiet(others, team_contact, step)``: whether no violation and no terminal cue fires
    for the episode's team car at this step (the arguments are the Situation's fields)."""

    __slots__ = ("_changes", "_clear", "_d_safe", "_goal_at", "_max_steps", "_speed_max", "_team")

    def __init__(self, team: Car, s_goal: float, max_steps: int, p: DrivingParams) -> None:
        changes, sections = team.path.section_changes()
        self._team = team
        self._changes = changes
        # speed_violation: v > limit + tolerance, the sum taken once per stretch
        self._speed_max = tuple(p.limit(section) + p.speed_tolerance for section in sections)
        self._goal_at = s_goal - p.goal_threshold  # goal_reached: s >= s_goal - threshold
        self._max_steps = max_steps
        self._d_safe, self._clear = p.min_safe_distance, p.clear_distance

    def quiet(
        self,
        others: Sequence[tuple[Car, tuple[Meeting, ...]]],
        team_contact: bool,
        step: int,
    ) -> bool:
        if team_contact or step >= self._max_steps:  # collision, timeout
            return False
        team = self._team
        s = team.s
        if s >= self._goal_at:  # goal
            return False
        if team.v > self._speed_max[bisect_right(self._changes, s)]:  # speed
            return False
        d_safe, clear = self._d_safe, self._clear
        for car, meetings in others:  # proximity: contact(meeting, s, car.s, clear) per meeting
            s_j = car.s
            for m in meetings:
                ai = m.a0 - s
                aj = m.b0 - s_j
                if m.kind == CROSS:
                    if ai < -clear or aj < -clear:
                        continue
                    if _hypot(ai, aj) < d_safe:
                        return False
                    continue
                length = m.a1 - m.a0
                j_in = -aj >= 0.0 and -aj <= length
                i_in = -ai >= 0.0 and -ai <= length
                if j_in or i_in:
                    gap = (s_j - m.b0) - (s - m.a0)
                    if j_in and gap > 0.0:
                        if gap < d_safe:
                            return False
                    elif i_in and gap < 0.0 and -gap < d_safe:
                        return False
                    continue
                if ai < 0.0 or aj < 0.0:
                    continue
                if _hypot(ai, aj) < d_safe:
                    return False
        return True

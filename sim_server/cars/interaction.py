"""How two cars interact, from where their paths cross or share a lane.

One distance serves both the drivers' interaction test and the manager's proximity cue, so that
a driver that keeps clear of what it sees never fires the cue (docs/design.md, "Drivers"). It is measured
along the paths, to the conflict point:

- crossing or merge (before the shared lane begins): ``hypot(c_i - s_i, c_j - s_j)``, the
  distance of two cars approaching a right-angle crossing, with (c_i, c_j) the conflict point's
  arc length on each path. The relation counts while neither car has cleared the point by more
  than ``clear_distance``.
- a shared lane (following, after a merge or before a diverge): the gap along the lane.

Everything is plain floats: this runs for every pair of cars at every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sim_server.roads import Route
from sim_server.roads.conflicts import relate

CROSS = 0
SHARED = 1

INF = float("inf")

_hypot = math.hypot
_new = tuple.__new__  # Contact(...) without the named tuple's __new__ call


@dataclass(frozen=True, slots=True)
class Meeting:
    """One place where path i meets path j, in both paths' arc lengths.

    For CROSS, (a0, b0) is the crossing point. For SHARED, [a0, a1] on path i coincides with
    [b0, b0 + a1 - a0] on path j, same direction; (a0, b0) is where the shared lane begins.
    """

    kind: int
    a0: float
    b0: float
    a1: float = 0.0


def meetings_between(a: Route, b: Route) -> tuple[Meeting, ...]:
    """Where path a meets path b, ordered along a. Computed once per pair of paths."""
    rel = relate(a, b)
    out = [Meeting(CROSS, float(sa), float(sb)) for sa, sb in rel.crossings]
    out += [
        Meeting(SHARED, float(o.a_start), float(o.b_start), float(o.a_end)) for o in rel.overlaps
    ]
    return tuple(sorted(out, key=lambda meeting: meeting.a0))


class Contact(NamedTuple):
    """The current interaction of car i with car j at one meeting (a value, built for every
    pair of cars several times a step: a named tuple, which builds faster than a dataclass,
    and never changes once made).

    ``leader`` is True when j is ahead of i on a shared lane (i must keep its distance);
    ``follower`` is True when j is behind i on it (j's problem, but still close for the cue).
    ``ahead_i`` / ``ahead_j`` are the distances still to go to the conflict point.
    """

    distance: float
    kind: int
    ahead_i: float
    ahead_j: float
    leader: bool = False
    follower: bool = False


def contact(meeting: Meeting, s_i: float, s_j: float, clear: float) -> Contact | None:
    """The interaction of i (at s_i) with j (at s_j) through ``meeting``, or None if it no longer
    (or not yet, for a shared lane j has not entered) binds them."""
    ai = meeting.a0 - s_i
    aj = meeting.b0 - s_j
    if meeting.kind == CROSS:
        if ai < -clear or aj < -clear:
            return None
        return _new(Contact, (_hypot(ai, aj), CROSS, ai, aj, False, False))
    length = meeting.a1 - meeting.a0
    j_in = -aj >= 0.0 and -aj <= length
    i_in = -ai >= 0.0 and -ai <= length
    if j_in or i_in:
        gap = (s_j - meeting.b0) - (s_i - meeting.a0)  # > 0: j ahead of i on the shared lane
        if j_in and gap > 0.0:
            return _new(Contact, (gap, SHARED, ai, aj, True, False))  # leader
        if i_in and gap < 0.0:
            return _new(Contact, (-gap, SHARED, ai, aj, False, True))  # follower
        return None
    if ai < 0.0 or aj < 0.0:  # one has left the shared lane already: they diverged
        return None
    return _new(Contact, (_hypot(ai, aj), CROSS, ai, aj, False, False))  # both approach the merge


def closest_contact(
    meetings: tuple[Meeting, ...], s_i: float, s_j: float, clear: float
) -> Contact | None:
    """The binding interaction of i with j: the closest over all meetings that still count.

    The same as keeping the ``contact(meeting, s_i, s_j, clear)`` of least distance (the first
    of equal ones), with the one meeting most pairs have taken without a second call."""
    if len(meetings) == 1:
        return contact(meetings[0], s_i, s_j, clear)
    best: Contact | None = None
    for meeting in meetings:
        c = contact(meeting, s_i, s_j, clear)
        if c is not None and (best is None or c.distance < best.distance):
            best = c
    return best


def first_time_within(
    ai: float, aj: float, vi: float, vj: float, d: float, horizon: float
) -> float:
    """Earliest t in [0, horizon] at which hypot(ai - vi t, aj - vj t) < d, at constant speeds;
    INF if never. Closed form: a quadratic in t, so the prediction costs no loop."""
    c = ai * ai + aj * aj - d * d
    if c < 0.0:
        return 0.0
    a = vi * vi + vj * vj
    if a <= 1e-12:
        return INF
    b = -2.0 * (ai * vi + aj * vj)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return INF
    t = (-b - math.sqrt(disc)) / (2.0 * a)
    return t if 0.0 <= t <= horizon else INF


def gap_closing_time(
    gap: float, v_follower: float, v_leader: float, d: float, horizon: float
) -> float:
    """Earliest t in [0, horizon] at which a following gap falls below d at constant speeds."""
    if gap < d:
        return 0.0
    closing = v_follower - v_leader
    if closing <= 1e-12:
        return INF
    t = (gap - d) / closing
    return t if t <= horizon else INF

"""The paper's rule-based driver (Sec. "Driver Behavior"), with the defaults of docs/design.md, "Drivers".

Each step it (1) keeps the desired speed for its road section, braking ahead of a turn so that
it enters at the turn's limit and never speeding; (2) among the neighbours it detected, finds
those it interacts with: a car ahead on a shared lane it would come closer to than the safe
distance, or a car at a crossing/merge it must give way to that would come within the safe
distance of the conflict point with it, both predicted at constant speed over the horizon;
(3) takes the one with the earliest time of interaction as the key vehicle and (4) slows for it.

Who gives way at a crossing or merge: the car that would arrive later, ties to the higher
vehicle number; a car that ignores us (``gives_way`` False) is always given way to. So two
vehicles never both defer to each other. A car that can no longer stop short of the conflict
zone is committed: braking would leave it in the other's way, so it keeps its speed.
"""

from __future__ import annotations

import math

from sim_server.cars.car import Car
from sim_server.cars.interaction import (
    CROSS,
    INF,
    closest_contact,
    first_time_within,
    gap_closing_time,
)
from sim_server.drivers.driver import Neighbour
from sim_server.drivers.registry import register_policy
from sim_server.drivers.speed_plan import speed_plan
from sim_server.parameters import DrivingParams


def speed_keeping_action(path, s: float, v: float, p: DrivingParams) -> float:
    """Accelerate only while the next speed stays within the allowed speed; brake above it.

    The allowed speed is the section's limit, lowered ahead of a slower section to what braking
    at ``brake_plan_decel`` can still bring down to that section's limit at its start.
    """
    allowed = p.limit(path.section(s))
    b = p.brake_plan_decel
    reach = v * v / (2.0 * b) + v * p.dt + 1.0  # beyond this, no upcoming section binds yet
    probe = s
    while True:
        nxt = path.next_change(probe)
        if nxt is None:
            break
        s_change, section = nxt
        d = s_change - s
        if d > reach:
            break
        lim = p.limit(section)
        if lim < allowed:
            ahead = d - v * p.dt  # where we are after this step
            allowed = min(allowed, math.sqrt(lim * lim + 2.0 * b * ahead) if ahead > 0.0 else lim)
        probe = s_change + 1e-6
    if v + p.accel * p.dt <= allowed:
        return p.accel
    if v <= allowed:
        return 0.0
    return p.decel


def _eta(ahead: float, v: float) -> float:
    if ahead <= 0.0:
        return 0.0
    return ahead / v if v > 0.05 else INF


def _gives_way(me: Car, nb: Neighbour, ahead_me: float, ahead_other: float) -> bool:
    if not nb.gives_way:
        return True
    eta_me, eta_other = _eta(ahead_me, me.v), _eta(ahead_other, nb.car.v)
    if eta_me != eta_other:
        return eta_me > eta_other
    return me.id > nb.car.id


def rule_based_action(
    me: Car, neighbours: list[Neighbour], p: DrivingParams, conflict_zone: float
) -> float:
    """The rule-based driver's action (the definition; :meth:`RuleBasedPolicy.act` is its
    fast path): speed keeping, then the key vehicle among the neighbours it interacts with."""
    action = speed_plan(me.path, p).action(me.s, me.v)  # = speed_keeping_action(...)
    key_t = INF
    key_action = action
    d_safe, horizon = p.min_safe_distance, p.horizon
    for nb in neighbours:
        other = nb.car
        c = closest_contact(nb.meetings, me.s, other.s, p.clear_distance)
        if c is None:
            continue
        if c.kind == CROSS:
            if nb.follow_only:
                continue
            t = first_time_within(c.ahead_i, c.ahead_j, me.v, other.v, d_safe, horizon)
            if t >= key_t or not _gives_way(me, nb, c.ahead_i, c.ahead_j):
                continue
            stop = me.v * me.v / (2.0 * -p.decel)
            response = p.decel if c.ahead_i - stop >= conflict_zone else action
        elif c.leader:
            t = gap_closing_time(c.distance, me.v, other.v, d_safe, horizon)
            if t >= key_t:
                continue
            response = _follow(c.distance, me.v, other.v, p)
        else:
            continue
        key_t, key_action = t, response
    return min(action, key_action)


def _follow(gap: float, v: float, v_lead: float, p: DrivingParams) -> float:
    """Brake when, without braking now, the gap could no longer be kept above the safe
    distance by braking to the leader's speed; hold speed when the margin is thin."""
    b = -p.decel
    need = max(0.0, (v * v - v_lead * v_lead) / (2.0 * b)) + (v - v_lead) * p.dt
    margin = gap - p.min_safe_distance - need
    if margin < 0.0:
        return p.decel
    if margin < v * p.dt:
        return 0.0
    return p.accel


@register_policy("rule_based")
class RuleBasedPolicy:
    """The paper's rule-based driver. ``conflict_zone``: how far short of a conflict point (m,
    centre to point) a car must be able to stop for braking to keep it out of the other's way."""

    def __init__(self, conflict_zone: float = 4.0) -> None:
        self.conflict_zone = conflict_zone

    def act(self, me: Car, neighbours: list[Neighbour], p: DrivingParams) -> float:
        """:func:`rule_based_action`, bit for bit (tests/sim/test_rule_based_fast.py), at the
        cost of each car at each step: the plan read from the path's memo, no neighbour
        answered at once, and the contact of a neighbour met at one place (most) worked out
        in place as :func:`~sim_server.cars.interaction.contact` does, only as far as the
        rule reads it (a crossing's two distances, a leader's gap)."""
        hit = me.path.memo.get(id(p))  # speed_plan(me.path, p), without the call
        plan = hit[1] if hit is not None and hit[0] is p else speed_plan(me.path, p)
        s, v = me.s, me.v
        action = plan.action(s, v)
        if not neighbours:
            return action  # min(action, action)
        key_t = INF
        key_action = action
        d_safe, horizon, clear = p.min_safe_distance, p.horizon, p.clear_distance
        for nb in neighbours:
            other = nb.car
            meetings = nb.meetings
            s_j = other.s
            if len(meetings) == 1:
                m = meetings[0]
                if m.kind == CROSS:
                    if nb.follow_only:  # a crossing's contact is CROSS or none: skipped
                        continue
                    ai = m.a0 - s
                    aj = m.b0 - s_j
                    if ai < -clear or aj < -clear:
                        continue
                    leader = False
                else:
                    ai = m.a0 - s
                    aj = m.b0 - s_j
                    length = m.a1 - m.a0
                    j_in = -aj >= 0.0 and -aj <= length
                    i_in = -ai >= 0.0 and -ai <= length
                    if j_in or i_in:
                        gap = (s_j - m.b0) - (s - m.a0)
                        if not (j_in and gap > 0.0):
                            continue  # a follower, or no contact: the rule skips both
                        leader = True
                    elif ai < 0.0 or aj < 0.0:
                        continue
                    else:
                        if nb.follow_only:  # approaching the merge: a CROSS contact
                            continue
                        leader = False
            else:
                c = closest_contact(meetings, s, s_j, clear)
                if c is None:
                    continue
                if c.kind == CROSS:
                    if nb.follow_only:
                        continue
                    ai, aj, leader = c.ahead_i, c.ahead_j, False
                elif c.leader:
                    gap, leader = c.distance, True
                else:
                    continue
            if not leader:
                t = first_time_within(ai, aj, v, other.v, d_safe, horizon)
                if t >= key_t or not _gives_way(me, nb, ai, aj):
                    continue
                stop = v * v / (2.0 * -p.decel)
                response = p.decel if ai - stop >= self.conflict_zone else action
            else:
                t = gap_closing_time(gap, v, other.v, d_safe, horizon)
                if t >= key_t:
                    continue
                response = _follow(gap, v, other.v, p)
            key_t, key_action = t, response
        return min(action, key_action)

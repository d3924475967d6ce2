"""The speed-keeping rule precomputed for one path: the hot path of every car at every step,
and of the layout's timing reference (:func:`sim_server.episodes.scenario.free_flow_time`).

:func:`sim_server.drivers.rule_based.speed_keeping_action` is the definition, written against
the :class:`~sim_server.roads.Route` queries (``section``, ``next_change``). A
:class:`SpeedPlan` does the same floating-point operations in the same order on a path's
section changes read once (their speed limits looked up once, the probe that skips past a
change resolved to the index it lands on), so its actions are bit-identical to the
definition's, at a fraction of the calls: tests/sim/test_speed_plan.py checks both on random
states and paths, and the episodes' reference set (docs/benchmarks.md, "Where a simulator
step's time goes") that no episode changed.
"""

from __future__ import annotations

import math
from bisect import bisect_right

from sim_server.parameters import DrivingParams

_PROBE = 1e-6  # the definition's step past a change point (speed_keeping_action)
_sqrt = math.sqrt


class SpeedPlan:
    """``action(s, v)`` = ``speed_keeping_action(path, s, v, params)``, and the free-flow
    time of the timing reference, for one (path, params)."""

    __slots__ = (
        "_acc",
        "_acc_dt",
        "_b",
        "_b2",
        "_changes",
        "_decel",
        "_dt",
        "_lims",
        "_n",
        "_next",
    )

    def __init__(self, path, p: DrivingParams) -> None:
        changes, sections = path.section_changes()
        self._changes = changes
        self._lims = tuple(p.limit(sec) for sec in sections)  # limit on stretch k
        # the definition probes s_change + 1e-6 for the change after change j: its index
        self._next = tuple(bisect_right(changes, c + _PROBE) for c in changes)
        self._n = len(changes)
        self._dt, self._b = p.dt, p.brake_plan_decel
        self._b2 = 2.0 * p.brake_plan_decel
        self._acc, self._decel = p.accel, p.decel
        self._acc_dt = p.accel * p.dt

    def action(self, s: float, v: float) -> float:
        """The speed-keeping action at (s, v): accelerate, hold (0.0) or decelerate."""
        changes, lims, dt = self._changes, self._lims, self._dt
        i = bisect_right(changes, s)
        allowed = lims[i]
        b2 = self._b2
        reach = v * v / b2 + v * dt + 1.0
        n = self._n
        while i < n:
            d = changes[i] - s
            if d > reach:
                break
            lim = lims[i + 1]
            if lim < allowed:
                ahead = d - v * dt
                x = _sqrt(lim * lim + b2 * ahead) if ahead > 0.0 else lim
                if x < allowed:  # min(allowed, x)
                    allowed = x
            i = self._next[i]
        if v + self._acc_dt <= allowed:
            return self._acc
        if v <= allowed:
            return 0.0
        return self._decel

    def free_flow_time(self, s0: float, v0: float, s_target: float) -> float:
        """:func:`~sim_server.episodes.scenario.free_flow_time` on this path: the same loop
        with :meth:`action` inlined (the layout's bisection runs it a dozen times per car).

        Where the car holds its speed with no section change within reach, the next step
        holds again for as long as the change stays beyond reach (the same speed gives the
        same reach, the same stretch the same limit): those steps only add ``v * dt`` to the
        position and ``dt`` to the time, the definition's own operations in its order."""
        changes, lims, nxt, n = self._changes, self._lims, self._next, self._n
        dt, b2, acc_dt = self._dt, self._b2, self._acc_dt
        acc, decel = self._acc, self._decel
        s, v, t = s0, v0, 0.0
        limit = 10_000
        while s < s_target and limit:
            i = j = bisect_right(changes, s)
            allowed = lims[i]
            reach = v * v / b2 + v * dt + 1.0
            clear = True  # no section change within reach
            while j < n:
                d = changes[j] - s
                if d > reach:
                    break
                clear = False
                lim = lims[j + 1]
                if lim < allowed:
                    ahead = d - v * dt
                    x = _sqrt(lim * lim + b2 * ahead) if ahead > 0.0 else lim
                    if x < allowed:
                        allowed = x
                j = nxt[j]
            if v + acc_dt <= allowed:
                a = acc
            elif v <= allowed:
                a = 0.0
            else:
                a = decel
            v = v + a * dt
            if not v > 0.0:  # max(0.0, v)
                v = 0.0
            s += v * dt
            t += dt
            limit -= 1
            if a == 0.0 and clear:  # cruising: the steps until the change comes within reach
                step = v * dt
                edge = changes[i] if i < n else math.inf
                while s < s_target and limit and edge - s > reach:
                    s += step
                    t += dt
                    limit -= 1
        return t


def speed_plan(path, p: DrivingParams) -> SpeedPlan:
    """The plan of (path, params), built once and kept in the path's memo under the
    parameters' identity (a parameter set lives as long as its scenario; a few per path)."""
    memo = path.memo
    hit = memo.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    if len(memo) >= 64:
        memo.clear()
    plan = SpeedPlan(path, p)
    memo[id(p)] = (p, plan)
    return plan

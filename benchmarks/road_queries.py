"""Micro-benchmark of the per-step path queries (pose, section, relate) against a bare call.

Prints the cost per call; the simulator's budget is about 1 us per ``pose`` (several calls per
car per step at ~10k steps/s). Not a test: timings depend on the machine.
"""

from __future__ import annotations

import timeit

from protocol.program import ProgramParser
from sim_server.roads.conflicts import clear_cache, relate
from sim_server.roads.maps import single_intersection


def _per_call_us(stmt: str, namespace: dict[str, object], number: int = 200_000) -> float:
    best = min(timeit.repeat(stmt, globals=namespace, number=number, repeat=5))
    return best / number * 1e6


def main(argv: list[str] | None = None) -> int:
    ProgramParser(prog="hybrid-bench road_queries", description=__doc__).parse_args(argv)
    world = single_intersection(40, 1)
    left = world.intersection_path("S", "left")
    straight = world.intersection_path("N", "straight")
    cases = [
        ("pose, one-segment path", "f(55.0)", straight.pose),
        ("pose, on the arc of a turn", "f(60.0)", left.pose),
        ("pose, on a line of a turn", "f(20.0)", left.pose),
        ("pose, beyond the end", "f(130.0)", left.pose),
        ("section", "f(60.0)", left.section),
        ("next_change", "f(20.0)", left.next_change),
    ]
    empty = _per_call_us("f(1.0)", {"f": lambda s: s})
    print(f"{'query':<30} us/call (a bare Python call costs {empty:.3f} us)")
    for label, stmt, fn in cases:
        print(f"{label:<30} {_per_call_us(stmt, {'f': fn}):.3f}")
    a, b = left, world.intersection_path("E", "straight")
    clear_cache()
    first = timeit.timeit(lambda: relate(a, b), number=1) * 1e6
    cached = _per_call_us("r(a, b)", {"r": relate, "a": a, "b": b})
    print(f"{'relate, first (computed)':<30} {first:.1f}")
    print(f"{'relate, cached':<30} {cached:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

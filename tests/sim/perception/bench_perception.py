"""Per-call timings of the perception hot paths (not a test; run it by hand).

    .venv/bin/python tests/sim/perception/bench_perception.py

Each line is the best of three runs, less the cost of calling an empty lambda, in microseconds.
"""

from __future__ import annotations

import math
import timeit
from collections.abc import Callable

from sim_server.perception import (
    CarView,
    Sector,
    context_features,
    detects,
    make_context,
    masked_fraction,
    redmean_distance,
    uniform,
)


def per_call_us(fn: Callable[[], object], n: int = 200_000) -> float:
    empty = min(timeit.repeat(lambda: None, number=n, repeat=3)) / n
    return 1e6 * (min(timeit.repeat(fn, number=n, repeat=3)) / n - empty)


def main() -> None:
    me = CarView(0.0, 0.0, 0.3, id=0)
    side = CarView(30.0, 25.0, 2.0, color=(200, 30, 30), id=1)  # 39 m, left, not lit
    ahead = CarView(15.0, 4.0, 0.0, color=(30, 80, 200), id=2)  # 15.5 m, in the beam
    away = CarView(80.0, 0.0, 0.0, id=3)  # beyond the sensing radius
    b = 0.3 + math.radians(30)
    straddle = CarView(10 * math.cos(b), 10 * math.sin(b), 0.0, id=4)  # on a mask edge
    contexts = {
        "none": make_context("none"),
        "night": make_context("night"),
        "fog": make_context("fog"),
        "color_blind": make_context("color_blind"),
        "distracted full": make_context({"kind": "distracted", "full": True}),
        "distracted [30,150]": make_context({"kind": "distracted", "masks": [[30, 150]]}),
    }
    rows: list[tuple[str, float]] = [
        ("CarView(...)", per_call_us(lambda: CarView(1.0, 2.0, 0.5, 4.5, 1.8, (1, 2, 3), 4))),
        ("redmean_distance", per_call_us(lambda: redmean_distance((200, 30, 30), (30, 80, 200)))),
    ]
    for name, ctx in contexts.items():
        for where, target in (("side", side), ("ahead", ahead), ("beyond radius", away)):
            fn = ctx.detection_probability
            rows.append(
                (
                    f"{name}.detection_probability, {where}",
                    per_call_us(lambda f=fn, t=target: f(me, t)),
                )
            )
    left = (Sector(30, 150),)
    rows += [
        (
            "masked_fraction, car inside a mask",
            per_call_us(lambda: masked_fraction(side, me, left)),
        ),
        ("masked_fraction, car outside", per_call_us(lambda: masked_fraction(ahead, me, left))),
        (
            "masked_fraction, on an edge (6x4 grid)",
            per_call_us(lambda: masked_fraction(straddle, me, left)),
        ),
        ("uniform", per_call_us(lambda: uniform(12345, 678, 1, 3))),
        ("detects(0.65, glance 5)", per_call_us(lambda: detects(0.65, 12345, 678, 1, 3, 5))),
        ("detects(1.0) (no draw)", per_call_us(lambda: detects(1.0, 12345, 678, 1, 3))),
    ]
    pair = (side, ahead)
    for name in ("none", "night", "color_blind", "distracted [30,150]"):
        ctx = contexts[name]
        rows.append(
            (
                f"detect 2 cars ({name}, glance 5)",
                per_call_us(
                    lambda c=ctx: [
                        detects(c.detection_probability(me, t), 7, 42, 0, t.id, 5) for t in pair
                    ]
                ),
            )
        )
    rows.append(
        (
            "context_features(night)",
            per_call_us(lambda: context_features(contexts["night"]), 20_000),
        )
    )
    width = max(len(r[0]) for r in rows)
    for label, us in rows:
        print(f"{label:<{width}}  {us:6.2f} us")


if __name__ == "__main__":
    main()

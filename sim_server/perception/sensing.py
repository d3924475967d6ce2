"""One driver's detections at one step: the context's probability, then the counter draw."""

from __future__ import annotations

from collections.abc import Iterable

from sim_server.perception.base import Context
from sim_server.perception.carview import CarView
from sim_server.perception.draws import detects


def perceive(
    ctx: Context,
    observer: CarView,
    targets: Iterable[CarView],
    seed: int,
    step: int,
    observer_id: int,
    glance_steps: int = 1,
) -> tuple[bool, ...]:
    """Which of `targets` the driver `observer_id`, driving `observer`, detects at `step`.

    The draws are keyed on (seed, step // glance_steps, observer_id, target.id), so the result
    depends neither on the order of `targets` nor on what was drawn before. Pass the observing
    car itself in `targets` only if you want it judged like any other car.
    """
    prob = ctx.detection_probability
    return tuple(
        detects(prob(observer, t), seed, step, observer_id, t.id, glance_steps) for t in targets
    )

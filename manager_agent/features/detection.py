"""Each driver's expected detection of each car, from the context features the wire carries.

Why the manager computes it itself: the observation carries each driver's context (kind and
severity numbers) and each car's pose and colour, but a small network must learn the paper's
perception equations from them (an exponential decay, a ±6° headlight cone, the redmean colour
distance) before it can tell which driver will miss the car that matters. (Measured, giving
them did not raise n_g: docs/manager.md.) The equations are the documented meaning of those
features (``protocol.perception``), so the product below is kind-agnostic: a context that
fills only some of them (a new kind's ``describe()``) gets the factors it filled.

p(driver, car) = [d <= R] · (1 if the car is in the headlight cone else exp(-d/τ))
                 · (1 - p_miss(redmean(colour, blind colour)))  · (1 - masked(quadrant of the car))

with d the distance of the car's centre, R the sensing radius, τ from ``decay_tau``, the cone
from ``headlight_range`` and ``headlight_half_angle``, p_miss from ``color_miss_p0`` and
``color_d0``, and the masked share of the quadrant (ahead, left, behind, right) the car is in.
For the built-in contexts it is the simulator's probability exactly, except ``distracted``
(the quadrant's masked share stands for the share of the car's area behind the masks) and a
car beyond the observation's distance scale (its clipped position is used). The tests hold it
to the simulator's own probabilities and detection frequencies.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from manager_agent.features.layout import Entry, Layout
from protocol.perception import (
    color_miss_probability,
    decay_length,
    exp_decay,
    in_headlights,
    redmean_distance,
)

_QUADRANTS = ("masked_front", "masked_left", "masked_rear", "masked_right")


def expected_detection(
    context: Mapping[str, float], ahead: float, left: float, color: Sequence[float]
) -> float:
    """The probability that a driver with ``context`` (the wire's severity numbers, in their
    units: metres, degrees, colour components, probabilities) detects a car at (``ahead``,
    ``left``) m in the team car's frame, of colour ``color`` (0-255 components)."""
    radius = context["sensing_radius"]
    d = math.hypot(ahead, left)
    if d > radius:
        return 0.0
    reach = context["headlight_range"] * radius
    half = context["headlight_half_angle"]
    if reach > 0.0 and half > 0.0 and in_headlights(ahead, left, reach, half):
        p = 1.0
    else:
        p = exp_decay(d, decay_length(context["decay_tau"], radius))
    p0 = context["color_miss_p0"]
    if p0 > 0.0:
        blind = (context["blind_r"], context["blind_g"], context["blind_b"])
        rgb = tuple(round(c) for c in color)
        p *= 1.0 - color_miss_probability(
            redmean_distance(rgb, tuple(round(c) for c in blind)), p0, context["color_d0"]
        )
    bearing = math.degrees(math.atan2(left, ahead)) % 360.0
    p *= 1.0 - context[_QUADRANTS[int(((bearing + 45.0) % 360.0) // 90.0)]]
    return max(0.0, min(1.0, p))


def _read(entries: Mapping[str, Entry], obs: Sequence[float]) -> dict[str, float]:
    return {f: e.read(obs) for f, e in entries.items()}


#: Seconds ahead at which ``forecast_features`` extrapolates the key car (one draw each).
HORIZON_S = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def forecast_names(layout: Layout) -> tuple[str, ...]:
    """The names of :func:`forecast_features`' entries, in order."""
    return tuple(f"key.forecast.{d}" for d in layout.drivers)


def forecast_features(layout: Layout, obs: Sequence[float]) -> list[float]:
    """For each driver, the chance of detecting the key car at least once over the next 3 s,
    its relative motion extrapolated at constant velocities in the team car's frame, one
    independent draw per half second (the glance lengths are not on the wire: a rough
    horizon, not the simulator's draws). No key car: 1 (nothing to miss)."""
    cars = [_read(c, obs) for c in layout.cars]
    key = _key_car(cars, _conflicting(cars, _none(layout)))
    if key is None:
        return [1.0] * len(layout.drivers)
    c = cars[key - 1]
    v_team = layout.team_speed.read(obs)
    vx = c["speed"] * c["rel_heading_cos"] - v_team
    vy = c["speed"] * c["rel_heading_sin"]
    rgb = (c["color_r"], c["color_g"], c["color_b"])
    out = []
    for d in layout.drivers:
        ctx = _read(layout.contexts[d], obs)
        miss = 1.0
        for t in HORIZON_S:
            miss *= 1.0 - expected_detection(ctx, c["rel_x"] + vx * t, c["rel_y"] + vy * t, rgb)
        out.append(1.0 - miss)
    return out


def _none(layout: Layout) -> float:
    """The interaction distance (m) that means "none": the wire's clip value 1, in metres."""
    return layout.cars[0]["distance"].scale * (1.0 - 1e-9) if layout.cars else math.inf


def _key_car(cars: Sequence[Mapping[str, float]], conflicting: list[int]) -> int | None:
    """Of the ``conflicting`` cars (present, their path crossing or sharing the team's), the
    one with the smallest interaction distance (its number k), or None."""
    return min(conflicting, key=lambda k: cars[k - 1]["distance"], default=None)


def _conflicting(cars: Sequence[Mapping[str, float]], none: float) -> list[int]:
    return [
        k
        for k, c in enumerate(cars, 1)
        if c["present"] > 0.5 and (c["crosses"] > 0.5 or c["shares"] > 0.5) and c["distance"] < none
    ]


def feature_names(layout: Layout) -> tuple[str, ...]:
    """The names of :func:`detection_features`' entries, in order."""
    ds, ks = layout.drivers, range(1, len(layout.cars) + 1)
    names = [f"expect.{d}.car{k}" for d in ds for k in ks]
    names += ["key.present", "key.eta_gap"]
    names += [f"key.expect.{d}" for d in ds]
    names += [f"conflict.min_expect.{d}" for d in ds]
    if layout.detects:
        names += [f"key.detects.{d}" for d in ds]
    return tuple(names)


def detection_features(layout: Layout, obs: Sequence[float]) -> list[float]:
    """Each driver's expected detection of each car; then for the *key* car (the present car
    whose path crosses or shares the team's with the smallest interaction distance): whether
    there is one, its time gap (team's minus car's time to the conflict point, in the obs's
    s/10 scale), each driver's expected detection of it, each driver's smallest expected
    detection over every conflicting car and, with the drivers' detections observed, whether
    each driver detects the key car now. Absent cars: probability 0; no key car: 1 (nothing to
    miss)."""
    contexts = {d: _read(layout.contexts[d], obs) for d in layout.drivers}
    cars = [_read(c, obs) for c in layout.cars]
    p = {
        (d, k): expected_detection(
            contexts[d], c["rel_x"], c["rel_y"], (c["color_r"], c["color_g"], c["color_b"])
        )
        if c["present"] > 0.5
        else 0.0
        for d in layout.drivers
        for k, c in enumerate(cars, 1)
    }
    out = [p[(d, k)] for d in layout.drivers for k in range(1, len(cars) + 1)]
    conflicting = _conflicting(cars, _none(layout))
    key = _key_car(cars, conflicting)
    if key is None:
        out += [0.0, 0.0] + [1.0] * (2 * len(layout.drivers))
    else:
        c = cars[key - 1]
        out += [1.0, (c["team_eta"] - c["car_eta"]) / 10.0]
        out += [p[(d, key)] for d in layout.drivers]
        out += [min(p[(d, k)] for k in conflicting) for d in layout.drivers]
    if layout.detects:
        out += [1.0 if key is None else layout.detects[(d, key)].read(obs) for d in layout.drivers]
    return out

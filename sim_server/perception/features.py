"""The manager's estimate of how a driver perceives: a fixed-length vector per context.

docs/design.md ("What the manager observes") lets the manager know each driver's condition (kind and severity), never its actual
detections. The manager's observation layout must not change when a researcher registers a
new kind, so the vector is fixed: a one-hot over the built-in kinds plus an "other" slot for
every kind registered later, then generic severity numbers that any context may fill through
`Context.describe()` (unfilled ones take their neutral value). All are scaled to about [0, 1].

Severity features (neutral value in brackets):
- sensing_radius: sensing radius / 100 m [always filled from the context].
- decay_tau: τ / (τ + sensing radius), the decay length on a bounded scale; 1 means no decay,
  0.5 means τ equals the sensing radius [1].
- headlight_range: lit range / sensing radius, at most 1 [0].
- headlight_half_angle: lit half-angle / 180° [0].
- masked_front, masked_left, masked_rear, masked_right: fraction of the area of the sensing
  disc hidden by masks in the 90° quadrant centred ahead / left / behind / right [0].
- blind_r, blind_g, blind_b: blindness colour / 255 [0].
- color_miss_p0: miss probability at exactly the blindness colour [0].
- color_d0: colour distance at which misses stop, / REDMEAN_MAX (≈ 765, black vs white) [0].
"""

from __future__ import annotations

from protocol.perception import SEVERITY_FEATURE_NAMES
from sim_server.perception.base import Context
from sim_server.perception.formulas import REDMEAN_MAX

#: Kinds with a one-hot slot of their own; every other kind shares "kind_other". Fixed: adding
#: to it changes the manager's observation layout and invalidates trained managers.
BUILTIN_KINDS: tuple[str, ...] = ("none", "night", "fog", "distracted", "color_blind")


CONTEXT_FEATURE_NAMES: tuple[str, ...] = (
    *(f"kind_{k}" for k in BUILTIN_KINDS),
    "kind_other",
    *SEVERITY_FEATURE_NAMES,
)

#: Metres that scale the sensing radius feature.
RADIUS_SCALE = 100.0

#: The unit of each context feature, as the hello's ``obs_units`` says it: the unit (or scale)
#: before the first ": ", what the number is after it (the docstring above, entry by entry).
CONTEXT_FEATURE_UNITS: dict[str, str] = {
    **{f"kind_{k}": f"bool: 1 when this driver's context kind is {k!r}" for k in BUILTIN_KINDS},
    "kind_other": "bool: 1 when this driver's context kind is none of the built-in ones",
    "sensing_radius": f"m/{RADIUS_SCALE:g}: the driver's sensing radius (nothing beyond it is seen)",
    "decay_tau": "1: tau/(tau + sensing radius), tau the detection decay length (1 = no decay)",
    "headlight_range": "1: lit range / sensing radius, at most 1 (0 = no headlights)",
    "headlight_half_angle": "deg/180: half-angle of the lit cone (0 = no headlights)",
    **{
        f"masked_{side}": f"fraction: of the sensing disc's 90 deg quadrant {where} hidden by masks"
        for side, where in (
            ("front", "ahead"),
            ("left", "to the left"),
            ("rear", "behind"),
            ("right", "to the right"),
        )
    },
    **{
        f"blind_{c}": f"1/255: {name} component of the colour the driver is blind to (0 if none)"
        for c, name in (("r", "red"), ("g", "green"), ("b", "blue"))
    },
    "color_miss_p0": "probability: of missing a car of exactly the blindness colour (0 if none)",
    "color_d0": f"1/{REDMEAN_MAX:.1f}: redmean colour distance from the blindness colour at "
    "which misses stop (REDMEAN_MAX, black vs white)",
}

NEUTRAL_SEVERITY: dict[str, float] = {name: 0.0 for name in SEVERITY_FEATURE_NAMES}
NEUTRAL_SEVERITY["decay_tau"] = 1.0

_ONE_HOT_INDEX = {k: i for i, k in enumerate(BUILTIN_KINDS)}
_OTHER_INDEX = len(BUILTIN_KINDS)


def context_features(ctx: Context) -> tuple[float, ...]:
    """The context as len(CONTEXT_FEATURE_NAMES) floats, in that order.

    Unknown keys from `describe()` are an error rather than dropped: a misspelt feature would
    otherwise leave the manager blind to a severity without anyone noticing.
    """
    one_hot = [0.0] * (len(BUILTIN_KINDS) + 1)
    one_hot[_ONE_HOT_INDEX.get(ctx.kind, _OTHER_INDEX)] = 1.0
    values = dict(NEUTRAL_SEVERITY)
    values["sensing_radius"] = ctx.sensing_radius / RADIUS_SCALE
    described = ctx.describe()
    unknown = sorted(set(described) - set(SEVERITY_FEATURE_NAMES))
    if unknown:
        raise ValueError(
            f"{ctx.kind}: describe() returned unknown feature(s) {', '.join(unknown)}; "
            f"known: {', '.join(SEVERITY_FEATURE_NAMES)}"
        )
    values.update(described)
    return (*one_hot, *(float(values[name]) for name in SEVERITY_FEATURE_NAMES))

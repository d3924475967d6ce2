'''Perception contexts: which other cars a driver detects, and the manager's view of that.

Each driver has a *context* (paper, Sec. "Perception and Contexts") that turns the pose of the
driver's car and of another car into a detection probability; a counter-based draw then decides
the detection, reproducibly, so that episodes replay and branch exactly::

    from sim_server.perception import CarView, detects, make_context

    ctx = make_context({"kind": "night", "x_tau": 20, "y_tau": 0.3})
    me = CarView(0.0, 0.0, 0.0, id=0)
    others = [CarView(25.0, 1.0, 3.14, color=(200, 30, 30), id=1)]
    seen = [detects(ctx.detection_probability(me, o), 7, 42, 0, o.id, 5) for o in others]

Built-in kinds (see `contexts`): none, night, fog, distracted, color_blind; every kind has a
`sensing_radius` (default 50 m) beyond which nothing is detected. `context_features(ctx)` is
the manager's fixed-length estimate of a context, named by `CONTEXT_FEATURE_NAMES`.

Adding a context
----------------
Write it in a module of your own and import that module before configs name the new kind::

    # my_project/rain.py
    import math
    from dataclasses import dataclass

    from sim_server.perception import CarView, Context, register_context, require_range

    @register_context("rain")
    @dataclass(frozen=True, kw_only=True)
    class RainContext(Context):
        """Rain on the windscreen: detection falls linearly to p_far at the sensing radius."""

        p_far: float = 0.6

        def __post_init__(self) -> None:
            super().__post_init__()  # checks sensing_radius
            self._store("p_far", require_range(self.kind, "p_far", self.p_far, 0.0, 1.0))

        def detection_probability(self, observer: CarView, target: CarView) -> float:
            d = math.hypot(target.x - observer.x, target.y - observer.y)
            if d > self.sensing_radius:
                return 0.0
            return 1.0 - (1.0 - self.p_far) * d / self.sensing_radius

        def describe(self) -> dict[str, float]:
            # Optional: map the severity onto the generic features the manager sees.
            return {"decay_tau": self.p_far}

    # then: make_context({"kind": "rain", "p_far": 0.4})

The new kind takes the manager's "kind_other" slot, so trained managers keep their input
layout. Keep `detection_probability` pure (no state, no randomness: the draw is done for you)
and cheap: it runs for every driver, car and step. Its arguments are `CarView`s, immutable
named tuples: read them by attribute (``target.x``, ``target.color``).
'''

from sim_server.perception.base import DEFAULT_SENSING_RADIUS, Context
from sim_server.perception.carview import CarView
from sim_server.perception.contexts import (
    ColorBlindContext,
    DecayContext,
    DistractedContext,
    FogContext,
    NightContext,
    NoneContext,
)
from sim_server.perception.draws import detects, stream_seed, uniform
from sim_server.perception.features import (
    BUILTIN_KINDS,
    CONTEXT_FEATURE_NAMES,
    SEVERITY_FEATURE_NAMES,
    context_features,
)
from sim_server.perception.formulas import (
    REDMEAN_MAX,
    color_miss_probability,
    exp_decay,
    redmean_distance,
    tau_from_severity,
)
from sim_server.perception.masks import (
    DEFAULT_GRID,
    FULL_SECTOR,
    Sector,
    fov_masked_fraction,
    masked_fraction,
    sector_from_spec,
)
from sim_server.perception.registry import (
    context_class,
    context_kinds,
    context_parameters,
    make_context,
    register_context,
)
from sim_server.perception.validation import (
    require_color,
    require_number,
    require_positive,
    require_range,
)

__all__ = [
    "BUILTIN_KINDS",
    "CONTEXT_FEATURE_NAMES",
    "DEFAULT_GRID",
    "DEFAULT_SENSING_RADIUS",
    "FULL_SECTOR",
    "REDMEAN_MAX",
    "SEVERITY_FEATURE_NAMES",
    "CarView",
    "ColorBlindContext",
    "Context",
    "DecayContext",
    "DistractedContext",
    "FogContext",
    "NightContext",
    "NoneContext",
    "Sector",
    "color_miss_probability",
    "context_class",
    "context_features",
    "context_kinds",
    "context_parameters",
    "detects",
    "exp_decay",
    "fov_masked_fraction",
    "make_context",
    "masked_fraction",
    "redmean_distance",
    "register_context",
    "require_color",
    "require_number",
    "require_positive",
    "require_range",
    "sector_from_spec",
    "stream_seed",
    "tau_from_severity",
    "uniform",
]

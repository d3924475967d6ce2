"""Features the manager computes on its own side from what the hello and events carry.

``features_for(kind, hello)`` (or ``make_features(kind, drivers, obs_names, obs_units)``)
gives a :class:`Features`: the network's input for an event's
``obs`` (the obs itself, then the computed entries) and its names. Kinds (the SAC setting
``features``):

* ``"none"``: the obs as it is (the paper's manager; the default);
* ``"detection"``: adds each driver's expected detection of each car and of the key
  conflicting car (``manager_agent.features.detection``, from the paper's perception equations
  in ``protocol.perception``), found by name from the hello, so it works for any team, context
  and map the wire describes;
* ``"forecast"``: ``"detection"``, then each driver's chance of detecting the key car over the
  next 3 s, its motion extrapolated (``detection.forecast_features``).

Never imports the simulator: everything comes from the hello's names and units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from manager_agent.features.detection import (
    detection_features,
    feature_names,
    forecast_features,
    forecast_names,
)
from manager_agent.features.layout import Layout
from protocol import Hello

FEATURE_KINDS = ("none", "detection", "forecast")

#: The largest Euclidean norm of a network's input. The wire's entries are scaled to about
#: [-1, 1] (their units), so a real input's norm is about 10 at most; a finite value far beyond
#: (1e300 is valid msgpack and a valid float64) would overflow float32 in the replay and turn a
#: shared learner's nets into NaN for every simulator it serves. Such an event is refused, so
#: it spoils only its own episode. (The norm, ``math.hypot``, is one C call on the hot path.)
INPUT_BOUND = 1e3


@dataclass(frozen=True)
class Features:
    """The network's input for an obs: the obs, then ``extra_names`` computed entries."""

    kind: str
    obs_names: tuple[str, ...]
    extra_names: tuple[str, ...]
    layout: Layout | None = None

    @property
    def obs_dim(self) -> int:
        return len(self.obs_names)

    @property
    def input_dim(self) -> int:
        return self.obs_dim + len(self.extra_names)

    def __call__(self, obs: Sequence[float]) -> tuple[float, ...]:
        """The input; a ValueError naming its largest entry (or a NaN) when its norm is
        beyond INPUT_BOUND."""
        x = tuple(obs)
        if self.layout is not None:
            extra = detection_features(self.layout, obs)
            if self.kind == "forecast":
                extra += forecast_features(self.layout, obs)
            x = (*x, *extra)
        if not math.hypot(*x) <= INPUT_BOUND:  # also NaN
            names = self.obs_names + self.extra_names
            i = max(range(len(x)), key=lambda j: math.inf if math.isnan(x[j]) else abs(x[j]))
            raise ValueError(
                f"input {names[i] if i < len(names) else i} = {x[i]!r}: the input's norm is "
                f"beyond {INPUT_BOUND:g} (the wire's entries are scaled to about [-1, 1])"
            )
        return x


def make_features(
    kind: str, drivers: Sequence[str], obs_names: Sequence[str], obs_units: Sequence[str]
) -> Features:
    """The features of ``kind`` for a hello's drivers and observation layout."""
    if kind not in FEATURE_KINDS:
        raise ValueError(f"unknown features {kind!r}; known: {', '.join(FEATURE_KINDS)}")
    if kind == "none":
        return Features(kind, tuple(obs_names), ())
    layout = Layout.from_hello(drivers, obs_names, obs_units)
    names = feature_names(layout)
    if kind == "forecast":
        names += forecast_names(layout)
    return Features(kind, tuple(obs_names), names, layout)


def features_for(kind: str, hello: Hello, input_dim: int | None = None) -> Features:
    """:func:`make_features` for a hello; with ``input_dim`` (a restored network's input),
    a one-line error when the features would give another length."""
    feats = make_features(kind, hello.drivers, hello.obs_names, hello.obs_units)
    if input_dim is not None and feats.input_dim != input_dim:
        raise ValueError(
            f"simulator {hello.sim_id}: features {kind!r} give {feats.input_dim} inputs; "
            f"this manager's network takes {input_dim}"
        )
    return feats


__all__ = ["FEATURE_KINDS", "Features", "features_for", "make_features"]

"""The paper's perception equations as small pure functions (Sec. "Perception and Contexts").

They live in ``protocol.perception``, because they are also the documented meaning of the
context features the wire carries (a manager computes a driver's expected detection from them
without importing the simulator); this module re-exports them for the simulator's contexts
and tests. Contexts inline the arithmetic in their hot path; these functions are the reference
the tests hold them to.
"""

from __future__ import annotations

from protocol.perception import (
    REDMEAN_MAX,
    color_miss_probability,
    decay_length,
    exp_decay,
    in_headlights,
    redmean_distance,
    tau_from_severity,
)

__all__ = [
    "REDMEAN_MAX",
    "color_miss_probability",
    "decay_length",
    "exp_decay",
    "in_headlights",
    "redmean_distance",
    "tau_from_severity",
]

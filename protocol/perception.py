"""The paper's perception equations (Sec. "Perception and Contexts") as small pure functions.

They are the documented meaning of the context features the wire carries (the hello's
``context.<driver>.*`` entries, README.md "The observation of sim_server"): the simulator's
contexts are held to them by its tests, and a manager that wants a driver's expected detection
of a car computes it from them without importing the simulator (``manager_agent.features``).
``sim_server.perception.formulas`` re-exports them: one definition per equation.
"""

from __future__ import annotations

import math

#: The severity numbers every context fills for the manager (or leaves at their neutral value),
#: on the wire as ``context.<driver>.<name>`` (their units: ``obs_units``); their meaning is the
#: equations below. Fixed: adding one changes the observation layout.
SEVERITY_FEATURE_NAMES: tuple[str, ...] = (
    "sensing_radius",
    "decay_tau",
    "headlight_range",
    "headlight_half_angle",
    "masked_front",
    "masked_left",
    "masked_rear",
    "masked_right",
    "blind_r",
    "blind_g",
    "blind_b",
    "color_miss_p0",
    "color_d0",
)

#: The unit of an entry that a simulator zeroes (``sim-server --no-context-estimate``, the
#: ablation without the manager's context estimate): its scale ``0`` before the ``: ``, so that
#: a manager that needs the entry (the detection features) or was trained on it can refuse it.
ZEROED_UNIT = "0: always 0 here (the simulator runs without the context estimate)"

#: Largest redmean distance between two 8-bit colours, black vs white: 255·sqrt(8 + 255/256)
#: ≈ 764.83. Used to scale colour distances to [0, 1] in the manager's features.
REDMEAN_MAX = 255.0 * math.sqrt(8.0 + 255.0 / 256.0)


def tau_from_severity(x_tau: float, y_tau: float) -> float:
    """Decay length τ = -x_τ / ln(y_τ) of the paper's Eq. (alpha).

    The paper states severity as a point on the decay curve rather than as τ, because "detected
    with probability y_τ at x_τ metres" is what one can reason about when choosing a severity.
    """
    if not (isinstance(x_tau, (int, float)) and x_tau > 0.0 and math.isfinite(x_tau)):
        raise ValueError(f"x_tau must be a finite distance > 0 m, got {x_tau!r}")
    if not (isinstance(y_tau, (int, float)) and 0.0 < y_tau < 1.0):
        raise ValueError(f"y_tau must be a probability strictly between 0 and 1, got {y_tau!r}")
    return -x_tau / math.log(y_tau)


def exp_decay(x: float, tau: float) -> float:
    """Detection probability f(x) = exp(-x/τ) at distance x of the paper's Eq. (exp_decay).

    τ = inf gives 1 everywhere (no decay), which is how a context without decay can share code;
    τ = 0 (a wire feature of 0, which a peer may send) is the limit: 1 at x = 0, else 0.
    """
    if tau <= 0.0:
        return 1.0 if x <= 0.0 else 0.0
    return math.exp(-x / tau)


def redmean_distance(c1: tuple[int, int, int], c2: tuple[int, int, int]) -> float:
    """Weighted Euclidean "redmean" colour distance of the paper's Eq. (color_distance).

    d = sqrt((2 + r̄/256)·ΔR² + 4·ΔG² + (2 + (255 - r̄)/256)·ΔB²), r̄ = (R1 + R2)/2.
    It approximates perceived difference far better than plain RGB distance at the cost of a
    few multiplications. Scale: 0 (same colour) to REDMEAN_MAX ≈ 765 (black vs white). Shades of
    one hue are below ~120 (red (200,30,30) vs crimson (220,20,60): 59, vs dark red
    (150,20,20): 86); colours one would call different are above ~135 (navy vs black 138,
    white vs silver 147, red vs blue 393).
    """
    r1, g1, b1 = c1
    r2, g2, b2 = c2
    rbar = 0.5 * (r1 + r2)
    dr = r1 - r2
    dg = g1 - g2
    db = b1 - b2
    return math.sqrt(
        (2.0 + rbar / 256.0) * dr * dr + 4.0 * dg * dg + (2.0 + (255.0 - rbar) / 256.0) * db * db
    )


def color_miss_probability(d: float, p0: float, d0: float) -> float:
    """Probability of missing a car at colour distance d from the blindness colour.

    p_miss(d) = p0 · max(0, 1 - d/d0). The paper fixes only p0 (the miss rate at exactly the
    blindness colour, 0.35 and 0.25 for its two severities); the linear fall-off to zero at d0
    is our choice, picked so that shades of the blindness colour are partly missed while
    colours one would call different (d >= d0) are never affected.
    """
    if d >= d0:
        return 0.0
    return p0 * (1.0 - d / d0)


def in_headlights(ahead: float, left: float, reach: float, half_angle_deg: float) -> bool:
    """Whether a car at (``ahead``, ``left``) m in the observer's frame is in its headlight
    cone: within ``reach`` m of the observer's centre and at most ``half_angle_deg`` off its
    heading (the night context's lit region, where detection is certain)."""
    d = math.hypot(ahead, left)
    if d > reach:
        return False
    return ahead >= d * math.cos(math.radians(half_angle_deg))


def decay_length(decay_feature: float, sensing_radius: float) -> float:
    """τ from the wire's ``decay_tau`` feature f = τ / (τ + R) (R the sensing radius): the
    inverse τ = f·R / (1 - f); f >= 1 (no decay) gives inf."""
    if decay_feature >= 1.0:
        return math.inf
    if decay_feature <= 0.0:
        return 0.0
    return decay_feature * sensing_radius / (1.0 - decay_feature)

"""Counter-based detection draws: a uniform that is a pure function of who looks at what, when.

Why a hash and not a random generator: docs/design.md ("Perception and its determinism") requires that the same (seed, step, observer
driver, observed car) give the same draw whichever driver is in control, so an episode can be
replayed, and branched at a delegation point, exactly. A generator's draws depend on how many
were taken before (which depends on who drove); a hash of the counters does not. It is also
cheaper: about 0.6 us in pure Python against ~12 us for a numpy Generator call.

The hash packs the four counters into two 64-bit words, (seed, step) and (observer, target),
mixes the second by multiplication with the golden-ratio constant, xors them with each other
and a fixed offset, and applies the murmur3 64-bit finaliser (fmix64), whose avalanche makes
neighbouring counters independent; the top 53 bits give a float in [0, 1).
tests/sim/perception/test_draws.py checks uniformity (chi-square, KS), correlation between
neighbouring counters, and determinism, and pins two values: changing the hash changes every
recorded episode.

Counter ranges: step, observer and target are taken modulo 2^32; a seed outside [0, 2^32) is
first folded to 32 bits by hashing (so distinct seeds outside that range may, rarely, share a
stream). `observer` is the id of the observing *driver* (human, AI, a background car's driver),
not of the car or of whoever is in control, and `target` is the observed car's id.
"""

from __future__ import annotations

_M64 = (1 << 64) - 1
_M32 = (1 << 32) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_F1 = 0xFF51AFD7ED558CCD
_F2 = 0xC4CEB9FE1A85EC53
_TO_UNIT = 2.0**-53
# fmix64 maps 0 to 0, and all-zero counters are common (seed 0, step 0, driver 0, car 0): the
# offset moves that fixed point to an arbitrary counter combination.
_OFFSET = 0x2545F4914F6CDD1D


def fmix64(h: int) -> int:
    """The murmur3 64-bit finaliser: a bijection on 64-bit integers with full avalanche."""
    h ^= h >> 33
    h = (h * _F1) & _M64
    h ^= h >> 33
    h = (h * _F2) & _M64
    h ^= h >> 33
    return h


def _fold_seed(seed: int) -> int:
    h = 0
    for shift in range(0, max(seed.bit_length(), 1) + 1, 64):
        h = fmix64(h ^ ((seed >> shift) & _M64) ^ _GOLDEN)
    h ^= 0x5851F42D4C957F2D if seed < 0 else 0
    return fmix64(h) & _M32


def stream_seed(seed: int, stream: int) -> int:
    """The draw seed of independent stream ``stream`` >= 1 of episode ``seed``.

    A branch of an episode uses it from its branch step on (``Episode.rekey_draws``): its future
    detection draws are fresh while the layout, and every draw before the branch, stay the
    episode's own. A 32-bit value, so ``uniform`` takes it at full speed; that it may equal
    another episode's own seed is harmless (draws are independent of the layout), and that it
    equals ``seed`` itself has probability 2^-32.
    """
    if stream < 1:
        raise ValueError(f"a draw stream is an integer >= 1, got {stream}")
    h = fmix64((seed & _M64) ^ _OFFSET) ^ (((stream & _M64) * _GOLDEN) & _M64)
    return fmix64(h) & _M32


def uniform(seed: int, step: int, observer: int, target: int) -> float:
    """The detection uniform in [0, 1) for one (seed, step, observer driver, target car)."""
    if seed < 0 or seed > _M32:
        seed = _fold_seed(seed)
    h = (
        ((seed << 32) | (step & _M32))
        ^ (((((observer & _M32) << 32) | (target & _M32)) * _GOLDEN) & _M64)
        ^ _OFFSET
    )
    h ^= h >> 33
    h = (h * _F1) & _M64
    h ^= h >> 33
    h = (h * _F2) & _M64
    h ^= h >> 33
    return (h >> 11) * _TO_UNIT


def detects(
    p: float, seed: int, step: int, observer: int, target: int, glance_steps: int = 1
) -> bool:
    """Whether a detection with probability p succeeds: uniform(...) < p.

    With glance_steps = k the uniform is drawn once per glance, for the steps k·n .. k·n + k - 1
    (the counter is step // k; glances start at step 0 for every pair). The *uniform* is held,
    not the outcome: while p stays about the same over the glance, so does the outcome, and a
    car that comes into the headlights (p -> 1) is seen at once. k = 1 is an independent draw
    per step, which makes a 65 % detection nearly harmless (five misses in a row: 0.5 %); the
    default used in experiments is part of the calibration. p >= 1 always and p <= 0 never
    detects, without drawing.
    """
    if p >= 1.0:
        return True
    if p <= 0.0:
        return False
    if glance_steps != 1:
        step //= glance_steps
    return uniform(seed, step, observer, target) < p

"""Which episode seeds are for what: the project's seed ranges, in one place.

An episode is fixed by its seed (and task, team, delegations), so a model that trained on a
seed has seen that exact episode: evaluating it there measures memory, not skill. The ranges
below keep the uses apart. They are ``[start, stop)`` ranges of simulator seeds:

======================  ====================  ===============================================
range                   seeds                 used by
======================  ====================  ===============================================
``TEST_SEEDS``          0 … 99 999            ``hybrid-suite``'s test seeds (the shipped
                                              suites use 0 … 249)
``TRAIN_SEEDS``         100 000 … 899 999     training: the suites' ``train_seed0`` and the
                                              Gymnasium env's default ``episode_seeds``
``CALIBRATION_SEEDS``   900 000 … 999 999     solo calibration and the per-task choice
``VALIDATION_SEEDS``    1 000 000 … 1 999 999 held-out evaluation during and after training
                                              (``train_inprocess``, ``train_sb3``, curves)
======================  ====================  ===============================================

Not to be confused with a manager's *training seed* (``--seed``; the 0, 1, 2 of a suite's
``seeds``): that seeds the manager's own random streams (its nets, its draws); the episodes it
trains on come from the training range above.

Test, calibration and validation seeds are *reserved*: the env refuses to train on them
unless told ``allow_reserved_seeds=True`` (an evaluation env that plays validation seeds on
purpose). Pure Python, no simulator: the remote env and any tool may import it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Final

TEST_SEEDS: Final = range(0, 100_000)
TRAIN_SEEDS: Final = range(100_000, 900_000)
CALIBRATION_SEEDS: Final = range(900_000, 1_000_000)
VALIDATION_SEEDS: Final = range(1_000_000, 2_000_000)

#: The ranges no training may touch, by the name an error message uses.
RESERVED: Final[Mapping[str, range]] = MappingProxyType(
    {"test": TEST_SEEDS, "calibration": CALIBRATION_SEEDS, "validation": VALIDATION_SEEDS}
)


def _first_common(seeds: Iterable[int], reserved: range) -> int | None:
    """The smallest seed of ``seeds`` inside ``reserved`` (None: disjoint). A range is
    intersected arithmetically, so a range of a billion seeds costs nothing."""
    if isinstance(seeds, range):
        if not seeds:
            return None
        if seeds.step < 0:
            seeds = seeds[::-1]
        lo = max(seeds.start, reserved.start)
        if lo >= min(seeds.stop, reserved.stop):
            return None
        first = seeds.start + -(-(lo - seeds.start) // seeds.step) * seeds.step
        return first if first < min(seeds.stop, reserved.stop) else None
    inside = [int(s) for s in seeds if int(s) in reserved]
    return min(inside) if inside else None


def reserved_overlap(seeds: Iterable[int]) -> tuple[str, int] | None:
    """(the reserved range's name, a seed of ``seeds`` in it), or None when disjoint."""
    for name, reserved in RESERVED.items():
        seed = _first_common(seeds, reserved)
        if seed is not None:
            return name, seed
    return None


def check_training_seeds(seeds: Iterable[int], allow_reserved: bool = False) -> None:
    """Raise ValueError when ``seeds`` touch a reserved range (unless ``allow_reserved``)."""
    if allow_reserved:
        return
    hit = reserved_overlap(seeds)
    if hit is not None:
        name, seed = hit
        span = RESERVED[name]
        raise ValueError(
            f"episode_seeds include seed {seed}, one of the {name} seeds "
            f"{span.start}..{span.stop - 1} that training must never see; train on "
            f"{TRAIN_SEEDS.start}..{TRAIN_SEEDS.stop - 1}, or pass allow_reserved_seeds=True "
            "for an env that evaluates on purpose"
        )


def validation_seeds(n: int, offset: int = 0) -> range:
    """``n`` consecutive validation seeds from ``offset`` into the range."""
    if n < 0 or offset < 0 or offset + n > len(VALIDATION_SEEDS):
        raise ValueError(f"{n} validation seeds from offset {offset} do not fit the range")
    start = VALIDATION_SEEDS.start + offset
    return range(start, start + n)

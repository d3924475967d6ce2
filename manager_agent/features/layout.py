"""Where each entry the features need sits in an event's ``obs``, read from the hello.

Why from the hello's names and units, never from positions or constants of the simulator: a
manager knows only the wire (protocol/README.md, "The observation of sim_server"), and the
features must work for any team, context and map. Entries are found by name (``car{k}.rel_x``,
``context.{driver}.decay_tau``, ``detects.{driver}.car{k}``) and their scales read from the
unit strings (the number after the last ``/`` of the part before ``: ``, e.g. ``m/50`` -> 50,
``1/764.8`` -> 764.8, ``deg/180`` -> 180). A hello without an entry the features need is a
one-line error naming it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from protocol.messages import unit_head
from protocol.perception import SEVERITY_FEATURE_NAMES, ZEROED_UNIT

#: What each car needs (the simulator's ``car{k}.*`` entries).
CAR_FIELDS = (
    "present",
    "rel_x",
    "rel_y",
    "rel_heading_cos",
    "rel_heading_sin",
    "speed",
    "color_r",
    "color_g",
    "color_b",
    "crosses",
    "shares",
    "distance",
    "team_eta",
    "car_eta",
)
#: What each driver's context estimate needs (``context.{driver}.*``): every severity number.
CONTEXT_FIELDS = SEVERITY_FEATURE_NAMES
_CAR = re.compile(r"car(\d+)\.(\w+)")
_SCALE = re.compile(r"/\s*([0-9]+(?:\.[0-9]*)?)\s*$")


@dataclass(frozen=True)
class Entry:
    """One obs entry: its index and the factor that turns it back into its unit."""

    index: int
    scale: float = 1.0

    def read(self, obs: Sequence[float]) -> float:
        return obs[self.index] * self.scale


def unit_scale(unit: str) -> float:
    """The scale of a unit string: ``m/50: ...`` -> 50.0, ``bool: ...`` -> 1.0."""
    m = _SCALE.search(unit_head(unit))
    return float(m.group(1)) if m else 1.0


@dataclass(frozen=True)
class Layout:
    """The entries of the drivers, the cars and (if observed) the drivers' detections."""

    drivers: tuple[str, ...]
    cars: tuple[dict[str, Entry], ...]  # car k at position k - 1
    contexts: dict[str, dict[str, Entry]]  # by driver
    detects: dict[tuple[str, int], Entry]  # (driver, k), empty without observe_detections
    team_speed: Entry  # the team car's speed (m/s)

    @classmethod
    def from_hello(
        cls, drivers: Sequence[str], names: Sequence[str], units: Sequence[str]
    ) -> Layout:
        where = {
            n: Entry(i, unit_scale(u)) for i, (n, u) in enumerate(zip(names, units, strict=True))
        }
        ks = sorted({int(m.group(1)) for n in names if (m := _CAR.fullmatch(n))})
        if ks != list(range(1, len(ks) + 1)):  # the features number cars by position
            raise ValueError(
                f"detection features need cars numbered 1..{len(ks)}; the hello has {ks}"
            )

        def need(name: str) -> Entry:
            if name not in where:
                raise ValueError(f"detection features need obs entry {name!r}; the hello has none")
            return where[name]

        cars = tuple({f: need(f"car{k}.{f}") for f in CAR_FIELDS} for k in ks)
        contexts = {d: {f: need(f"context.{d}.{f}") for f in CONTEXT_FIELDS} for d in drivers}
        zeroed = [
            f"context.{d}"
            for d in drivers
            if unit_head(units[contexts[d]["sensing_radius"].index]) == unit_head(ZEROED_UNIT)
        ]
        if zeroed:
            raise ValueError(
                f"detection features need the drivers' context estimate; the hello says "
                f"{zeroed[0]}.* is zeroed (the simulator runs without it: --no-context-estimate)"
            )
        detects = {}
        if any(n.startswith("detects.") for n in names):  # every driver and car, or none
            detects = {(d, k): need(f"detects.{d}.car{k}") for d in drivers for k in ks}
        return cls(tuple(drivers), cars, contexts, detects, need("team.speed"))

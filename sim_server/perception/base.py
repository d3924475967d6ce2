"""The base class of perception contexts: what every context shares and must provide."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

from sim_server.perception.carview import CarView
from sim_server.perception.masks import Sector
from sim_server.perception.validation import require_positive

#: Metres; the paper's drivers see no car beyond this, whatever their context.
DEFAULT_SENSING_RADIUS = 50.0


@dataclass(frozen=True, kw_only=True)
class Context:
    """A perception context: how likely a driver is to detect each other car.

    Subclass contract (see the package docstring for a worked example):
    - decorate with `@register_context("kind")` (outermost) and
      `@dataclass(frozen=True, kw_only=True)`; frozen because a context is shared by episodes
      and branches and must not change under them; keyword-only so that a subclass may add
      parameters without defaults after the inherited `sensing_radius`;
    - its fields are its parameters: `make_context` accepts exactly the init fields, so derived
      values (precomputed τ, cosines) are `field(init=False, repr=False, compare=False)` set
      with `self._store(name, value)` in `__post_init__`, which must call
      `super().__post_init__()` first;
    - implement `detection_probability`: pure, fast (it runs for every driver, car and step),
      0 beyond `sensing_radius`;
    - optionally implement `describe` so the manager's features say how severe it is.
    """

    kind: ClassVar[str] = ""

    sensing_radius: float = DEFAULT_SENSING_RADIUS
    _r2: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        where = self.kind or type(self).__name__
        self._store(
            "sensing_radius", require_positive(where, "sensing_radius", self.sensing_radius)
        )
        self._store("_r2", self.sensing_radius * self.sensing_radius)

    def _store(self, name: str, value: Any) -> None:
        """Set an attribute of this frozen instance; only for `__post_init__`."""
        object.__setattr__(self, name, value)

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        """Probability in [0, 1] that the driver of `observer` detects `target` at this step."""
        raise NotImplementedError(f"{type(self).__name__} must implement detection_probability")

    def in_range(self, observer: CarView, target: CarView) -> bool:
        """Whether the target's centre is within the sensing radius (inclusive)."""
        dx = target.x - observer.x
        dy = target.y - observer.y
        return dx * dx + dy * dy <= self._r2

    def describe(self) -> dict[str, float]:
        """Severity numbers for the manager, keyed by names in `SEVERITY_FEATURE_NAMES`.

        Keys left out take their neutral value (no decay, no headlights, nothing masked, no
        colour blindness), so a new context need only fill in what applies to it, or nothing.
        """
        return {}

    def to_spec(self) -> dict[str, Any]:
        """Plain-data config that `make_context` turns back into an equal context (for logs)."""
        spec: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):
            if f.init:
                spec[f.name] = _plain(getattr(self, f.name))
        return spec


def _plain(value: Any) -> Any:
    """Config-file form of a parameter value: tuples become lists, Sectors dicts."""
    if isinstance(value, Sector):
        return value.to_spec()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value

"""What a driver's perception may know of another car at one step.

A `CarView` is a snapshot, not the simulator's `Car`: perception must not reach into paths,
speeds or Box2D bodies, so that a context can be evaluated (and tested) from poses alone and the
same code serves the drivers and the manager's error-free view.
"""

from __future__ import annotations

from typing import NamedTuple

#: Car body of the paper's scenario, metres; the same numbers as `DrivingParams`.
CAR_LENGTH = 4.5
CAR_WIDTH = 1.8
#: A neutral grey, for views built where the colour is irrelevant (e.g. geometry tests).
DEFAULT_COLOR = (128, 128, 128)


class CarView(NamedTuple):
    """Pose, body and colour of a car, in world coordinates.

    x, y: centre of the car body, metres (x east, y north). heading: radians counter-clockwise
    from +x. length runs along the heading, width across it. color: (r, g, b) integers 0-255.
    id: the vehicle number; the detection draws are keyed on it, so it must be stable for the
    whole episode (and across replays and branches).

    Immutable, read by attribute. A named tuple rather than a frozen dataclass: the simulator
    builds one for every car that moved at every step, and a tuple builds about ten times
    faster (the episode builds it from the pose tuple and the car's fixed fields, without a
    call). Being a tuple, it also unpacks and indexes in field order; perception code should
    read it by name. Not validated on construction, for the same reason.
    """

    x: float
    y: float
    heading: float
    length: float = CAR_LENGTH
    width: float = CAR_WIDTH
    color: tuple[int, int, int] = DEFAULT_COLOR
    id: int = 0

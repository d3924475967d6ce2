"""The road network: cells, maps built from them, the paths cars follow, and where paths meet.

Coordinates: x east, y north (metres); headings in radians counter-clockwise from east.
Right-hand traffic: a northbound lane is on the east side of its road.

Typical use::

    from sim_server.roads import single_intersection, conflict_points

    world = single_intersection()               # 40 m cells, one straight cell per arm
    team = world.intersection_path("S", "left")  # from the south arm, turning west
    other = world.intersection_path("N", "straight")
    x, y, heading = team.pose(30.0)
    conflict_points(team, other)                 # [Conflict(s_a, s_b, "cross", None)]

Where to add things: a new cell type in :mod:`.cells`; a new ready-made map in :mod:`.maps`
(``@register_map`` makes a scenario able to use it); a new segment type in :mod:`.geometry`
(plus its intersection routines in :mod:`.conflicts`).
"""

from .cells import (
    Cell,
    CellIndex,
    Edge,
    FourWayCell,
    JunctionCell,
    LanePiece,
    Maneuver,
    Polygon,
    StraightCell,
    TCell,
)
from .conflicts import (
    Conflict,
    ConflictKind,
    Overlap,
    Relation,
    clear_cache,
    conflict_points,
    relate,
)
from .geometry import Arc, Line, Pose, Section, Segment, wrap_angle
from .maps import (
    JunctionMap,
    build_map,
    grid,
    grid_junction,
    map_names,
    register_map,
    single_intersection,
    t_junction,
)
from .network import Port, RoadMap
from .route import Route, Span

__all__ = [
    "Arc",
    "Cell",
    "CellIndex",
    "Conflict",
    "ConflictKind",
    "Edge",
    "FourWayCell",
    "JunctionCell",
    "JunctionMap",
    "LanePiece",
    "Line",
    "Maneuver",
    "Overlap",
    "Polygon",
    "Port",
    "Pose",
    "Relation",
    "RoadMap",
    "Route",
    "Section",
    "Segment",
    "Span",
    "StraightCell",
    "TCell",
    "build_map",
    "clear_cache",
    "conflict_points",
    "grid",
    "grid_junction",
    "map_names",
    "register_map",
    "relate",
    "single_intersection",
    "t_junction",
    "wrap_angle",
]

"""A researcher's own map in a file of its own: registered on import, named in a scenario file."""

from __future__ import annotations

from sim_server.roads import JunctionMap, register_map, t_junction


@register_map("test_long_t")
def long_t(cell_size: float = 40.0, arm_cells: int = 1, *, stem: str = "S") -> JunctionMap:
    """A T-junction whose wall faces away from ``stem``, with one more straight cell per arm."""
    closed = {"S": "N", "N": "S", "E": "W", "W": "E"}[stem]
    return t_junction(cell_size, arm_cells + 1, closed=closed)

"""A scenario file: the keys of :class:`ScenarioConfig` (TOML, a mapping, or a built-in name),
checked with one-line errors, and ``plugins``, the modules that register maps of your own.
:class:`~sim_server.episodes.scenario.Scenario` builds the episodes from it."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path as FilePath
from typing import Any

from sim_server.config import import_plugins, is_int, is_number, read_toml
from sim_server.scenarios import builtin_scenario_files


@dataclass(frozen=True)
class ScenarioConfig:
    """Defaults documented in docs/simulator.md. Ranges are uniform draws per episode."""

    plugins: tuple[str, ...] = ()  # modules imported first (maps of your own register there)
    map: str = "four_way"  # a registered junction map (sim_server.roads.maps)
    map_options: Mapping[str, Any] = field(default_factory=dict)  # e.g. {closed = "N"}
    cell_size: float = 40.0
    arm_cells: int = 1
    team_arm: str = "S"
    n_background: int = 2
    team_start: tuple[float, float] = (0.0, 10.0)  # m along the team's path
    team_speed: tuple[float, float] = (6.0, 9.5)  # m/s at the start
    background_speed: tuple[float, float] = (6.0, 9.5)
    arrival_offset: tuple[float, float] = (-2.0, 2.0)  # s: a background car's arrival at its
    # conflict point with the team, relative to the team's free-flow arrival there
    goal_before_end: float = 5.0  # m: the goal lies this far before the end of the team's path
    time_limit_factor: float = 2.0  # x the team's free-flow time from start to goal
    color_jitter: int = 12  # per channel, for cars given a highlighted colour
    highlighted_cars: int = 2  # background cars painted each highlighted (blindness) colour

    def __post_init__(self) -> None:
        """Check every field by the kind of its default, so that a bad scenario file is one
        clear error here rather than a TypeError deep in a layout draw."""
        for f in fields(self):
            value = getattr(self, f.name)
            default = ScenarioConfig.__dataclass_fields__[f.name].default
            problem = _field_problem(f.name, value, default)
            if problem:
                raise ValueError(f"{f.name} {problem}, got {value!r}")
            if isinstance(value, list):  # a range or plugins given as a list: keep it frozen
                object.__setattr__(self, f.name, tuple(value))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ScenarioConfig:
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown scenario parameter(s) {unknown}; known: {sorted(known)}")
        return cls(**values)

    def to_mapping(self) -> dict[str, Any]:
        """Plain JSON data (lists, not tuples), so it compares equal to the same scenario read
        back from a results file; ``from_mapping`` reads it back."""
        return json.loads(json.dumps({**asdict(self), "map_options": dict(self.map_options)}))


def _field_problem(name: str, value: object, default: object) -> str | None:
    """What is wrong with ``value`` for a field whose default is ``default`` (None: nothing)."""
    if name == "plugins":
        ok = isinstance(value, tuple | list) and all(isinstance(m, str) for m in value)
        return None if ok else "must be a list of module names"
    if name == "map_options":
        return None if isinstance(value, Mapping) else "must be a table of the map's parameters"
    if name == "time_limit_factor":
        return None if is_number(value) and value > 0 else "must be a number > 0"
    if isinstance(default, str):
        return None if isinstance(value, str) and value else "must be a non-empty string"
    if isinstance(default, bool):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(default, int):
        return None if is_int(value) else "must be an integer >= 0"
    if isinstance(default, float):
        return None if is_number(value) and value >= 0 else "must be a number >= 0"
    if isinstance(default, tuple):  # a range [lo, hi]
        ok = (
            isinstance(value, tuple | list)
            and len(value) == 2
            and all(is_number(x) for x in value)
            and value[0] <= value[1]
        )
        return None if ok else "must be a range [lo, hi] of two numbers, lo <= hi"
    return None


def load_scenario(source: str | FilePath | Mapping[str, Any] | None) -> ScenarioConfig:
    """A scenario by built-in name (``sim_server/scenarios``), from a TOML file's path, from a
    mapping of its keys, or the default (None).

    ``plugins = ["my_project.maps"]`` in either is imported here, so a map it registers can be
    named. Every error is a one-line ValueError naming the file."""
    if source is None:
        return ScenarioConfig()
    where = "scenario"
    if isinstance(source, Mapping):
        values = dict(source)
    else:
        builtin = builtin_scenario_files()
        if str(source) in builtin:
            source = builtin[str(source)]
        elif not str(source).endswith(".toml") and not FilePath(source).exists():
            raise ValueError(
                f"unknown scenario {source!r}; built-in scenarios: {sorted(builtin)} "
                "(or pass a .toml path)"
            )
        where = f"scenario file {source}"
        values = read_toml(source, "scenario file")
    try:
        config = ScenarioConfig.from_mapping(values)
        import_plugins(config.plugins)
        return config
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


__all__ = ["ScenarioConfig", "load_scenario"]

"""Teams: the candidate drivers of the team car, described in TOML by registered names.

A team file names each driver's policy and perception context::

    name = "night+error-free"
    [drivers.human]
    context = { kind = "night", x_tau = 15.0, y_tau = 0.2 }
    glance_steps = 5
    [drivers.ai]
    context = { kind = "none" }

Drivers keep the order of the file (the manager's action i is the i-th driver). The built-in
teams are the ``*.toml`` files beside this module; ``load_team`` also takes a path to a file
of your own, and ``register_team`` a spec built in code. Contexts and policies of your own are
registered by importing their module: name it in ``plugins = ["my_project.rain"]`` at the top
of the team file, and every program that loads the team imports it first.

Car colours belong to the scenario: by default it paints ``highlighted_cars`` background cars
in each colour-blind driver's blindness colour (or the context would do nothing). A team may
set ``highlighted_cars = N`` at its top level to paint N instead, or 0 to leave the colours
alone; ``Team.highlighted_cars`` is then N, else None (the scenario's choice).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim_server.config import import_plugins, is_int, read_toml
from sim_server.drivers import Driver, make_policy
from sim_server.perception import make_context

_HERE = Path(__file__).parent
_REGISTERED: dict[str, dict[str, Any]] = {}
_TEAM_KEYS = {"name", "plugins", "drivers", "highlighted_cars"}
_DRIVER_KEYS = {"policy", "context", "glance_steps", "policy_params"}


@dataclass(frozen=True)
class Team:
    name: str
    drivers: tuple[Driver, ...]
    spec: dict[str, Any]  # the config it was built from, for provenance
    highlighted_cars: int | None = None  # cars painted per blindness colour; None: the scenario's

    @property
    def driver_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.drivers)

    def index(self, driver_name: str) -> int:
        try:
            return self.driver_names.index(driver_name)
        except ValueError:
            raise ValueError(
                f"team {self.name!r} has no driver {driver_name!r}; drivers: {list(self.driver_names)}"
            ) from None


def build_team(spec: dict[str, Any], default_glance: int = 1) -> Team:
    """Build a team from a parsed config; every error names the driver and the key."""
    name = spec.get("name")
    if not isinstance(name, str) or not name:
        raise ValueError("team config: 'name' (a non-empty string) is required")
    unknown = sorted(set(spec) - _TEAM_KEYS)
    if unknown:  # a misspelt key must not be ignored in silence
        raise ValueError(f"team {name!r}: unknown key(s) {unknown}; known: {sorted(_TEAM_KEYS)}")
    try:
        import_plugins(spec.get("plugins", []))
    except ValueError as exc:
        raise ValueError(f"team {name!r}: {exc}") from None
    drivers_spec = spec.get("drivers")
    if not isinstance(drivers_spec, dict) or not drivers_spec:
        raise ValueError(f"team {name!r}: a [drivers.<name>] table per driver is required")
    drivers = []
    for uid, (dname, dspec) in enumerate(drivers_spec.items()):
        if not isinstance(dspec, dict):
            raise ValueError(f"team {name!r}: driver {dname!r} must be a table")
        unknown = sorted(set(dspec) - _DRIVER_KEYS)
        if unknown:
            raise ValueError(
                f"team {name!r}, driver {dname!r}: unknown key(s) {unknown}; known: {sorted(_DRIVER_KEYS)}"
            )
        where = f"team {name!r}, driver {dname!r}"
        context_spec = dspec.get("context", {"kind": "none"})
        policy_params = dspec.get("policy_params", {})
        for key, value in (("context", context_spec), ("policy_params", policy_params)):
            if not isinstance(value, dict):
                raise ValueError(f"{where}: {key} must be a table, got {value!r}")
        try:
            context = make_context(dict(context_spec))
            policy = make_policy(dspec.get("policy", "rule_based"), **policy_params)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        glance = dspec.get("glance_steps", default_glance)
        if not is_int(glance, 1):
            raise ValueError(f"{where}: glance_steps must be an integer >= 1, got {glance!r}")
        drivers.append(Driver(dname, uid, context, policy, glance))
    highlighted = spec.get("highlighted_cars")
    if highlighted is not None and not is_int(highlighted):
        raise ValueError(
            f"team {name!r}: highlighted_cars must be an integer >= 0, got {highlighted!r}"
        )
    return Team(name, tuple(drivers), spec, highlighted)


def register_team(spec: dict[str, Any]) -> None:
    build_team(spec)  # fail now, not at first use
    _REGISTERED[spec["name"]] = spec


def builtin_team_files() -> dict[str, Path]:
    return {p.stem: p for p in sorted(_HERE.glob("*.toml"))}


def team_names() -> list[str]:
    return sorted(set(builtin_team_files()) | set(_REGISTERED))


def read_team_file(path: str | Path) -> dict[str, Any]:
    spec = read_toml(path, "team file")
    spec.setdefault("name", Path(path).stem)
    return spec


def load_team(name_or_path: str, default_glance: int = 1) -> Team:
    """A registered or built-in team by name, or a team file by path."""
    if name_or_path in _REGISTERED:
        return build_team(_REGISTERED[name_or_path], default_glance)
    files = builtin_team_files()
    if name_or_path in files:
        return build_team(read_team_file(files[name_or_path]), default_glance)
    if name_or_path.endswith(".toml") or Path(name_or_path).is_file():
        return build_team(read_team_file(name_or_path), default_glance)
    raise ValueError(
        f"unknown team {name_or_path!r}; built-in teams: {team_names()} (or pass a .toml path)"
    )

"""Finding a manager by name: built-ins, registered names, import paths and entry points.

load_manager("random", seed=3)
load_manager("always-ai")
load_manager("my_pkg.my_module:MyManager", seed=3)   # any importable class
load_manager("mine")   # an entry point in group "hybrid_delegation.managers"
"""

from __future__ import annotations

import importlib
import inspect
import tomllib
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from manager_agent.managers.base import Manager
from manager_agent.managers.builtin import AlwaysManager, EventRandomManager, RandomManager

ENTRY_POINT_GROUP = "hybrid_delegation.managers"
ALWAYS = "always-"
IMPORT_PATH = "package.module:Class"
_REGISTRY: dict[str, Callable[..., Manager]] = {
    "random": RandomManager,
    "event-random": EventRandomManager,
}


def manager_names(drivers: Sequence[str] | None = None) -> list[str]:
    """The names a manager can be loaded by (``--manager``): the registered ones,
    ``always-<driver>`` (one per driver when the team's ``drivers`` are known), ``sac``, the
    entry points of group ``hybrid_delegation.managers`` (other packages add theirs), and any
    import path. The one list: ``--list-managers`` and every "unknown manager" error read it."""
    always = [f"{ALWAYS}{d}" for d in drivers] if drivers is not None else [f"{ALWAYS}<driver>"]
    found = sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})
    return [*sorted(_REGISTRY), *always, "sac", *found, IMPORT_PATH]


def register_manager(name: str, factory: Callable[..., Manager]) -> None:
    _REGISTRY[name] = factory


def _construct(factory: Callable[..., Manager], what: str, **kwargs: Any) -> Manager:
    """Build the manager with ``kwargs`` (its config file's keys, and ``seed``, which a
    manager that takes none simply does not get). A key it does not take is an error: a
    misspelt setting must not be ignored in silence."""
    try:
        params = dict(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        params = None  # no signature to check against: pass everything
    if params is not None and not any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()
    ):
        if "seed" not in params:
            kwargs.pop("seed", None)
        unknown = sorted(set(kwargs) - set(params))
        if unknown:
            raise ValueError(
                f"manager {what!r} takes no setting(s) {unknown}; it takes: {sorted(params)}"
            )
    try:
        manager = factory(**kwargs)
    except TypeError as exc:
        raise ValueError(f"manager {what!r}: {exc}") from None
    if not isinstance(manager, Manager) and not callable(getattr(manager, "decide", None)):
        raise ValueError(f"manager {what!r} built {type(manager).__name__}, which has no decide()")
    return manager


def manager_kwargs(seed: int, config: str | Path | None) -> dict[str, Any]:
    """What ``--seed`` and ``--manager-config`` give a manager: the seed, then the TOML file's
    keys (a relative path in it is read from the current directory). A missing or invalid
    file raises OSError or tomllib.TOMLDecodeError, for the program to report."""
    kwargs: dict[str, Any] = {"seed": seed}
    if config:
        with open(config, "rb") as f:
            kwargs.update(tomllib.load(f))
    return kwargs


def load_manager(spec: str, **kwargs: Any) -> Manager:
    """Build the manager ``spec`` names; errors are one line and list what exists."""
    if spec.startswith(ALWAYS):
        return AlwaysManager(spec[len(ALWAYS) :])
    if spec == "sac":
        try:  # torch only when asked for: the 'manager' extra
            from manager_agent.policies.sac_manager import SACManager
        except ImportError as exc:
            raise ValueError(
                f"manager 'sac' needs torch ({exc}): pip install 'hybrid-delegation[manager]'"
            ) from None
        return _construct(SACManager, spec, **kwargs)
    if spec in _REGISTRY:
        return _construct(_REGISTRY[spec], spec, **kwargs)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"manager {spec!r}: cannot import {module_name!r}: {exc}") from None
        factory = getattr(module, attr, None)
        if factory is None:
            raise ValueError(f"manager {spec!r}: module {module_name!r} has no {attr!r}")
        return _construct(factory, spec, **kwargs)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == spec:
            return _construct(ep.load(), spec, **kwargs)
    raise ValueError(f"unknown manager {spec!r}; known: {manager_names()}")

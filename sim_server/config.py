"""What team, scenario and suite files share: reading TOML with one-line errors, the type
checks of their values, and importing the plugin modules a file names (``plugins =
["my_project.rain"]``), where a researcher's own contexts, policies and maps register (under
the one rule of :func:`register_named`)."""

from __future__ import annotations

import importlib
import math
import tomllib
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def is_int(x: object, lo: int = 0) -> bool:
    """An integer (not a bool) >= ``lo``: what a count in a config file must be."""
    return isinstance(x, int) and not isinstance(x, bool) and x >= lo


def is_number(x: object) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The parsed file; a missing or invalid one is a ValueError naming ``what`` and the path."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as exc:
        raise ValueError(f"{what} {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what} {path}: not valid TOML: {exc}") from None


def import_plugins(plugins: object) -> None:
    """Import every module named in ``plugins`` (a list of module names)."""
    if not isinstance(plugins, tuple | list) or not all(isinstance(m, str) for m in plugins):
        raise ValueError("'plugins' must be a list of module names")
    for module in plugins:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"cannot import plugin {module!r}: {exc}") from None


def register_named(table: dict[str, T], name: str, entry: T, what: str) -> T:
    """Put ``entry`` (a class or a function) in a registry of plugins under ``name``: the one
    rule of every registry (maps, perception contexts, driver policies). A second, different
    entry under a taken name is an error (two experiments would mean different things by one
    config); the same one again (its module reloaded, in a notebook) replaces it."""
    old = table.get(name)
    if old is not None and _origin(old) != _origin(entry):
        raise ValueError(f"{what} {name!r} is already registered by {'.'.join(_origin(old))}")
    table[name] = entry
    return entry


def _origin(entry: object) -> tuple[str, str]:
    return (getattr(entry, "__module__", "?"), getattr(entry, "__qualname__", repr(entry)))

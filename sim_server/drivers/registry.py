"""Driver policies by name, so team configs can name them and researchers can add their own."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sim_server.config import register_named

_POLICIES: dict[str, Callable[..., Any]] = {}


def register_policy(name: str) -> Callable[[type], type]:
    """Class decorator: `@register_policy("cautious")` makes `policy = "cautious"` usable in a
    team config. The class is built with the config table's remaining keys as keyword args."""

    def deco(cls: type) -> type:
        return register_named(_POLICIES, name, cls, "driver policy")

    return deco


def policy_names() -> list[str]:
    return sorted(_POLICIES)


def make_policy(name: str, **params: Any) -> Any:
    if name not in _POLICIES:
        raise ValueError(f"unknown driver policy {name!r}; known: {policy_names()}")
    try:
        return _POLICIES[name](**params)
    except TypeError as exc:
        raise ValueError(f"driver policy {name!r}: bad parameters {params}: {exc}") from None

"""Context kinds by name, so that experiments choose a driver's context in a config file.

Built-in kinds register themselves when `sim_server.perception` is imported; a researcher's kind
registers when the module defining it is imported, which must happen before `make_context` sees
its name.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from sim_server.config import register_named
from sim_server.perception.base import Context

C = TypeVar("C", bound=type[Context])

_REGISTRY: dict[str, type[Context]] = {}


def _normalise(kind: str) -> str:
    # "color-blind" (the spec's spelling) and "color_blind" (an identifier) are one kind.
    return kind.strip().lower().replace("-", "_")


def register_context(name: str) -> Callable[[C], C]:
    """Class decorator: make a `Context` subclass available to `make_context` as `name`.

    Registering a second, different class under a taken name is an error (two experiments would
    silently mean different things by one config); re-registering the same class (a module
    reloaded in a notebook) replaces it.
    """
    kind = _normalise(name)
    if not kind.isidentifier():
        raise ValueError(f"context kind must be an identifier-like name, got {name!r}")

    def decorate(cls: C) -> C:
        if not (isinstance(cls, type) and issubclass(cls, Context)):
            raise TypeError(f"@register_context({name!r}) needs a Context subclass, got {cls!r}")
        register_named(_REGISTRY, kind, cls, "context kind")
        cls.kind = kind
        return cls

    return decorate


def context_kinds() -> tuple[str, ...]:
    """Registered kind names, sorted."""
    return tuple(sorted(_REGISTRY))


def context_class(kind: str) -> type[Context]:
    """The class registered under `kind` (ValueError listing the known kinds otherwise)."""
    cls = _REGISTRY.get(_normalise(kind)) if isinstance(kind, str) else None
    if cls is None:
        raise ValueError(
            f"unknown perception context kind {kind!r}; known kinds: {', '.join(context_kinds())}"
        )
    return cls


def context_parameters(kind: str) -> tuple[str, ...]:
    """Names of the parameters a kind accepts in its config dict, in declaration order."""
    cls = context_class(kind)
    return tuple(
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    )


def make_context(spec: Mapping[str, Any] | str | Context) -> Context:
    """A context from a config dict such as {"kind": "night", "x_tau": 20, "y_tau": 0.3}.

    A bare kind name ("fog") gives that kind's defaults; a Context passes through, so callers
    may accept either. Errors are one-line ValueErrors naming the kind and the parameter.
    """
    if isinstance(spec, Context):
        return spec
    if isinstance(spec, str):
        spec = {"kind": spec}
    if not isinstance(spec, Mapping):
        raise ValueError(
            f"a perception context spec must be a dict with a 'kind', got {type(spec).__name__}"
        )
    params = dict(spec)
    kind = params.pop("kind", None)
    if kind is None:
        raise ValueError(
            f"perception context spec {dict(spec)!r} has no 'kind'; "
            f"known kinds: {', '.join(context_kinds())}"
        )
    cls = context_class(kind)
    accepted = context_parameters(kind)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ValueError(
            f"{cls.kind}: unknown parameter(s) {', '.join(map(str, unknown))}; "
            f"accepted: {', '.join(accepted) or '(none)'}"
        )
    try:
        return cls(**params)
    except TypeError as exc:  # e.g. a required parameter of a researcher's kind is missing
        raise ValueError(f"{cls.kind}: {exc}") from None

"""The Zenoh key scheme: every key expression either side uses, built in one place.

The keys carry no protocol version on purpose: a peer of another version must be *heard* and
rejected with a clear error, not silently ignored because it publishes elsewhere.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

#: Identifiers that appear inside keys (sim ids, manager ids) must be one key chunk with no
#: wildcard or reserved character, so that ``*`` in a subscription matches exactly one of them.
ID_PATTERN: Final = re.compile(r"[A-Za-z0-9_.\-]+")
#: The longest id (sim, manager, instance, a prefix chunk): one definition for the keys and
#: the messages that carry ids.
MAX_ID_LEN: Final = 128
_PREFIX_CHUNK: Final = re.compile(r"[A-Za-z0-9_.\-]+")

DEFAULT_PREFIX: Final = "hdt"


def is_key_safe(value: object) -> bool:
    """True when ``value`` can be used as a sim or manager id inside a key."""
    return (
        type(value) is str and len(value) <= MAX_ID_LEN and ID_PATTERN.fullmatch(value) is not None
    )


def check_id(value: object, what: str) -> str:
    """Return ``value`` if it is key-safe, else raise ``ValueError`` naming ``what``."""
    if not is_key_safe(value):
        raise ValueError(
            f"{what} must match [A-Za-z0-9_.-]+ (at most {MAX_ID_LEN} characters), got {value!r}"
        )
    return value  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class KeySpace:
    """All keys under one prefix. Tests and parallel experiments each use their own prefix.

    The prefix may have several chunks (``lab/run7``); each chunk obeys the id rule, so no
    prefix can smuggle a wildcard into the keys.
    """

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        chunks = self.prefix.split("/") if type(self.prefix) is str else [None]
        if not all(type(c) is str and _PREFIX_CHUNK.fullmatch(c) for c in chunks):
            raise ValueError(
                f"key prefix must be '/'-separated chunks of [A-Za-z0-9_.-]+, got {self.prefix!r}"
            )

    # --- per simulator ---------------------------------------------------------------------
    def event(self, sim_id: str) -> str:
        """Intervention events (terminal ones included) of one simulator."""
        return f"{self.prefix}/sim/{check_id(sim_id, 'sim_id')}/event"

    def delegation(self, sim_id: str) -> str:
        """Delegation replies addressed to one simulator."""
        return f"{self.prefix}/sim/{check_id(sim_id, 'sim_id')}/delegation"

    def hello(self, sim_id: str) -> str:
        """The simulator's hello: published at start and served by a queryable."""
        return f"{self.prefix}/sim/{check_id(sim_id, 'sim_id')}/hello"

    def sim_error(self, sim_id: str) -> str:
        """Errors a simulator reports about messages it received."""
        return f"{self.prefix}/sim/{check_id(sim_id, 'sim_id')}/error"

    def stats(self, sim_id: str) -> str:
        """The simulator's counters, served by a queryable (an optional addition to version 1)."""
        return f"{self.prefix}/sim/{check_id(sim_id, 'sim_id')}/stats"

    def alive_sim(self, sim_id: str) -> str:
        """Liveliness token of one simulator."""
        return f"{self.prefix}/alive/sim/{check_id(sim_id, 'sim_id')}"

    # --- per manager -----------------------------------------------------------------------
    def manager_error(self, manager_id: str) -> str:
        """Errors a manager reports about messages it received."""
        return f"{self.prefix}/manager/{check_id(manager_id, 'manager_id')}/error"

    def sim_instance(self, sim_id: str, instance: str) -> str:
        """Liveliness token of one running simulator process under its id (an optional addition
        to version 1): two processes with the same sim id see each other's."""
        return f"{self.alive_sim(sim_id)}/instance/{check_id(instance, 'instance')}"

    def sim_instances(self, sim_id: str) -> str:
        return f"{self.alive_sim(sim_id)}/instance/*"

    def alive_manager(self, manager_id: str) -> str:
        """Liveliness token of one manager."""
        return f"{self.prefix}/alive/manager/{check_id(manager_id, 'manager_id')}"

    # --- subscription patterns -------------------------------------------------------------
    @property
    def all_events(self) -> str:
        """Every simulator's events: what managers and passive observers subscribe to."""
        return f"{self.prefix}/sim/*/event"

    @property
    def all_delegations(self) -> str:
        """Every simulator's delegations: what a passive observer of the decisions hears."""
        return f"{self.prefix}/sim/*/delegation"

    @property
    def all_hellos(self) -> str:
        return f"{self.prefix}/sim/*/hello"

    @property
    def all_sim_errors(self) -> str:
        return f"{self.prefix}/sim/*/error"

    @property
    def all_stats(self) -> str:
        """Every simulator's stats queryable: one ``get`` collects the counters of all."""
        return f"{self.prefix}/sim/*/stats"

    @property
    def all_manager_errors(self) -> str:
        return f"{self.prefix}/manager/*/error"

    @property
    def alive_sims(self) -> str:
        return f"{self.prefix}/alive/sim/*"

    @property
    def alive_managers(self) -> str:
        return f"{self.prefix}/alive/manager/*"

    # --- parsing ---------------------------------------------------------------------------
    def sim_id_of(self, key: str) -> str | None:
        """The sim id in a ``{prefix}/sim/{id}/...`` or ``{prefix}/alive/sim/{id}`` key."""
        return self._id_after(key, ("sim",), 1) or self._id_after(key, ("alive", "sim"), 0)

    def manager_id_of(self, key: str) -> str | None:
        """The manager id in a ``{prefix}/manager/{id}/...`` or ``.../alive/manager/{id}`` key."""
        return self._id_after(key, ("manager",), 1) or self._id_after(key, ("alive", "manager"), 0)

    def _id_after(self, key: str, head: tuple[str, ...], tail: int) -> str | None:
        lead = self.prefix + "/" + "/".join(head) + "/"
        if not key.startswith(lead):
            return None
        rest = key[len(lead) :].split("/")
        if len(rest) != 1 + tail or not is_key_safe(rest[0]):
            return None
        return rest[0]

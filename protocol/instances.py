"""One simulator process per sim id (README.md, "Liveliness"): Zenoh merges liveliness tokens by
key, so two simulators started with one id look like one, and each would apply the delegations
meant for the other. Each process declares an instance token of its own and stops on seeing
another's; with a shared secret, only when a second *signed* simulator answers its hello."""

from __future__ import annotations

import uuid

import zenoh

from protocol.keys import KeySpace
from protocol.link import log


class SimIdInUseError(RuntimeError):
    """Another simulator process runs under the same sim id and prefix: each would apply the
    delegations meant for the other, so both stop (``request`` and ``publish`` raise this)."""


class OneInstance:
    """The instance check of :class:`~protocol.simulator_link.SimulatorLink` (a mixin: it uses
    the link's session, keys, hello and signer, and ends its exchanges in flight through
    ``_end_exchanges``)."""

    _other_instance: str | None = None

    def _declare_instance(self, session: zenoh.Session, keys: KeySpace, sim: str) -> None:
        self._instance = self.hello.run or uuid.uuid4().hex[:12]  # the run: one per process
        self._declare(
            session.liveliness().declare_subscriber(
                keys.sim_instances(sim), self._guard(self._on_instance), history=True
            )
        )
        self._declare(session.liveliness().declare_token(keys.sim_instance(sim, self._instance)))

    def _in_use(self) -> SimIdInUseError:
        return SimIdInUseError(
            f"sim id {self.hello.sim_id!r} is used by another simulator under prefix "
            f"{self.keys.prefix!r} (instance {self._other_instance}); give each a --sim-id of its own"
        )

    def _on_instance(self, sample: zenoh.Sample) -> None:
        other = str(sample.key_expr).rsplit("/", 1)[-1]
        if other == self._instance:
            return
        if sample.kind != zenoh.SampleKind.PUT:
            if self._other_instance == other:
                self._other_instance = None  # it has gone: this one may run again
            return
        if self._signer is None:
            self._clash(other)
            return
        # Anyone may declare a token: with a secret, a clash is believed only when a second
        # queryable answers this simulator's hello with a valid tag (a second simulator).
        signed: list[bool] = []

        def reply(r: zenoh.Reply) -> None:
            ok = r.ok
            signed.append(
                ok is not None and self._forged(self._hello_key, ok.payload.to_bytes(), ok) is None
            )

        def done() -> None:
            if sum(signed) >= 2:
                self._clash(other)
            else:
                log.warning(
                    "%s: an instance token %s, not a signed simulator: ignored", self._own_id, other
                )

        self._session.get(
            self._hello_key,
            zenoh.handlers.Callback(reply, done),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=1.0,
        )

    def _clash(self, other: str) -> None:
        self._other_instance = other
        log.error("%s: another simulator uses this sim id (instance %s)", self._own_id, other)
        self._end_exchanges("in use")

    def _end_exchanges(self, why: str) -> None:
        """Settle every exchange in flight with ``why`` (the link defines it)."""
        raise NotImplementedError


__all__ = ["OneInstance", "SimIdInUseError"]

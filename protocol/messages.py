"""The four messages of version 1, each written once: a msgspec ``Struct`` whose annotations are
the per-field wire constraints and whose ``_check`` holds the rules that span fields.

From these definitions follow the encoding (msgspec writes a Struct as a msgpack map with string
keys, its ``type`` tag included), the decoding and every check (``protocol/codec.py`` runs
msgspec's compiled decoder, then ``_check``), and the validation of a message built in Python:
the metaclass sends it through the same decoder, so a sender fails at construction, next to
its bug, with the error a receiver would report. A message object therefore never exists in an
invalid state. Unknown fields are ignored (a peer may add optional fields within a version).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Annotated, Any, ClassVar, Final, Literal, Self, TypeAlias

import msgspec

from protocol.errors import FIELD, ProtocolError
from protocol.keys import ID_PATTERN, MAX_ID_LEN
from protocol.version import PROTOCOL_VERSION
from protocol.vocabulary import CUES, TERMINAL_CUES, AskingRule, Cue, Outcome

# --- limits (README.md, "Encoding") --------------------------------------------------------

#: Payloads above this are rejected before decoding (an intervention is ~0.5 KiB).
MAX_PAYLOAD_BYTES: Final = 256 * 1024
#: Longest string, array and map a field may hold; they bound memory and time on hostile input.
MAX_STR_LEN: Final = 64 * 1024
MAX_ARRAY_LEN: Final = 32 * 1024
MAX_MAP_LEN: Final = 256
#: Counts fit a signed 64-bit integer, so that any language can hold them (``seed`` may be any
#: int64 or uint64: all that msgpack carries).
INT64_MAX: Final = 2**63 - 1

# --- field types: the wire constraints --------------------------------------------------------

Count = Annotated[int, msgspec.Meta(ge=0, le=INT64_MAX)]
Seed = int  # msgpack carries int64 and uint64 only: every one is a legal seed
Text = Annotated[str, msgspec.Meta(max_length=MAX_STR_LEN)]
NonEmpty = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_STR_LEN)]
#: A key-safe id (``[A-Za-z0-9_.-]+``). The pattern is checked by ``_check`` against a cache of
#: ids already seen, not by msgspec: ids repeat in every message, and a set lookup costs a tenth
#: of a regular expression on the links' hot paths.
Id = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_ID_LEN)]
Names = Annotated[tuple[NonEmpty, ...], msgspec.Meta(min_length=1, max_length=MAX_ARRAY_LEN)]
Texts = Annotated[tuple[Text, ...], msgspec.Meta(max_length=MAX_ARRAY_LEN)]
Cues = Annotated[tuple[Cue, ...], msgspec.Meta(max_length=len(CUES))]
Onsets = Annotated[dict[Cue, Count], msgspec.Meta(max_length=MAX_MAP_LEN)]
Floats = Annotated[tuple[float, ...], msgspec.Meta(max_length=MAX_ARRAY_LEN)]
Seconds = Annotated[float, msgspec.Meta(ge=0.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0)]
#: The most episodes one simulator may run at once (README.md, "Concurrent episodes").
MAX_CONCURRENT: Final = 64
Concurrency = Annotated[int, msgspec.Meta(ge=1, le=MAX_CONCURRENT)]

_TERMINAL: Final = frozenset(TERMINAL_CUES)
_isfinite = math.isfinite
#: The msgpack bytes of a message already valid (no check: the links validate once, when a
#: message is made). msgspec writes a Struct as a map with string keys, its ``type`` tag included.
pack: Final = msgspec.msgpack.Encoder().encode


def field_error(where: str, problem: str, msg: Any = None) -> ProtocolError:
    """A ``field`` error naming ``where``; it carries ``msg``'s exchange when it has one."""
    return ProtocolError(
        FIELD,
        f"{where}: {problem}",
        episode=getattr(msg, "episode", None),
        seq=getattr(msg, "seq", None),
    )


def show(value: object) -> str:
    """A short one-line rendering of a bad value for an error message."""
    if type(value) is str and len(value) > 40:
        value = value[:40] + "..."
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _finite(where: str, value: float, msg: Any) -> None:
    if not _isfinite(value):
        raise field_error(where, f"expected finite float, got float {value!r}", msg)


def _all_finite(where: str, values: tuple[float, ...], msg: Any) -> None:
    if not _isfinite(sum(values)):  # one C loop; the sum of large finite values may overflow
        for i, v in enumerate(values):
            _finite(f"{where}[{i}]", v, msg)


_SAFE_IDS: set[str] = set()
_SAFE_IDS_MAX: Final = 4096


def _key_safe(where: str, value: str, msg: Any) -> None:
    if value in _SAFE_IDS:
        return
    if ID_PATTERN.fullmatch(value) is None:
        raise field_error(where, f"expected str matching [A-Za-z0-9_.-]+, got {show(value)}", msg)
    if len(_SAFE_IDS) >= _SAFE_IDS_MAX:  # bounded: ids from a flood of made-up senders
        _SAFE_IDS.clear()
    _SAFE_IDS.add(value)


def _unique(where: str, values: tuple[str, ...], msg: Any) -> None:
    if len(values) > 1 and len(set(values)) != len(values):
        raise field_error(where, f"items must be unique, got {show(values)}", msg)


# --- the messages -------------------------------------------------------------------------------


class _Schema(msgspec.StructMeta):
    """The messages' metaclass: ``TYPE`` is the tag, and a message built in Python is validated
    by the receiver's decoder (msgspec's decoder, building a received one, does not pass here)."""

    def __new__(mcls, name: str, bases: tuple, ns: dict, **kwargs: Any) -> Any:
        cls = super().__new__(mcls, name, bases, ns, **kwargs)
        cls.TYPE = cls.__struct_config__.tag  # type: ignore[attr-defined]
        return cls

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault("protocol", PROTOCOL_VERSION)
        return _codec.revalidate(super().__call__(*args, **kwargs))


class MessageBase(
    msgspec.Struct,
    metaclass=_Schema,
    frozen=True,
    gc=False,  # plain data only: no reference cycles for the collector to find
    tag_field="type",
    kw_only=True,  # ``protocol`` comes after every subclass's positional fields
):
    """What every message shares: the version, encoding, ``replace`` and the field rules."""

    TYPE: ClassVar[str]
    protocol: Literal[PROTOCOL_VERSION]  # type: ignore[valid-type]

    def _check(self) -> None:
        """The rules a field's annotation cannot say (finite floats, uniqueness, shapes)."""

    def encode(self) -> bytes:
        return pack(self)

    def to_wire(self) -> dict[str, Any]:
        """The message as the plain map that goes on the wire."""
        return msgspec.to_builtins(self)

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed (validated like a new message)."""
        return type(self)(**{**msgspec.structs.asdict(self), **changes})


class Hello(MessageBase, tag="hello"):
    """What a simulator is: the manager needs it to read events without the simulator's code.

    ``drivers`` are the names a delegation may carry; ``obs_names``/``obs_units`` describe
    every entry of an event's ``obs`` vector, in order; ``cues`` is the subset of CUES this
    simulator can raise. ``concurrent`` (optional, added within version 1): how many episodes
    the simulator runs at once, each with at most one exchange waiting; UNSET (absent on the
    wire, so a simulator of one episode at a time sends what it always sent) means 1. Read it
    as :attr:`episodes_at_once`.
    """

    sim_id: Id
    team: Text
    drivers: Names
    tasks: Names
    cues: Cues
    obs_names: Texts
    obs_units: Texts
    asking_rule: AskingRule
    reply_timeout_s: Positive
    run: Id | None = None
    concurrent: Concurrency | msgspec.UnsetType = msgspec.UNSET

    @property
    def episodes_at_once(self) -> int:
        """How many episodes (so exchanges) this simulator may have in flight at once."""
        return 1 if self.concurrent is msgspec.UNSET else self.concurrent

    def _check(self) -> None:
        _key_safe("hello.sim_id", self.sim_id, self)
        if self.run is not None:  # part of the simulator's instance token key
            _key_safe("hello.run", self.run, self)
        _unique("hello.drivers", self.drivers, self)
        _unique("hello.tasks", self.tasks, self)
        _unique("hello.cues", self.cues, self)
        if len(self.obs_names) != len(self.obs_units):
            raise field_error(
                "hello.obs_units",
                f"{len(self.obs_units)} unit(s) for {len(self.obs_names)} obs_names; "
                "they must have the same length",
            )
        _finite("hello.reply_timeout_s", self.reply_timeout_s, self)


class Intervention(MessageBase, tag="intervention"):
    """One critical point of an episode (β = 1): the simulator's question to the manager.

    Not hashable (``onsets`` is a dict). ``onsets`` counts the cue onsets since the previous
    event of the same episode, which is all the manager needs to compute its reward.
    """

    sim_id: Id
    episode: Count
    seed: Seed
    task: NonEmpty
    seq: Count
    step: Count
    t: Seconds
    cues: Cues
    onsets: Onsets
    driver: NonEmpty | None
    obs: Floats
    terminal: bool
    outcome: Outcome | None
    run: Id | None = None

    def _check(self) -> None:
        # The legal shapes of an event (README.md, "intervention"), on every event received:
        # one flat test for the common case, the helpers only to word a failure.
        cues, outcome, terminal = self.cues, self.outcome, self.terminal
        if (
            self.sim_id in _SAFE_IDS
            and _isfinite(self.t)
            and _isfinite(sum(self.obs))
            and (len(cues) < 2 or len(set(cues)) == len(cues))
            and (
                (outcome is not None and (outcome == "aborted" or outcome in cues))
                if terminal
                else (outcome is None and _TERMINAL.isdisjoint(cues))
            )
            and ("start" in cues) == (self.seq == 0)
        ):
            return
        _key_safe("intervention.sim_id", self.sim_id, self)
        _finite("intervention.t", self.t, self)
        _all_finite("intervention.obs", self.obs, self)
        _unique("intervention.cues", cues, self)
        if terminal:
            if outcome is None:
                raise field_error("intervention.outcome", "expected an outcome (terminal)", self)
            if outcome != "aborted" and outcome not in cues:
                raise field_error(
                    "intervention.cues", f"outcome {outcome!r} but cue {outcome!r} missing", self
                )
        else:
            if outcome is not None:
                raise field_error(
                    "intervention.outcome", f"expected nil (not terminal), got {outcome!r}", self
                )
            if not _TERMINAL.isdisjoint(cues):
                cue = next(c for c in cues if c in _TERMINAL)
                raise field_error(
                    "intervention.cues", f"{cue!r} only allowed in a terminal event", self
                )
        if ("start" in cues) != (self.seq == 0):
            raise field_error(
                "intervention.cues",
                f"'start' must be present exactly when seq == 0 (seq={self.seq})",
                self,
            )
        # Else a false alarm: a sum of large finite observations overflowed.


class Delegation(MessageBase, tag="delegation"):
    """The manager's answer to one non-terminal event: who drives from now on."""

    sim_id: Id
    episode: Count
    seq: Count
    driver: NonEmpty
    manager_id: Id
    run: Id | None = None

    def _check(self) -> None:
        if self.sim_id not in _SAFE_IDS or self.manager_id not in _SAFE_IDS:
            _key_safe("delegation.sim_id", self.sim_id, self)
            _key_safe("delegation.manager_id", self.manager_id, self)

    @classmethod
    def answer(cls, event: Intervention, driver: str, manager_id: str) -> Delegation:
        """The delegation that answers ``event``: echoes its sim id, episode, seq and run."""
        return cls(event.sim_id, event.episode, event.seq, driver, manager_id, event.run)

    @classmethod
    def echo(cls, event: Intervention, driver: str, manager_id: str) -> Delegation:
        """``answer`` without the second validation, for a link's hot path: ``event`` was
        validated, ``driver`` checked against the hello and ``manager_id`` at the link's start.
        msgspec's own constructor (``_Schema.__call__`` is what validates)."""
        return msgspec.StructMeta.__call__(
            cls,
            event.sim_id,
            event.episode,
            event.seq,
            driver,
            manager_id,
            event.run,
            protocol=PROTOCOL_VERSION,
        )


class _AnyVersion(MessageBase, kw_only=True):
    protocol: int  # type: ignore[assignment]  # the sender's version, whatever it is


class ErrorMessage(_AnyVersion, tag="error"):
    """A report that a received message was rejected, sent back so the peer can see why.

    ``target`` is the id of the peer whose message was rejected, when known, so a peer can pick
    the errors about itself out of a shared key. Error messages are read whatever their
    ``protocol`` (the sender's version, kept here): these fields are frozen across versions,
    so two peers of different versions can always explain themselves.
    """

    sender: Text
    code: Text
    message: Text
    episode: Count | None = None
    seq: Count | None = None
    target: Text | None = None

    @classmethod
    def from_exception(
        cls, sender: str, exc: ProtocolError, target: str | None = None
    ) -> ErrorMessage:
        """The error message that reports a rejection to the peer."""
        return cls(sender, exc.code, exc.message, exc.episode, exc.seq, target)


Message: TypeAlias = Hello | Intervention | Delegation | ErrorMessage
#: Every message type of this version, by its ``type`` tag.
MESSAGE_CLASSES: Final[dict[str, type]] = {
    cls.TYPE: cls for cls in (Hello, Intervention, Delegation, ErrorMessage)
}
MESSAGE_TYPES: Final = tuple(MESSAGE_CLASSES)


def unit_head(unit: str) -> str:
    """An ``obs_units`` entry's unit or scale, before its description (protocol/README.md, "The
    observation of sim_server"): ``m/50: distance ...`` -> ``m/50``. Two entries of one head
    mean the same number, whatever their descriptions say."""
    return unit.split(": ", 1)[0]


def make_hello(
    sim_id: str,
    *,
    team: str,
    drivers: Iterable[str],
    tasks: Iterable[str],
    obs_names: Iterable[str],
    obs_units: Iterable[str],
    cues: Iterable[str] = CUES,
    asking_rule: str = "every_step",
    reply_timeout_s: float = 1.0,
    run: str | None = None,
    concurrent: int = 1,
) -> Hello:
    """Keyword-only construction of a hello with the usual defaults (``concurrent`` 1 leaves
    the field out, as a simulator of one episode at a time always did)."""
    return Hello(
        sim_id,
        team,
        tuple(drivers),
        tuple(tasks),
        tuple(cues),
        tuple(obs_names),
        tuple(obs_units),
        asking_rule,
        reply_timeout_s,
        run,
        concurrent=msgspec.UNSET if concurrent == 1 else concurrent,
    )


__all__ = [
    "MAX_CONCURRENT",
    "MAX_PAYLOAD_BYTES",
    "MESSAGE_TYPES",
    "Delegation",
    "ErrorMessage",
    "Hello",
    "Intervention",
    "Message",
    "make_hello",
]

# Last: the codec reads the definitions above, and construction needs its decoder.
from protocol import codec as _codec  # noqa: E402

"""The four message types, their encoding (msgpack maps with string keys) and their validation.

Design choices (the full contract is in README.md):

* A message object cannot exist in an invalid state: building one validates it (and
  normalises: lists to tuples, integer floats to floats). The sender therefore fails at
  construction, next to the bug, and the receiver validates exactly once, while decoding.
* Two validators, one contract. The two messages of every decision (intervention,
  delegation) are msgspec Structs: msgspec decodes them straight into the message object,
  checking every field's type, range and length in compiled code, and only the cross-field
  rules run in Python. That path takes only messages with exactly this version's fields.
  Anything else, valid or not, goes down the general path: hand-written straight-line checks
  that define the contract and word every error. So the fast path only decides *how fast* a
  message is accepted, never *whether*: tests/protocol checks that both paths agree on every
  input. Hello and error messages, read once or rarely, are plain frozen dataclasses.
* Decoding is bounded before any work is done (payload size, then msgpack's own limits), and
  every failure, whatever the input bytes, is a :class:`~protocol.errors.ProtocolError`.
* Unknown extra fields are ignored, so a peer may add optional fields within one version.
* Error messages name the field (``intervention.obs[3]``) and use msgpack type names (map,
  array, str, int, float, bool, nil, bin) so they make sense to a peer in any language.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Final, Literal, Self, TypeAlias

import msgpack
import msgspec

from protocol.errors import FIELD, MALFORMED, OVERSIZED, UNKNOWN_TYPE, VERSION, ProtocolError
from protocol.keys import ID_PATTERN
from protocol.version import PROTOCOL_VERSION

# --- vocabularies -------------------------------------------------------------------------------

#: Every intervention cue of protocol version 1.
CUES: Final = ("speed", "proximity", "collision", "start", "goal", "timeout")
#: How an episode can end. ``aborted``: stopped by the simulator (e.g. no manager left).
OUTCOMES: Final = ("goal", "collision", "timeout", "aborted")
#: When the simulator asks: at every violating step, only when a violation starts, or at every
#: violating step and also once a second ("periodic": earlier questions, beyond the paper; a
#: point it adds carries no cue).
ASKING_RULES: Final = ("every_step", "on_onset", "periodic")
#: Cues that end the episode; they appear only in terminal events.
TERMINAL_CUES: Final = ("collision", "goal", "timeout")

Cue: TypeAlias = Literal["speed", "proximity", "collision", "start", "goal", "timeout"]
Outcome: TypeAlias = Literal["goal", "collision", "timeout", "aborted"]
AskingRule: TypeAlias = Literal["every_step", "on_onset", "periodic"]

_CUE_SET: Final = frozenset(CUES)
_OUTCOME_SET: Final = frozenset(OUTCOMES)
_TERMINAL_CUE_SET: Final = frozenset(TERMINAL_CUES)

# --- limits -------------------------------------------------------------------------------------

#: Payloads above this are rejected before unpacking (an intervention is ~0.5 KiB).
MAX_PAYLOAD_BYTES: Final = 256 * 1024
#: msgpack limits passed to the unpacker; they bound memory and time on hostile input.
MAX_STR_LEN: Final = 64 * 1024
MAX_ARRAY_LEN: Final = 32 * 1024
MAX_MAP_LEN: Final = 256
#: Integer fields must fit a signed 64-bit integer, so that any language can hold them.
INT64_MAX: Final = 2**63 - 1
INT64_MIN: Final = -(2**63)
#: ``seed`` may also be any unsigned 64-bit value (numpy-style seeds).
UINT64_MAX: Final = 2**64 - 1

_UNPACK_KW: Final[dict[str, Any]] = {
    "raw": False,
    "use_list": False,
    "strict_map_key": True,
    "max_str_len": MAX_STR_LEN,
    "max_bin_len": MAX_STR_LEN,
    "max_array_len": MAX_ARRAY_LEN,
    "max_map_len": MAX_MAP_LEN,
    "max_ext_len": 0,
}
_unpackb = msgpack.unpackb
#: Encoding: msgspec writes the same bytes as msgpack.packb for these maps, three times faster.
_packb = msgspec.msgpack.Encoder().encode

# --- small validation helpers ------------------------------------------------------------------
# The hot paths (intervention, delegation) are flat functions below; these helpers serve the
# cold paths and produce the precise error message once a fast check has failed.

#: Stands for a field absent from a received map.
_MISSING: Final = type("_Missing", (), {"__repr__": lambda _self: "<missing>"})()

_TYPE_NAMES: Final = {
    dict: "map",
    tuple: "array",
    list: "array",
    str: "str",
    int: "int",
    float: "float",
    bool: "bool",
    type(None): "nil",
    bytes: "bin",
}
_FLOAT_ONLY: Final = {float}
_new = object.__new__
_isfinite = math.isfinite

#: Ids already found key-safe (sim and manager ids repeat in every message; a set lookup is
#: ten times cheaper than the regular expression). Bounded: cleared when full.
_SAFE_IDS: set[str] = set()
_SAFE_IDS_MAX: Final = 4096


def _tname(value: object) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _show(value: object) -> str:
    """A short one-line rendering of a bad value for an error message."""
    if type(value) is str and len(value) > 40:
        value = value[:40] + "..."
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _bad(where: str, expected: str, value: object) -> ProtocolError:
    if value is _MISSING:
        return ProtocolError(FIELD, f"{where}: missing (required field)")
    return ProtocolError(FIELD, f"{where}: expected {expected}, got {_tname(value)} {_show(value)}")


def _str(where: str, value: object) -> str:
    if type(value) is not str:
        raise _bad(where, "str", value)
    return value


def _nonempty_str(where: str, value: object) -> str:
    if type(value) is not str or not value:
        raise _bad(where, "non-empty str", value)
    return value


def _opt_str(where: str, value: object) -> str | None:
    if value is not None and type(value) is not str:
        raise _bad(where, "str or nil", value)
    return value


def _key_id(where: str, value: object) -> str:
    if type(value) is str and value in _SAFE_IDS:
        return value
    if type(value) is not str or ID_PATTERN.fullmatch(value) is None:
        raise _bad(where, "str matching [A-Za-z0-9_.-]+", value)
    if len(_SAFE_IDS) >= _SAFE_IDS_MAX:
        _SAFE_IDS.clear()
    _SAFE_IDS.add(value)
    return value


def _count(where: str, value: object) -> int:
    """A non-negative int64 (episode, seq, step, onset counts)."""
    if type(value) is not int or value < 0 or value > INT64_MAX:
        raise _bad(where, "int >= 0", value)
    return value


def _opt_count(where: str, value: object) -> int | None:
    if value is None:
        return None
    return _count(where, value)


def _seed(where: str, value: object) -> int:
    if type(value) is not int or value < INT64_MIN or value > UINT64_MAX:
        raise _bad(where, "int (int64 or uint64)", value)
    return value


def _float(where: str, value: object) -> float:
    """A finite float; msgpack ints are accepted (some encoders pack 1.0 as 1)."""
    tv = type(value)
    if tv is float:
        if _isfinite(value):  # type: ignore[arg-type]
            return value  # type: ignore[return-value]
    elif tv is int and INT64_MIN <= value <= UINT64_MAX:  # type: ignore[operator]
        return float(value)  # type: ignore[arg-type]
    raise _bad(where, "finite float", value)


def _bool(where: str, value: object) -> bool:
    if type(value) is not bool:
        raise _bad(where, "bool", value)
    return value


def _str_tuple(where: str, value: object, *, min_len: int = 0, unique: bool = False) -> tuple:
    """An array of str, returned as a tuple (decoding already yields tuples)."""
    tv = type(value)
    if tv is list:
        value = tuple(value)  # type: ignore[arg-type]
    elif tv is not tuple:
        raise _bad(where, "array of str", value)
    for i, item in enumerate(value):  # type: ignore[arg-type]
        if type(item) is not str:
            raise _bad(f"{where}[{i}]", "str", item)
    if len(value) < min_len:  # type: ignore[arg-type]
        raise ProtocolError(FIELD, f"{where}: expected at least {min_len} item(s), got none")
    if unique and len(set(value)) != len(value):  # type: ignore[arg-type]
        raise ProtocolError(FIELD, f"{where}: items must be unique, got {_show(value)}")
    return value  # type: ignore[return-value]


def _cue_tuple(where: str, value: object) -> tuple:
    value = _str_tuple(where, value, unique=True)
    for i, cue in enumerate(value):
        if cue not in _CUE_SET:
            raise ProtocolError(
                FIELD, f"{where}[{i}]: unknown cue {_show(cue)}, expected one of {list(CUES)}"
            )
    return value


def _float_tuple(where: str, value: object) -> tuple:
    """Finite floats (ints converted), naming the first bad item."""
    tv = type(value)
    if tv is list:
        value = tuple(value)  # type: ignore[arg-type]
    elif tv is not tuple:
        raise _bad(where, "array of float", value)
    return tuple(_float(f"{where}[{i}]", item) for i, item in enumerate(value))  # type: ignore[arg-type]


def _onsets(where: str, value: object) -> dict[str, int]:
    if not isinstance(value, Mapping):
        raise _bad(where, "map of cue to int", value)
    out = dict(value)
    for cue, n in out.items():
        if type(cue) is not str or cue not in _CUE_SET:
            raise ProtocolError(
                FIELD, f"{where}: unknown cue {_show(cue)}, expected one of {list(CUES)}"
            )
        if type(n) is not int or n < 0 or n > INT64_MAX:
            raise _bad(f"{where}[{cue!r}]", "int >= 0", n)
    return out


# --- field validation, one flat function per message type ----------------------------------
# Each takes a dict (a received map, or a new object's ``__dict__``) and returns the
# validated, normalised field values. The fast checks are inlined; on any doubt the helper
# above re-checks the field and raises with a precise message.


def _hello_values(m: dict[str, Any]) -> dict[str, Any]:
    g = m.get
    sim_id = _key_id("hello.sim_id", g("sim_id", _MISSING))
    team = _str("hello.team", g("team", _MISSING))
    drivers = _str_tuple("hello.drivers", g("drivers", _MISSING), min_len=1, unique=True)
    for i, d in enumerate(drivers):
        _nonempty_str(f"hello.drivers[{i}]", d)
    tasks = _str_tuple("hello.tasks", g("tasks", _MISSING), min_len=1, unique=True)
    for i, task in enumerate(tasks):
        _nonempty_str(f"hello.tasks[{i}]", task)
    cues = _cue_tuple("hello.cues", g("cues", _MISSING))
    names = _str_tuple("hello.obs_names", g("obs_names", _MISSING))
    units = _str_tuple("hello.obs_units", g("obs_units", _MISSING))
    if len(names) != len(units):
        raise ProtocolError(
            FIELD,
            f"hello.obs_units: {len(units)} unit(s) for {len(names)} obs_names; "
            "they must have the same length",
        )
    rule = g("asking_rule", _MISSING)
    if type(rule) is not str or rule not in ASKING_RULES:
        raise _bad("hello.asking_rule", f"one of {list(ASKING_RULES)}", rule)
    raw_timeout = g("reply_timeout_s", _MISSING)
    timeout = _float("hello.reply_timeout_s", raw_timeout)
    if timeout <= 0:
        raise _bad("hello.reply_timeout_s", "float > 0", raw_timeout)
    return {
        "sim_id": sim_id,
        "team": team,
        "drivers": drivers,
        "tasks": tasks,
        "cues": cues,
        "obs_names": names,
        "obs_units": units,
        "asking_rule": rule,
        "reply_timeout_s": timeout,
    }


def _intervention_values(m: dict[str, Any]) -> dict[str, Any]:
    # Hot path: every event is validated here once. Keep it flat (no calls on success).
    try:
        sim_id = m["sim_id"]
        episode = m["episode"]
        seed = m["seed"]
        task = m["task"]
        seq = m["seq"]
        step = m["step"]
        t = m["t"]
        cues = m["cues"]
        onsets = m["onsets"]
        driver = m["driver"]
        obs = m["obs"]
        terminal = m["terminal"]
        outcome = m["outcome"]
    except KeyError as exc:
        raise _bad(f"intervention.{exc.args[0]}", "", _MISSING) from None
    if type(sim_id) is not str or sim_id not in _SAFE_IDS:
        sim_id = _key_id("intervention.sim_id", sim_id)
    if type(episode) is not int or episode < 0 or episode > INT64_MAX:
        raise _bad("intervention.episode", "int >= 0", episode)
    if type(seed) is not int or seed < INT64_MIN or seed > UINT64_MAX:
        raise _bad("intervention.seed", "int (int64 or uint64)", seed)
    if type(task) is not str or not task:
        raise _bad("intervention.task", "non-empty str", task)
    if type(seq) is not int or seq < 0 or seq > INT64_MAX:
        raise _bad("intervention.seq", "int >= 0", seq)
    if type(step) is not int or step < 0 or step > INT64_MAX:
        raise _bad("intervention.step", "int >= 0", step)
    if type(t) is not float or not 0.0 <= t < math.inf:
        t = _float("intervention.t", t)
        if t < 0:
            raise _bad("intervention.t", "float >= 0", t)
    if type(cues) is not tuple:
        cues = _cue_tuple("intervention.cues", cues)
    else:
        for cue in cues:
            if type(cue) is not str or cue not in _CUE_SET:
                _cue_tuple("intervention.cues", cues)  # raises, naming the cue
        if len(cues) > 1 and len(set(cues)) != len(cues):
            _cue_tuple("intervention.cues", cues)  # raises: duplicates
    if type(onsets) is not dict:
        onsets = _onsets("intervention.onsets", onsets)
    else:
        for cue, n in onsets.items():
            if cue not in _CUE_SET or type(n) is not int or n < 0 or n > INT64_MAX:
                _onsets("intervention.onsets", onsets)  # raises, naming the entry
    if driver is not None and (type(driver) is not str or not driver):
        raise _bad("intervention.driver", "non-empty str or nil", driver)
    if type(obs) is not tuple or (
        obs and (set(map(type, obs)) != _FLOAT_ONLY or not _isfinite(sum(obs)))
    ):
        obs = _float_tuple("intervention.obs", obs)
    if type(terminal) is not bool:
        raise _bad("intervention.terminal", "bool", terminal)
    # Cross-field rules: the legal shapes of an event (README.md, "intervention").
    if terminal:
        if type(outcome) is not str or outcome not in _OUTCOME_SET:
            raise _bad("intervention.outcome", f"one of {list(OUTCOMES)} (terminal)", outcome)
        if outcome != "aborted" and outcome not in cues:
            raise ProtocolError(
                FIELD, f"intervention.cues: outcome {outcome!r} but cue {outcome!r} missing"
            )
    else:
        if outcome is not None:
            raise _bad("intervention.outcome", "nil (event is not terminal)", outcome)
        for cue in cues:
            if cue in _TERMINAL_CUE_SET:
                raise ProtocolError(
                    FIELD, f"intervention.cues: {cue!r} only allowed in a terminal event"
                )
    if ("start" in cues) != (seq == 0):
        raise ProtocolError(
            FIELD, f"intervention.cues: 'start' must be present exactly when seq == 0 (seq={seq})"
        )
    return {
        "sim_id": sim_id,
        "episode": episode,
        "seed": seed,
        "task": task,
        "seq": seq,
        "step": step,
        "t": t,
        "cues": cues,
        "onsets": onsets,
        "driver": driver,
        "obs": obs,
        "terminal": terminal,
        "outcome": outcome,
    }


def _delegation_values(m: dict[str, Any]) -> dict[str, Any]:
    # Hot path, like _intervention_values.
    try:
        sim_id = m["sim_id"]
        episode = m["episode"]
        seq = m["seq"]
        driver = m["driver"]
        manager_id = m["manager_id"]
    except KeyError as exc:
        raise _bad(f"delegation.{exc.args[0]}", "", _MISSING) from None
    if type(sim_id) is not str or sim_id not in _SAFE_IDS:
        sim_id = _key_id("delegation.sim_id", sim_id)
    if type(episode) is not int or episode < 0 or episode > INT64_MAX:
        raise _bad("delegation.episode", "int >= 0", episode)
    if type(seq) is not int or seq < 0 or seq > INT64_MAX:
        raise _bad("delegation.seq", "int >= 0", seq)
    if type(driver) is not str or not driver:
        raise _bad("delegation.driver", "non-empty str", driver)
    if type(manager_id) is not str or manager_id not in _SAFE_IDS:
        manager_id = _key_id("delegation.manager_id", manager_id)
    return {
        "sim_id": sim_id,
        "episode": episode,
        "seq": seq,
        "driver": driver,
        "manager_id": manager_id,
    }


def _error_values(m: dict[str, Any]) -> dict[str, Any]:
    g = m.get
    # episode, seq and target may be absent: error messages are read across versions.
    return {
        "sender": _str("error.sender", g("sender", _MISSING)),
        "code": _str("error.code", g("code", _MISSING)),
        "message": _str("error.message", g("message", _MISSING)),
        "episode": _opt_count("error.episode", g("episode", None)),
        "seq": _opt_count("error.seq", g("seq", None)),
        "target": _opt_str("error.target", g("target", None)),
    }


def _from_wire(cls: Any, values: Any, m: dict[str, Any]) -> Any:
    """Build a message from a received map (the general path).

    A dataclass is filled with one ``dict.update`` (frozen but not slotted for this); a Struct
    is constructed, which validates the already valid values once more (a cold path).
    """
    try:
        fields = values(m)
    except ProtocolError as exc:
        if exc.episode is None and exc.seq is None:
            exc.episode, exc.seq = _context(m)
        raise
    if issubclass(cls, msgspec.Struct):
        return cls(**fields)
    obj = _new(cls)
    obj.__dict__.update(fields)
    return obj


# --- the two hot messages are msgspec Structs ------------------------------------------------
# Their annotations are the wire constraints, checked by msgspec's compiled decoder; a Struct
# built in Python is not checked by msgspec, so the metaclass runs the validators above.

_Count = Annotated[int, msgspec.Meta(ge=0, le=INT64_MAX)]
_NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=sys.float_info.max)]  # finite
_Finite = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]
_Text = Annotated[str, msgspec.Meta(max_length=MAX_STR_LEN)]
_NonEmpty = Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_STR_LEN)]
_Cues = Annotated[tuple[Cue, ...], msgspec.Meta(max_length=MAX_ARRAY_LEN)]
_Onsets = Annotated[dict[Cue, _Count], msgspec.Meta(max_length=MAX_MAP_LEN)]
_Floats = Annotated[tuple[_Finite, ...], msgspec.Meta(max_length=MAX_ARRAY_LEN)]


class _Validated(msgspec.StructMeta):
    """The metaclass of the Struct messages: one built in Python is validated (``_validate``).
    msgspec's decoder, which has checked every field in compiled code, does not pass here."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        msg = super().__call__(*args, **kwargs)
        msg._validate()
        return msg


_force_setattr = msgspec.structs.force_setattr
_struct_dict = msgspec.structs.asdict


def _apply(msg: msgspec.Struct, values: dict[str, Any]) -> None:
    """Finish validating a Struct built in Python: write back the values the validator
    normalised (lists to tuples, ints to floats) and check the version field."""
    for name, value in values.items():
        if value is not getattr(msg, name):
            _force_setattr(msg, name, value)
    version = msg.protocol  # type: ignore[attr-defined]
    if type(version) is not int or version != PROTOCOL_VERSION:
        raise ProtocolError(
            VERSION, f"protocol version {_show(version)} given, this side speaks {PROTOCOL_VERSION}"
        )


# --- the messages -------------------------------------------------------------------------------
# All immutable and comparable; constructing one validates it. The dataclasses are not slotted
# (see _from_wire); the Structs are validated by their metaclass.


@dataclass(frozen=True)
class Hello:
    """What a simulator is: the manager needs it to read events without the simulator's code.

    ``drivers`` are the names a delegation may carry; ``obs_names``/``obs_units`` describe
    every entry of an event's ``obs`` vector, in order; ``cues`` is the subset of CUES this
    simulator can raise.
    """

    TYPE: ClassVar[str] = "hello"

    sim_id: str
    team: str
    drivers: tuple[str, ...]
    tasks: tuple[str, ...]
    cues: tuple[str, ...]
    obs_names: tuple[str, ...]
    obs_units: tuple[str, ...]
    asking_rule: str
    reply_timeout_s: float

    def __post_init__(self) -> None:
        self.__dict__.update(_hello_values(self.__dict__))

    def to_wire(self) -> dict[str, Any]:
        return {
            "protocol": PROTOCOL_VERSION,
            "type": "hello",
            "sim_id": self.sim_id,
            "team": self.team,
            "drivers": self.drivers,
            "tasks": self.tasks,
            "cues": self.cues,
            "obs_names": self.obs_names,
            "obs_units": self.obs_units,
            "asking_rule": self.asking_rule,
            "reply_timeout_s": self.reply_timeout_s,
        }

    @classmethod
    def from_wire(cls, m: dict[str, Any]) -> Hello:
        return _from_wire(cls, _hello_values, m)

    def encode(self) -> bytes:
        return _packb(self.to_wire())

    def replace(self, **changes: Any) -> Hello:
        """A copy with some fields changed (validated like a new message)."""
        return dataclasses.replace(self, **changes)


class _HotMessage(
    msgspec.Struct,
    metaclass=_Validated,
    frozen=True,
    gc=False,  # plain data only: no reference cycles for the collector to find
    tag_field="type",
    forbid_unknown_fields=True,
):
    """What the two Struct messages share: the wire options, encoding and ``replace``.
    Each subclass names its ``type`` tag and its fields."""

    def encode(self) -> bytes:
        return _packb(self)

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed (validated like a new message)."""
        return type(self)(**{**_struct_dict(self), **changes})


class Intervention(_HotMessage, tag="intervention"):
    """One critical point of an episode (β = 1): the simulator's question to the manager.

    Not hashable (``onsets`` is a dict). ``onsets`` counts the cue onsets since the previous
    event of the same episode, which is all the manager needs to compute its reward.

    A msgspec Struct rather than a dataclass, so that a received event is built by compiled
    code (see "the fast path" below); the annotations are the wire constraints.
    """

    TYPE: ClassVar[str] = "intervention"

    sim_id: _Text
    episode: _Count
    seed: int  # every msgpack int is an int64 or a uint64
    task: _NonEmpty
    seq: _Count
    step: _Count
    t: _NonNegative
    cues: _Cues
    onsets: _Onsets
    driver: _NonEmpty | None
    obs: _Floats
    terminal: bool = False
    outcome: Outcome | None = None
    protocol: Literal[1] = PROTOCOL_VERSION

    def _validate(self) -> None:
        if type(self.onsets) is dict:  # the object must not share the caller's dict
            _force_setattr(self, "onsets", dict(self.onsets))
        _apply(self, _intervention_values(_struct_dict(self)))

    def to_wire(self) -> dict[str, Any]:
        return {
            "protocol": PROTOCOL_VERSION,
            "type": "intervention",
            "sim_id": self.sim_id,
            "episode": self.episode,
            "seed": self.seed,
            "task": self.task,
            "seq": self.seq,
            "step": self.step,
            "t": self.t,
            "cues": self.cues,
            "onsets": self.onsets,
            "driver": self.driver,
            "obs": self.obs,
            "terminal": self.terminal,
            "outcome": self.outcome,
        }

    @classmethod
    def from_wire(cls, m: dict[str, Any]) -> Intervention:
        return _from_wire(cls, _intervention_values, m)


class Delegation(_HotMessage, tag="delegation"):
    """The manager's answer to one non-terminal event: who drives from now on."""

    TYPE: ClassVar[str] = "delegation"

    sim_id: _Text
    episode: _Count
    seq: _Count
    driver: _NonEmpty
    manager_id: _Text
    protocol: Literal[1] = PROTOCOL_VERSION

    def _validate(self) -> None:
        _apply(self, _delegation_values(_struct_dict(self)))

    def to_wire(self) -> dict[str, Any]:
        return {
            "protocol": PROTOCOL_VERSION,
            "type": "delegation",
            "sim_id": self.sim_id,
            "episode": self.episode,
            "seq": self.seq,
            "driver": self.driver,
            "manager_id": self.manager_id,
        }

    @classmethod
    def from_wire(cls, m: dict[str, Any]) -> Delegation:
        return _from_wire(cls, _delegation_values, m)

    @classmethod
    def answer(cls, event: Intervention, driver: str, manager_id: str) -> Delegation:
        """The delegation that answers ``event``: echoes its sim id, episode and seq."""
        return cls(event.sim_id, event.episode, event.seq, driver, manager_id)


@dataclass(frozen=True)
class ErrorMessage:
    """A report that a received message was rejected, sent back so the peer can see why.

    ``target`` (an addition to the lead's design) is the id of the peer whose message was
    rejected, when known, so a peer can pick the errors about itself out of a shared key.
    Error messages are read whatever their ``protocol`` version: these fields are frozen
    across versions, so two peers of different versions can always explain themselves.
    """

    TYPE: ClassVar[str] = "error"

    sender: str
    code: str
    message: str
    episode: int | None = None
    seq: int | None = None
    target: str | None = None

    def __post_init__(self) -> None:
        self.__dict__.update(_error_values(self.__dict__))

    def to_wire(self) -> dict[str, Any]:
        return {
            "protocol": PROTOCOL_VERSION,
            "type": "error",
            "sender": self.sender,
            "code": self.code,
            "message": self.message,
            "episode": self.episode,
            "seq": self.seq,
            "target": self.target,
        }

    @classmethod
    def from_wire(cls, m: dict[str, Any]) -> ErrorMessage:
        return _from_wire(cls, _error_values, m)

    def encode(self) -> bytes:
        return _packb(self.to_wire())

    def replace(self, **changes: Any) -> ErrorMessage:
        """A copy with some fields changed (validated like a new message)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_exception(
        cls, sender: str, exc: ProtocolError, target: str | None = None
    ) -> ErrorMessage:
        """The error message that reports a rejection to the peer."""
        return cls(sender, exc.code, exc.message, exc.episode, exc.seq, target)


Message: TypeAlias = Hello | Intervention | Delegation | ErrorMessage

_BY_TYPE: Final[dict[str, Any]] = {
    "hello": Hello,
    "intervention": Intervention,
    "delegation": Delegation,
    "error": ErrorMessage,
}
#: Every message type of this version.
MESSAGE_TYPES: Final = tuple(_BY_TYPE)


def _context(m: dict[str, Any]) -> tuple[int | None, int | None]:
    """Best-effort (episode, seq) of a rejected message, for the error report."""
    ep, seq = m.get("episode"), m.get("seq")
    ok_ep = type(ep) is int and 0 <= ep <= INT64_MAX
    ok_seq = type(seq) is int and 0 <= seq <= INT64_MAX
    return (ep if ok_ep else None, seq if ok_seq else None)  # type: ignore[return-value]


# --- encode / decode ----------------------------------------------------------------------------


def encode(message: Message) -> bytes:
    """The wire bytes of a message (already valid: it was validated when built)."""
    return message.encode()


def unpack(data: bytes | bytearray | memoryview) -> dict[str, Any]:
    """Bounded msgpack unpacking plus the envelope checks (map, ``protocol``, ``type``).

    Returns the raw map; the ``type`` is known and the version is ours (or it is an error
    message, which is read at any version).
    """
    size = len(data)
    if size > MAX_PAYLOAD_BYTES:
        raise ProtocolError(
            OVERSIZED, f"payload of {size} bytes exceeds the limit of {MAX_PAYLOAD_BYTES} bytes"
        )
    try:
        m = _unpackb(data, **_UNPACK_KW)
    except Exception as exc:  # msgpack raises several ValueError subclasses, and more
        detail = " ".join(str(exc).split())[:80] or type(exc).__name__
        raise ProtocolError(MALFORMED, f"not one msgpack document: {detail}") from None
    if type(m) is not dict:
        raise ProtocolError(MALFORMED, f"top level is {_tname(m)}, expected a map")
    mtype = m.get("type")
    version = m.get("protocol")
    if version != PROTOCOL_VERSION or type(version) is not int:
        if mtype == "error" and "protocol" in m:
            return m  # errors are readable across versions (ErrorMessage docstring)
        if "protocol" not in m:
            raise ProtocolError(VERSION, "missing field 'protocol' (the protocol version)")
        if type(version) is not int:
            raise ProtocolError(
                VERSION, f"protocol version must be an int, got {_tname(version)} {_show(version)}"
            )
        raise ProtocolError(
            VERSION,
            f"protocol version {version} received, this side speaks {PROTOCOL_VERSION}",
            episode=_context(m)[0],
            seq=_context(m)[1],
        )
    if type(mtype) is not str or mtype not in _BY_TYPE:
        if "type" not in m:
            raise ProtocolError(UNKNOWN_TYPE, "missing field 'type'")
        raise ProtocolError(
            UNKNOWN_TYPE,
            f"unknown message type {_show(mtype)}, expected one of {list(MESSAGE_TYPES)}",
        )
    return m


def decode(data: bytes | bytearray | memoryview) -> Message:
    """Decode and validate any message. Raises only :class:`ProtocolError`."""
    m = unpack(data)
    return _BY_TYPE[m["type"]].from_wire(m)


def _decode_as(data: bytes | bytearray | memoryview, cls: Any) -> Any:
    m = unpack(data)
    if m["type"] != cls.TYPE:
        episode, seq = _context(m)
        raise ProtocolError(
            UNKNOWN_TYPE,
            f"expected a {cls.TYPE!r} message here, got {m['type']!r}",
            episode=episode,
            seq=seq,
        )
    return cls.from_wire(m)


def decode_hello(data: bytes | bytearray | memoryview) -> Hello:
    """Decode a message that must be a hello (another type: code ``unknown_type``)."""
    return _decode_as(data, Hello)


# --- the fast path of the two hot messages -----------------------------------------------------
# msgspec decodes straight into Intervention / Delegation: the annotations are the per-field
# checks, run in compiled code, and no Python runs until the cross-field rules below. A message
# takes this path only when its first byte is a fixmap header with exactly this version's number
# of keys: with unknown keys forbidden, every field is then present and checked (a map that
# repeats a key is outside the contract, README.md "Encoding"). Whatever fails, the general path
# decides and words the error.

_FIXMAP: Final = 0x80
_IV_HEADER: Final = _FIXMAP | (len(Intervention.__struct_fields__) + 1)  # + the "type" tag
_DG_HEADER: Final = _FIXMAP | (len(Delegation.__struct_fields__) + 1)
_IV_DECODE: Final = msgspec.msgpack.Decoder(Intervention).decode
_DG_DECODE: Final = msgspec.msgpack.Decoder(Delegation).decode
_MsgspecError: Final = msgspec.MsgspecError


def decode_intervention(data: bytes | bytearray | memoryview) -> Intervention:
    """Decode a message that must be an intervention (another type: ``unknown_type``); the
    hot path of every manager."""
    if 0 < len(data) <= MAX_PAYLOAD_BYTES and data[0] == _IV_HEADER:
        try:
            ev = _IV_DECODE(data)
        except _MsgspecError:
            ev = None
        if ev is not None:
            # The cross-field rules of _intervention_values.
            cues = ev.cues
            outcome = ev.outcome
            if (
                ev.sim_id in _SAFE_IDS
                and ("start" in cues) == (ev.seq == 0)
                and (len(cues) < 2 or len(set(cues)) == len(cues))
                and (
                    (outcome is not None and (outcome == "aborted" or outcome in cues))
                    if ev.terminal
                    else (outcome is None and _TERMINAL_CUE_SET.isdisjoint(cues))
                )
            ):
                return ev
    return _decode_as(data, Intervention)


def decode_delegation(data: bytes | bytearray | memoryview) -> Delegation:
    """Decode a message that must be a delegation (another type: ``unknown_type``); the hot
    path of every simulator."""
    if 0 < len(data) <= MAX_PAYLOAD_BYTES and data[0] == _DG_HEADER:
        try:
            d = _DG_DECODE(data)
        except _MsgspecError:
            d = None
        if d is not None and d.sim_id in _SAFE_IDS and d.manager_id in _SAFE_IDS:
            return d
    return _decode_as(data, Delegation)


def decode_error(data: bytes | bytearray | memoryview) -> ErrorMessage:
    """Decode an error message, whatever its protocol version (see :class:`ErrorMessage`)."""
    return _decode_as(data, ErrorMessage)


# --- checks that need the simulator's hello -------------------------------------------------------


def check_event_against_hello(event: Intervention, hello: Hello) -> None:
    """The rules an event must follow given its simulator's hello (code ``field``).

    Separate from ``__post_init__`` because a message on its own cannot know them.
    """
    where = {"episode": event.episode, "seq": event.seq}
    if event.sim_id != hello.sim_id:
        raise ProtocolError(
            FIELD,
            f"intervention.sim_id: {event.sim_id!r} does not match the hello's {hello.sim_id!r}",
            **where,
        )
    if len(event.obs) != len(hello.obs_names):
        raise ProtocolError(
            FIELD,
            f"intervention.obs: {len(event.obs)} value(s), the hello declares "
            f"{len(hello.obs_names)} obs_names",
            **where,
        )
    if event.driver is not None and event.driver not in hello.drivers:
        raise ProtocolError(
            FIELD,
            f"intervention.driver: {_show(event.driver)} is not one of {list(hello.drivers)}",
            **where,
        )
    if event.task not in hello.tasks:
        raise ProtocolError(
            FIELD, f"intervention.task: {_show(event.task)} not in {list(hello.tasks)}", **where
        )
    if len(event.cues) and not set(event.cues).issubset(hello.cues):
        extra = sorted(set(event.cues) - set(hello.cues))
        raise ProtocolError(
            FIELD, f"intervention.cues: {extra} not in the hello's cues {list(hello.cues)}", **where
        )


def check_delegation_against_hello(delegation: Delegation, hello: Hello) -> None:
    """A delegation must name this simulator and one of its drivers (code ``field``)."""
    where = {"episode": delegation.episode, "seq": delegation.seq}
    if delegation.sim_id != hello.sim_id:
        raise ProtocolError(
            FIELD,
            f"delegation.sim_id: {delegation.sim_id!r} is not this simulator ({hello.sim_id!r})",
            **where,
        )
    if delegation.driver not in hello.drivers:
        raise ProtocolError(
            FIELD,
            f"delegation.driver: {_show(delegation.driver)} is not one of {list(hello.drivers)}",
            **where,
        )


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
) -> Hello:
    """Keyword-only construction of a hello with the usual defaults."""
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
    )


__all__ = [
    "ASKING_RULES",
    "CUES",
    "MAX_PAYLOAD_BYTES",
    "MESSAGE_TYPES",
    "OUTCOMES",
    "TERMINAL_CUES",
    "Delegation",
    "ErrorMessage",
    "Hello",
    "Intervention",
    "Message",
    "check_delegation_against_hello",
    "check_event_against_hello",
    "decode",
    "decode_delegation",
    "decode_error",
    "decode_hello",
    "decode_intervention",
    "encode",
    "make_hello",
    "unpack",
]

"""Bytes to messages and back, and the one translation of every decoding failure into the
protocol's error codes (README.md, "Errors").

Decoding runs msgspec's compiled decoder for the expected type (every field's type, range and
length, from the annotations in ``protocol/messages.py``), then the message's ``_check``. Only
when that fails is the payload unpacked a second time, by msgpack with hard bounds, to say *why*
with the right code: ``malformed`` (not one bounded msgpack map), ``version``, ``unknown_type``,
or ``field`` (msgspec's own account of the field, reworded in msgpack's type names). Every
failure, whatever the input bytes, is a :class:`~protocol.errors.ProtocolError`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any, Final

import msgpack
import msgspec

from protocol.errors import FIELD, MALFORMED, OVERSIZED, UNKNOWN_TYPE, VERSION, ProtocolError
from protocol.keys import MAX_ID_LEN
from protocol.messages import (
    INT64_MAX,
    MAX_ARRAY_LEN,
    MAX_MAP_LEN,
    MAX_PAYLOAD_BYTES,
    MAX_STR_LEN,
    MESSAGE_CLASSES,
    MESSAGE_TYPES,
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
    Message,
    MessageBase,
    pack,
    show,
)
from protocol.version import PROTOCOL_VERSION

Bytes = bytes | bytearray | memoryview

#: The bounds of the explaining unpacker (README.md, "Encoding").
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
_MsgspecError: Final = msgspec.MsgspecError


def encode(message: Message) -> bytes:
    """The wire bytes of a message (already valid: it was validated when built)."""
    return pack(message)


def _decoder(cls: Any, expected: str | None) -> Any:
    """The decode function of one message type (``cls`` a union: any type): size bound,
    msgspec's compiled decoder, then the message's own rules. One flat frame per message."""
    decode_msg = msgspec.msgpack.Decoder(cls).decode
    if isinstance(cls, type) and cls._check is MessageBase._check:  # no rules beyond the fields
        check: Any = None
    else:
        check = True

    def decode(data: Bytes) -> Any:
        size = len(data)
        if size > MAX_PAYLOAD_BYTES:
            raise ProtocolError(
                OVERSIZED, f"payload of {size} bytes exceeds the limit of {MAX_PAYLOAD_BYTES} bytes"
            )
        try:
            msg = decode_msg(data)
        except _MsgspecError as exc:
            raise explain(data, exc, expected) from None
        if check is not None:
            msg._check()
        return msg

    return decode


#: Decode and validate any message. Raises only :class:`ProtocolError`.
decode: Callable[[Bytes], Message] = _decoder(
    Hello | Intervention | Delegation | ErrorMessage, None
)
#: Decode a message that must be a hello (another type: code ``unknown_type``).
decode_hello: Callable[[Bytes], Hello] = _decoder(Hello, "hello")
#: Decode a message that must be an intervention: the hot path of every manager.
decode_intervention: Callable[[Bytes], Intervention] = _decoder(Intervention, "intervention")
#: Decode a message that must be a delegation: the hot path of every simulator.
decode_delegation: Callable[[Bytes], Delegation] = _decoder(Delegation, "delegation")
#: Decode an error message, whatever its protocol version (see :class:`ErrorMessage`).
decode_error: Callable[[Bytes], ErrorMessage] = _decoder(ErrorMessage, "error")
_BY_CLASS: Final = {
    Hello: decode_hello,
    Intervention: decode_intervention,
    Delegation: decode_delegation,
    ErrorMessage: decode_error,
}


def revalidate(draft: Message) -> Message:
    """A message built in Python, validated as a receiver would: encoded, then decoded (which
    also normalises it: arrays to tuples, integer floats to floats, its own ``onsets``)."""
    try:
        data = pack(draft)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProtocolError(FIELD, f"{draft.TYPE}: cannot be encoded: {exc}") from None
    return _BY_CLASS[type(draft)](data)


def unpack(data: Bytes) -> dict[str, Any]:
    """Bounded msgpack unpacking plus the envelope checks (map, ``protocol``, ``type``); the raw
    map of a message whose envelope is sound (an error message's at any version)."""
    try:
        m = msgpack.unpackb(data, **_UNPACK_KW)
    except Exception as exc:  # msgpack raises several ValueError subclasses, and more
        detail = " ".join(str(exc).split())[:80] or type(exc).__name__
        raise ProtocolError(MALFORMED, f"not one msgpack document: {detail}") from None
    if type(m) is not dict:
        raise ProtocolError(MALFORMED, f"top level is {_tname(m)}, expected a map")
    mtype, version = m.get("type"), m.get("protocol")
    if version != PROTOCOL_VERSION or type(version) is not int:
        if mtype == "error" and "protocol" in m:
            return m  # errors are readable across versions (ErrorMessage docstring)
        if "protocol" not in m:
            raise ProtocolError(VERSION, "missing field 'protocol' (the protocol version)")
        if type(version) is not int:
            raise ProtocolError(
                VERSION, f"protocol version must be an int, got {_tname(version)} {show(version)}"
            )
        raise ProtocolError(
            VERSION,
            f"protocol version {version} received, this side speaks {PROTOCOL_VERSION}",
            **_context(m),
        )
    if type(mtype) is not str or mtype not in MESSAGE_CLASSES:
        if "type" not in m:
            raise ProtocolError(UNKNOWN_TYPE, "missing field 'type'")
        raise ProtocolError(
            UNKNOWN_TYPE,
            f"unknown message type {show(mtype)}, expected one of {list(MESSAGE_TYPES)}",
        )
    return m


def peek(data: Bytes, name: str) -> str | None:
    """A str field of a payload that may be invalid (who sent a rejected delegation); best
    effort, never raises."""
    try:
        m = msgpack.unpackb(data, **_UNPACK_KW) if len(data) <= MAX_PAYLOAD_BYTES else None
        value = m.get(name) if type(m) is dict else None
        return value if type(value) is str and len(value) <= MAX_ID_LEN else None
    except Exception:
        return None


# --- the translation of a decoding failure -------------------------------------------------------

#: msgspec's names for msgpack's types, and the names this protocol's documents use.
_MSGPACK_NAMES: Final = {"object": "map", "null": "nil", "array": "array"}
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
_MISSING: Final = re.compile(r"Object missing required field `([^`]*)`(?: - at `(\$[^`]*)`)?")
_AT: Final = re.compile(r"(.*?)(?: - at (`key` in )?`(\$[^`]*)`)?")
_GOT: Final = re.compile(r", got `[^`]*`$")
_TICKED: Final = re.compile(r"`([^`]*)`")
_STEP: Final = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]|\[\.\.\.\]")


def explain(data: Bytes, exc: Exception, expected: str | None) -> ProtocolError:
    """Why msgspec refused ``data``, as the protocol's error: the envelope first (so a message
    of another version is a ``version`` error even if its fields changed too), then the
    field msgspec named."""
    m = unpack(data)
    mtype = m["type"]
    if expected is not None and mtype != expected:
        return ProtocolError(
            UNKNOWN_TYPE, f"expected a {expected!r} message here, got {mtype!r}", **_context(m)
        )
    if not isinstance(exc, msgspec.ValidationError):  # e.g. trailing bytes after a sound map
        detail = " ".join(str(exc).split())[:80]
        return ProtocolError(MALFORMED, f"not one msgpack document: {detail}")
    return ProtocolError(FIELD, _field_problem(mtype, str(exc), m), **_context(m))


def _field_problem(mtype: str, text: str, m: dict[str, Any]) -> str:
    """``Expected `int` >= 0 - at `$.episode``` -> ``intervention.episode: expected int >= 0,
    got int -1``; msgspec's account, in msgpack's type names, with the value found."""
    missing = _MISSING.fullmatch(text)
    if missing:
        name, parent = missing.groups()
        return f"{mtype}{(parent or '$')[1:]}.{name}: missing (required field)"
    what, key_of, path = _AT.fullmatch(text).groups()  # type: ignore[union-attr]
    what = _TICKED.sub(lambda g: _msgpack_names(g[1]), _GOT.sub("", what))
    what = what[:1].lower() + what[1:]
    where = mtype + (path or "$")[1:]
    if what.startswith("invalid enum value"):
        value = what[len("invalid enum value ") :]
        choices = _choices(MESSAGE_CLASSES[mtype], path or "$", bool(key_of))
        return f"{where}: {'a key: ' if key_of else ''}unknown value {value}, expected one of {choices}"
    if key_of:
        return f"{where}: a key: {what}"
    found, value = _lookup(m, path or "$")
    return f"{where}: {what}, got {_tname(value)} {show(value)}" if found else f"{where}: {what}"


def _msgpack_names(types: str) -> str:
    return " | ".join(_MSGPACK_NAMES.get(t, t) for t in types.split(" | "))


def _choices(cls: type, path: str, key: bool) -> list[Any]:
    """The values a Literal field allows, found by following a msgspec path in the schema."""
    info: Any = msgspec.inspect.type_info(cls)
    for name, _index in (g.groups() for g in _STEP.finditer(path)):
        if name:
            info = next(f.type for f in info.fields if f.encode_name == name)
        else:  # an array item, or a map value
            info = getattr(info, "item_type", None) or info.value_type
        info = _unwrap(info)
    if key:
        info = _unwrap(info.key_type)
    return list(getattr(info, "values", ()))


def _unwrap(info: Any) -> Any:
    """Through constraints (``Annotated``) and ``X | None`` to the type that holds values."""
    while True:
        if isinstance(info, msgspec.inspect.Metadata):
            info = info.type
        elif isinstance(info, msgspec.inspect.UnionType):
            info = next(t for t in info.types if not isinstance(t, msgspec.inspect.NoneType))
        else:
            return info


def _lookup(m: Any, path: str) -> tuple[bool, Any]:
    """The value at a msgspec path (``$.obs[3]``) in the unpacked map, if it can be found."""
    value = m
    for name, index in (g.groups() for g in _STEP.finditer(path)):
        try:
            value = value[name] if name else value[int(index)] if index else None
        except (KeyError, IndexError, TypeError):
            return False, None
        if not name and not index:
            return False, None
    return True, value


def _tname(value: object) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _context(m: dict[str, Any]) -> dict[str, int | None]:
    """Best-effort episode and seq of a rejected message, for the error report."""
    return {
        k: v if type(v := m.get(k)) is int and 0 <= v <= INT64_MAX else None
        for k in ("episode", "seq")
    }


__all__ = [
    "decode",
    "decode_delegation",
    "decode_error",
    "decode_hello",
    "decode_intervention",
    "encode",
    "explain",
    "peek",
    "revalidate",
    "unpack",
]

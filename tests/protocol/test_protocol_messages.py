"""Messages: round trips, normalisation, and every kind of rejection (code + one-line message)."""

from __future__ import annotations

import dataclasses
import math
import pickle
import re

import msgpack
import pytest
from protocol_testlib import make_event, make_test_hello

from protocol.codec import (
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
    encode,
)
from protocol.errors import CODES, ProtocolError
from protocol.fit import check_delegation_against_hello, check_event_against_hello
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
)
from protocol.version import PROTOCOL_VERSION
from protocol.vocabulary import CUES

HELLO = make_test_hello()
EVENT = make_event(3)
START = make_event(0)
TERMINAL = make_event(9, terminal=True, outcome="collision")
DELEGATION = Delegation.answer(EVENT, "human", "mgr-1")
ERROR = ErrorMessage("sim-a", "field", "delegation.driver: bad", 0, 3, "mgr-1")
ALL = [HELLO, EVENT, START, TERMINAL, DELEGATION, ERROR]


def wire(msg: object, /, **changes: object) -> bytes:
    """The message's wire map with some fields changed (or removed, with a _DEL value)."""
    m = msg.to_wire()  # type: ignore[attr-defined]
    for key, value in changes.items():
        if value is _DEL:
            m.pop(key)
        else:
            m[key] = value
    return msgpack.packb(m)


_DEL = object()


def rejects(data: bytes, code: str, *fragments: str, decoder=decode) -> ProtocolError:
    with pytest.raises(ProtocolError) as info:
        decoder(data)
    err = info.value
    assert err.code == code, err
    assert err.code in CODES
    assert "\n" not in str(err) and "\r" not in str(err)
    for fragment in fragments:
        assert fragment in err.message, (fragment, err.message)
    return err


# --- round trips ------------------------------------------------------------------------------


@pytest.mark.parametrize("message", ALL, ids=lambda m: type(m).__name__)
def test_round_trip(message: object) -> None:
    data = encode(message)  # type: ignore[arg-type]
    assert decode(data) == message
    assert message.encode() == data  # type: ignore[attr-defined]
    m = msgpack.unpackb(data)
    assert m["protocol"] == PROTOCOL_VERSION and m["type"] == message.TYPE  # type: ignore[attr-defined]


def test_typed_decoders() -> None:
    assert decode_hello(HELLO.encode()) == HELLO
    assert decode_intervention(EVENT.encode()) == EVENT
    assert decode_intervention(TERMINAL.encode()) == TERMINAL
    assert decode_delegation(DELEGATION.encode()) == DELEGATION
    assert decode_error(ERROR.encode()) == ERROR


def test_wire_map_is_plain_msgpack_with_string_keys() -> None:
    m = msgpack.unpackb(EVENT.encode())
    assert all(isinstance(k, str) for k in m)
    assert m["obs"] == list(EVENT.obs) and m["onsets"] == {"speed": 1}
    assert m["driver"] == "ai" and m["outcome"] is None and m["terminal"] is False
    assert set(m) == {"protocol", "type"} | set(field_names(Intervention))


def test_typical_intervention_size() -> None:
    event = make_event(5, n_obs=40)
    assert 300 < len(event.encode()) < 700


def test_construction_normalises() -> None:
    ev = Intervention(
        "sim-a", 0, 1, "left", 1, 2, 3, ["speed"], {"speed": 1}, "ai", [1, 2.5, 3], False, None
    )
    assert ev.t == 3.0 and type(ev.t) is float
    assert ev.obs == (1.0, 2.5, 3.0) and all(type(x) is float for x in ev.obs)
    assert ev.cues == ("speed",)
    h = Hello("s", "t", ["a"], ["left"], ["speed"], [], [], "on_onset", 1)
    assert h.drivers == ("a",) and h.reply_timeout_s == 1.0


def test_objects_are_frozen_and_own_their_onsets() -> None:
    onsets = {"speed": 1}
    ev = EVENT.replace(onsets=onsets)
    onsets["speed"] = 99
    assert ev.onsets == {"speed": 1}
    with pytest.raises(AttributeError):  # frozen
        ev.seq = 4  # type: ignore[misc]


def test_construction_validates_like_decoding() -> None:
    with pytest.raises(ProtocolError, match=r"intervention\.obs"):
        EVENT.replace(obs=(1.0, "x", 2.0))
    with pytest.raises(ProtocolError, match=r"delegation\.manager_id"):
        Delegation("sim-a", 0, 1, "ai", "bad id/with slash")


def test_ints_accepted_in_float_fields_on_the_wire() -> None:
    # Some encoders (JavaScript's) pack 2.0 as the integer 2.
    ev = decode_intervention(wire(EVENT, t=2, obs=[1, 2, 3]))
    assert ev.t == 2.0 and ev.obs == (1.0, 2.0, 3.0)
    assert all(type(x) is float for x in ev.obs)
    assert decode_hello(wire(HELLO, reply_timeout_s=3)).reply_timeout_s == 3.0


def test_unknown_extra_fields_are_ignored() -> None:
    assert decode(wire(EVENT, future_field={"x": 1}, another=[1, 2])) == EVENT
    assert decode(wire(DELEGATION, confidence=0.9)) == DELEGATION


def test_float32_and_seed_ranges() -> None:
    m = EVENT.to_wire()
    data = msgpack.packb(m, use_single_float=True)
    assert decode_intervention(data).obs == pytest.approx(EVENT.obs)
    assert decode_intervention(wire(EVENT, seed=2**64 - 1)).seed == 2**64 - 1
    assert decode_intervention(wire(EVENT, seed=-(2**63))).seed == -(2**63)


# --- envelope rejections ----------------------------------------------------------------------


def test_wrong_version_names_both() -> None:
    err = rejects(wire(DELEGATION, protocol=2), "version")
    assert err.message == f"protocol version 2 received, this side speaks {PROTOCOL_VERSION}"
    assert (err.episode, err.seq) == (DELEGATION.episode, DELEGATION.seq)
    rejects(wire(EVENT, protocol=0), "version", "version 0 received", "speaks 1")


@pytest.mark.parametrize("bad", ["1", 1.0, True, None, [1]])
def test_version_must_be_an_int(bad: object) -> None:
    rejects(wire(EVENT, protocol=bad), "version", "protocol version must be an int")


def test_missing_version() -> None:
    rejects(wire(EVENT, protocol=_DEL), "version", "missing field 'protocol'")


def test_unknown_and_missing_type() -> None:
    rejects(wire(EVENT, type="reward"), "unknown_type", "'reward'", "intervention")
    rejects(wire(EVENT, type=_DEL), "unknown_type", "missing field 'type'")
    rejects(wire(EVENT, type={"a": 1}), "unknown_type")


def test_typed_decoder_rejects_another_type() -> None:
    err = rejects(
        HELLO.encode(), "unknown_type", "'delegation'", "'hello'", decoder=decode_delegation
    )
    assert "expected a 'delegation' message" in err.message
    rejects(DELEGATION.encode(), "unknown_type", decoder=decode_intervention)


def test_oversized_rejected_before_unpacking() -> None:
    data = b"\x00" * (MAX_PAYLOAD_BYTES + 1)
    rejects(data, "oversized", str(MAX_PAYLOAD_BYTES + 1), str(MAX_PAYLOAD_BYTES))
    rejects(data, "oversized", decoder=decode_intervention)
    rejects(data, "oversized", decoder=decode_delegation)


def test_large_but_legal_obs_accepted() -> None:
    ev = make_event(1, n_obs=20_000)
    assert len(ev.encode()) < MAX_PAYLOAD_BYTES
    assert decode_intervention(ev.encode()) == ev


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\xc1",
        b"\xff\xfe\xfd",
        b"\x92\x01",
        b"\x81\xa1a",
        b"hello world",
        b"\xdd\xff\xff\xff\xff",
    ],
)
def test_garbage_is_malformed(data: bytes) -> None:
    rejects(data, "malformed", "msgpack")


def test_trailing_bytes_are_malformed() -> None:
    rejects(EVENT.encode() + b"\x00", "malformed")


def test_truncated_messages_are_rejected() -> None:
    for message in ALL:
        data = encode(message)  # type: ignore[arg-type]
        for cut in range(len(data)):
            with pytest.raises(ProtocolError) as info:
                decode(data[:cut])
            assert info.value.code in ("malformed",)


@pytest.mark.parametrize("top", [[1, 2], 7, "intervention", None, 1.5, b"bytes"])
def test_non_map_top_level(top: object) -> None:
    rejects(msgpack.packb(top), "malformed", "expected a map")


def test_non_string_map_keys() -> None:
    rejects(msgpack.packb({1: 2}), "malformed")
    rejects(b"\x81\x91\x01\x02", "malformed")  # an array as a key


def test_hostile_nesting_and_lengths() -> None:
    rejects(b"\x91" * 100_000, "malformed")
    rejects(b"\xdf\xff\xff\xff\xff", "malformed")  # a map claiming 4 billion entries
    rejects(msgpack.packb({"protocol": 1, "type": "x" * 70_000}), "malformed")
    rejects(b"\xd6\xff\x00\x00\x00\x00", "malformed")  # an ext (timestamp) value


def test_invalid_utf8_is_malformed() -> None:
    rejects(b"\x81\xa2\xff\xfe\x01", "malformed")


# --- field rejections -------------------------------------------------------------------------


def field_names(cls: type) -> list[str]:
    """A message's data fields (the version field is tested apart)."""
    names = getattr(cls, "__struct_fields__", None) or [f.name for f in dataclasses.fields(cls)]
    return [n for n in names if n != "protocol"]


EVENT_FIELDS = field_names(Intervention)


@pytest.mark.parametrize(
    ("message", "name"),
    [(EVENT, f) for f in EVENT_FIELDS]
    + [(DELEGATION, f) for f in field_names(Delegation)]
    + [(HELLO, f) for f in field_names(Hello)]
    + [(ERROR, f) for f in ("sender", "code", "message")],
)
def test_missing_field(message: object, name: str) -> None:
    err = rejects(wire(message, **{name: _DEL}), "field", name, "missing")
    assert err.message.startswith(f"{message.TYPE}.{name}")  # type: ignore[attr-defined]


BAD_EVENT_VALUES = [
    ("sim_id", 5, "expected str, got int 5"),
    ("sim_id", "has/slash", "str matching"),
    ("sim_id", "", "expected str of length >= 1"),
    ("sim_id", "*", "str matching"),
    ("episode", -1, "int >= 0"),
    ("episode", 1.0, "expected int, got float 1.0"),
    ("episode", True, "got bool"),
    ("episode", 2**63, "expected int <= 9223372036854775807"),
    ("seed", "7", "int"),
    ("task", "", "expected str of length >= 1"),
    ("task", None, "got nil"),
    ("seq", "3", "got str"),
    ("step", -5, "int >= 0"),
    ("t", "0.5", "expected float, got str"),
    ("t", -0.1, "float >= 0"),
    ("t", math.nan, "got float nan"),
    ("t", math.inf, "finite float"),
    ("t", None, "got nil"),
    ("cues", "speed", "expected array, got str"),
    ("cues", ["speed", "warp"], "cues[1]: unknown value 'warp', expected one of"),
    ("cues", ["speed", "speed"], "unique"),
    ("cues", [1], "expected str"),
    ("cues", [{"a": 1}], "expected str"),
    ("onsets", ["speed"], "expected map, got array"),
    ("onsets", {"warp": 1}, "a key: unknown value 'warp'"),
    ("onsets", {"speed": -1}, "onsets[...]: expected int >= 0"),
    ("onsets", {"speed": 1.0}, "onsets[...]: expected int"),
    ("onsets", {"speed": True}, "onsets[...]: expected int"),
    ("driver", "", "expected str of length >= 1"),
    ("driver", 3, "expected str | nil, got int 3"),
    ("obs", [1.0, "x"], "intervention.obs[1]"),
    ("obs", [1.0, None], "got nil"),
    ("obs", [True, 1.0], "intervention.obs[0]"),
    ("obs", [1.0, 2.0, [3.0]], "intervention.obs[2]"),
    ("obs", [1.0, math.nan, 3.0], "intervention.obs[1]"),
    ("obs", [1.0, 2.0, -math.inf], "intervention.obs[2]"),
    ("obs", {"a": 1.0}, "expected array, got map"),
    ("obs", 1.0, "expected array, got float"),
    ("terminal", 0, "bool"),
    ("terminal", None, "bool"),
    ("outcome", "goal", "expected nil (not terminal)"),
]


@pytest.mark.parametrize(("name", "value", "fragment"), BAD_EVENT_VALUES)
def test_bad_event_field(name: str, value: object, fragment: str) -> None:
    err = rejects(wire(EVENT, **{name: value}), "field", f"intervention.{name}", fragment)
    if name not in ("episode", "seq"):  # the error says which exchange it concerns
        assert (err.episode, err.seq) == (EVENT.episode, EVENT.seq)
    # The same value is refused at construction, so a sender fails early too.
    if name != "obs" or not isinstance(value, dict):
        with pytest.raises(ProtocolError):
            EVENT.replace(**{name: value})


def test_obs_sum_overflow_is_not_a_false_alarm() -> None:
    ev = decode_intervention(wire(EVENT, obs=[1e308, 1e308, 1e308]))
    assert ev.obs == (1e308, 1e308, 1e308)


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"terminal": True}, "intervention.outcome"),  # terminal without outcome
        ({"terminal": True, "outcome": "crash"}, "intervention.outcome"),
        ({"terminal": True, "outcome": 3}, "intervention.outcome"),
        ({"outcome": "aborted"}, "not terminal"),  # outcome without terminal
        ({"terminal": True, "outcome": "goal", "cues": ["speed"]}, "cue 'goal' missing"),
        ({"cues": ["collision"], "onsets": {}}, "only allowed in a terminal event"),
        ({"cues": ["goal"]}, "only allowed in a terminal event"),
        ({"cues": ["start"]}, "'start' must be present exactly when seq == 0"),
        ({"seq": 0}, "'start' must be present exactly when seq == 0"),
    ],
)
def test_inconsistent_event(changes: dict, fragment: str) -> None:
    rejects(wire(EVENT, **changes), "field", fragment)


def test_legal_event_shapes() -> None:
    for ev in (
        make_event(0),
        make_event(4, terminal=True, outcome="goal"),
        make_event(4, terminal=True, outcome="timeout"),
        make_event(4, terminal=True, outcome="aborted"),
        TERMINAL.replace(cues=("collision", "proximity", "speed")),
    ):
        assert decode_intervention(ev.encode()) == ev


BAD_DELEGATION_VALUES = [
    ("sim_id", "a b", "str matching"),
    ("episode", -3, "int >= 0"),
    ("seq", None, "got nil"),
    ("driver", "", "expected str of length >= 1"),
    ("driver", ["ai"], "expected str, got array"),
    ("manager_id", "@admin", "str matching"),
    ("manager_id", 17, "expected str, got int 17"),
]


@pytest.mark.parametrize(("name", "value", "fragment"), BAD_DELEGATION_VALUES)
def test_bad_delegation_field(name: str, value: object, fragment: str) -> None:
    rejects(wire(DELEGATION, **{name: value}), "field", f"delegation.{name}", fragment)
    rejects(wire(DELEGATION, **{name: value}), "field", decoder=decode_delegation)


BAD_HELLO_VALUES = [
    ("sim_id", "x/y", "str matching"),
    ("team", 1, "str"),
    ("drivers", [], "expected array of length >= 1"),
    ("drivers", ["a", "a"], "unique"),
    ("drivers", ["a", ""], "hello.drivers[1]"),
    ("drivers", "ai", "expected array, got str"),
    ("tasks", [], "expected array of length >= 1"),
    ("cues", ["speed", "warp"], "unknown value 'warp'"),
    ("obs_names", ["a", 1, "c"], "hello.obs_names[1]"),
    ("obs_units", ["m"], "same length"),
    ("asking_rule", "sometimes", "every_step"),
    ("reply_timeout_s", 0, "float > 0"),
    ("reply_timeout_s", -1.0, "float > 0"),
    ("reply_timeout_s", math.inf, "finite float"),
    ("reply_timeout_s", "1", "expected float, got str"),
]


@pytest.mark.parametrize(("name", "value", "fragment"), BAD_HELLO_VALUES)
def test_bad_hello_field(name: str, value: object, fragment: str) -> None:
    rejects(wire(HELLO, **{name: value}), "field", f"hello.{name}", fragment)


def test_bad_error_fields() -> None:
    rejects(wire(ERROR, code=5), "field", "error.code")
    rejects(wire(ERROR, episode=-1), "field", "error.episode")
    rejects(wire(ERROR, target=3), "field", "error.target")


def test_error_messages_are_read_across_versions() -> None:
    # A peer of version 7 must still be able to tell us why it rejected our message.
    data = msgpack.packb({**ERROR.to_wire(), "protocol": 7, "extra": 1})
    assert decode(data) == decode_error(data) == ERROR.replace(protocol=7)
    assert decode_error(data).protocol == 7  # the sender's version, kept
    minimal = msgpack.packb(
        {"protocol": 7, "type": "error", "sender": "x", "code": "c", "message": "m"}
    )
    assert decode_error(minimal) == ErrorMessage("x", "c", "m", protocol=7)


def test_error_message_from_exception() -> None:
    err = rejects(wire(DELEGATION, protocol=2), "version")
    msg = ErrorMessage.from_exception("sim-a", err, "mgr-1")
    assert (msg.code, msg.message, msg.episode, msg.seq, msg.target) == (
        "version",
        err.message,
        DELEGATION.episode,
        DELEGATION.seq,
        "mgr-1",
    )


def test_protocol_error_is_one_line_and_picklable() -> None:
    err = ProtocolError("field", "two\nlines\r\nhere", episode=1, seq=2)
    assert err.message == "two lines here" and str(err) == "field: two lines here"
    back = pickle.loads(pickle.dumps(err))
    assert (back.code, back.message, back.episode, back.seq) == ("field", err.message, 1, 2)
    assert isinstance(err, ValueError)


def test_long_bad_values_are_shortened() -> None:
    err = rejects(wire(EVENT, task=["x" * 5000]), "field", "intervention.task")
    assert len(err.message) < 200


# --- checks against the hello -----------------------------------------------------------------


def test_event_against_hello() -> None:
    check_event_against_hello(EVENT, HELLO)
    check_event_against_hello(START, HELLO)
    cases = [
        (EVENT.replace(obs=(1.0,)), "1 value(s), the hello declares 3"),
        (EVENT.replace(driver="robot"), "intervention.driver"),
        (EVENT.replace(task="u-turn"), "intervention.task"),
        (EVENT.replace(sim_id="sim-b"), "intervention.sim_id"),
    ]
    narrow = HELLO.replace(cues=("start", "speed"))
    cases.append((EVENT.replace(cues=("proximity",), onsets={}), "intervention.cues"))
    for event, fragment in cases[:-1]:
        with pytest.raises(ProtocolError, match=re.escape(fragment)):
            check_event_against_hello(event, HELLO)
    with pytest.raises(ProtocolError, match=r"intervention\.cues"):
        check_event_against_hello(cases[-1][0], narrow)


def test_delegation_against_hello() -> None:
    check_delegation_against_hello(DELEGATION, HELLO)
    with pytest.raises(ProtocolError, match=r"delegation\.driver"):
        check_delegation_against_hello(DELEGATION.replace(driver="x"), HELLO)
    with pytest.raises(ProtocolError, match=r"delegation\.sim_id"):
        check_delegation_against_hello(DELEGATION.replace(sim_id="b"), HELLO)


def test_cue_vocabulary() -> None:
    assert CUES == ("speed", "proximity", "collision", "start", "goal", "timeout")

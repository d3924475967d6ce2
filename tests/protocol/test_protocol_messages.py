"""Messages: round trips, normalisation, and every kind of rejection (code + one-line message)."""

from __future__ import annotations

import msgpack
import pytest
from protocol_testlib import (
    ALL,
    DEL,
    DELEGATION,
    ERROR,
    EVENT,
    HELLO,
    TERMINAL,
    make_event,
    rejects,
    wire,
)

from protocol.codec import (
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
    encode,
)
from protocol.errors import ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    Delegation,
    Hello,
    Intervention,
)
from protocol.version import PROTOCOL_VERSION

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
    assert set(m) == {"type", *Intervention.__struct_fields__}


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
    rejects(wire(EVENT, protocol=DEL), "version", "missing field 'protocol'")


def test_unknown_and_missing_type() -> None:
    rejects(wire(EVENT, type="reward"), "unknown_type", "'reward'", "intervention")
    rejects(wire(EVENT, type=DEL), "unknown_type", "missing field 'type'")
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

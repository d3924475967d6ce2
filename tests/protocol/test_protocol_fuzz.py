"""Fuzzing: whatever bytes arrive, decoding returns a message or raises ProtocolError, nothing else.

Also a property test: every valid event survives the round trip unchanged.
"""

from __future__ import annotations

import math

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from protocol_testlib import make_event, make_test_hello

from protocol.errors import CODES, ProtocolError
from protocol.messages import (
    CUES,
    Delegation,
    ErrorMessage,
    Intervention,
    decode,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
)

DECODERS = (decode, decode_intervention, decode_delegation, decode_hello, decode_error)
VALID = [
    make_test_hello().encode(),
    make_event(0).encode(),
    make_event(4).encode(),
    make_event(7, terminal=True, outcome="goal").encode(),
    Delegation("sim-a", 0, 4, "ai", "mgr").encode(),
    ErrorMessage("sim-a", "field", "x", 1, 2, "mgr").encode(),
]
# database=None: no .hypothesis directory is left in the working tree.
FUZZ = settings(
    max_examples=400, deadline=None, database=None, suppress_health_check=list(HealthCheck)
)


def only_protocol_errors(data: bytes) -> None:
    for decoder in DECODERS:
        try:
            decoder(data)
        except ProtocolError as exc:
            assert exc.code in CODES
            assert "\n" not in exc.message
        # Any other exception type propagates and fails the test.


@FUZZ
@given(st.binary(max_size=2048))
def test_arbitrary_bytes(data: bytes) -> None:
    only_protocol_errors(data)


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    data = bytearray(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(("flip", "insert", "delete", "truncate", "set")))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "set" and data:
            data[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete" and data:
            del data[pos : pos + draw(st.integers(1, 8))]
        elif op == "truncate":
            del data[pos:]
    return bytes(data)


@FUZZ
@given(mutated())
def test_mutated_valid_messages(data: bytes) -> None:
    only_protocol_errors(data)


# Arbitrary msgpack values, to reach the field validation rather than the unpacker.
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=10),
    st.sampled_from(CUES),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=20,
)


@st.composite
def corrupted_maps(draw: st.DrawFn) -> bytes:
    m = msgpack.unpackb(draw(st.sampled_from(VALID)))
    for key in draw(st.lists(st.sampled_from(sorted(m)), min_size=1, max_size=4)):
        if draw(st.booleans()):
            m[key] = draw(values)
        else:
            m.pop(key, None)
    if draw(st.booleans()):
        m[draw(st.text(max_size=8))] = draw(values)
    return msgpack.packb(m)


@FUZZ
@given(corrupted_maps())
def test_corrupted_fields(data: bytes) -> None:
    only_protocol_errors(data)


@FUZZ
@given(values)
def test_arbitrary_msgpack_documents(value: object) -> None:
    only_protocol_errors(msgpack.packb(value))


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def valid_events(draw: st.DrawFn) -> Intervention:
    seq = draw(st.integers(0, 2**63 - 1))
    terminal = draw(st.booleans())
    outcome = (
        draw(st.sampled_from(("goal", "collision", "timeout", "aborted"))) if terminal else None
    )
    cues = set(draw(st.sets(st.sampled_from(("speed", "proximity")))))
    if seq == 0:
        cues.add("start")
    if outcome and outcome != "aborted":
        cues.add(outcome)
    return Intervention(
        sim_id=draw(st.from_regex(r"[A-Za-z0-9_.\-]{1,12}", fullmatch=True)),
        episode=draw(st.integers(0, 2**63 - 1)),
        seed=draw(st.integers(-(2**63), 2**64 - 1)),
        task=draw(st.text(min_size=1, max_size=10)),
        seq=seq,
        step=draw(st.integers(0, 2**63 - 1)),
        t=draw(st.floats(min_value=0, allow_nan=False, allow_infinity=False)),
        cues=tuple(sorted(cues)),
        onsets=draw(st.dictionaries(st.sampled_from(CUES), st.integers(0, 2**63 - 1))),
        driver=draw(st.one_of(st.none(), st.text(min_size=1, max_size=8))),
        obs=tuple(draw(st.lists(finite, max_size=60))),
        terminal=terminal,
        outcome=outcome,
    )


@FUZZ
@given(valid_events())
def test_valid_events_round_trip(event: Intervention) -> None:
    back = decode_intervention(event.encode())
    assert back == event
    assert all(type(x) is float and math.isfinite(x) for x in back.obs)

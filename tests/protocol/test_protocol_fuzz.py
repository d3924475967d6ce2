"""Fuzzing: whatever bytes arrive, decoding returns a message or raises ProtocolError, nothing else.

Also a property test: every valid event survives the round trip unchanged.
"""

from __future__ import annotations

import math

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments.fuzz import DECODERS, VALID, corrupted_fields, msgpack_values, mutated
from protocol.codec import decode_delegation, decode_intervention
from protocol.errors import CODES, ProtocolError
from protocol.messages import Delegation, Intervention
from protocol.vocabulary import CUES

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


@FUZZ
@given(mutated())
def test_mutated_valid_messages(data: bytes) -> None:
    only_protocol_errors(data)


@FUZZ
@given(corrupted_fields())
def test_corrupted_fields(data: bytes) -> None:
    only_protocol_errors(data)


@FUZZ
@given(msgpack_values)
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


# --- a message built in Python is judged as a received one ------------------------------------
# The schema is written once; construction sends a message through the receiver's decoder. On
# every input, building the message from the decoded map's values must give the same message
# or the same error (code, words, exchange) as decoding the bytes.

EDGE_VALUES = (
    -1,
    0,
    2**63 - 1,
    2**63,
    2**64 - 1,
    -(2**63),
    True,
    False,
    0.0,
    -0.0,
    1.5,
    -1.5,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "sim 0",
    "sim/0",
    "start",
    "goal",
    "aborted",
    "x" * 70_000,
    ("start", "start"),
    ("speed", "goal"),
    ("goal",),
    ("start",),
    (1, 2.5, 3),
    (2**64 - 1,),
    (math.nan,),
    {"speed": -1},
    {"bogus": 1},
    {"goal": 2**63},
)


@st.composite
def fields_replaced(draw: st.DrawFn) -> bytes:
    """A valid hot message with one to three values replaced, every key kept: the inputs that
    reach the schema's field checks."""
    m = msgpack.unpackb(draw(st.sampled_from(VALID[1:])))  # not the hello
    for key in draw(st.lists(st.sampled_from(sorted(m)), min_size=1, max_size=3)):
        m[key] = draw(st.one_of(msgpack_values, st.sampled_from(EDGE_VALUES)))
    return msgpack.packb(m)


HOT = ((decode_intervention, Intervention), (decode_delegation, Delegation))


def _outcome(decoder, data: bytes) -> tuple:
    try:
        msg = decoder(data)
    except ProtocolError as exc:
        return ("error", exc.code, exc.message, exc.episode, exc.seq)
    return ("ok", type(msg), [(k, type(v), v) for k, v in sorted(msg.to_wire().items())])


def _built(cls: type, data: bytes) -> tuple | None:
    """The outcome of building ``cls`` in Python from the values of ``data``'s map (None when
    the map cannot be passed to the constructor: not a map, another type, a field missing)."""
    try:
        m = msgpack.unpackb(data, strict_map_key=False)
    except Exception:
        return None
    names = cls.__struct_fields__
    if type(m) is not dict or m.get("type") != cls.TYPE or not set(names) <= set(m):
        return None
    return _outcome(lambda _d: cls(**{k: m[k] for k in names}), data)


def _same(a: tuple, b: tuple) -> bool:
    return repr(a) == repr(b)  # NaN-safe, and types must match too


@FUZZ
@given(
    st.one_of(
        fields_replaced(), corrupted_fields(), mutated(), valid_events().map(Intervention.encode)
    )
)
def test_construction_agrees_with_decoding(data: bytes) -> None:
    # With several bad fields each side may name another one first (the map's key order):
    # the verdict and the code must agree; the words are compared field by field below.
    for decoder, cls in HOT:
        built, received = _built(cls, data), _outcome(decoder, data)
        if built is not None and received[:2] != ("error", "malformed"):
            assert _same(built[:2], received[:2]), data
            if received[0] == "ok":
                assert _same(built, received), data


def test_construction_agrees_on_every_edge_value_in_every_field() -> None:
    """Exhaustive over EDGE_VALUES x fields x hot messages (hypothesis alone may miss one)."""
    checked = 0
    for valid in VALID[1:5]:
        m = msgpack.unpackb(valid)
        for key in m:
            for value in EDGE_VALUES:
                data = msgpack.packb({**m, key: value})
                for decoder, cls in HOT:
                    built = _built(cls, data)
                    if built is not None:
                        assert _same(built, _outcome(decoder, data)), (key, value)
                        checked += 1
    assert checked > 500

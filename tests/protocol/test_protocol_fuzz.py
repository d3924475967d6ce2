"""Fuzzing: whatever bytes arrive, decoding returns a message or raises ProtocolError, nothing else.

Also a property test: every valid event survives the round trip unchanged.
"""

from __future__ import annotations

import math

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments.fuzz import DECODERS, corrupted_fields, msgpack_values, mutated
from protocol.errors import CODES, ProtocolError
from protocol.messages import (
    CUES,
    Intervention,
    decode_intervention,
)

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

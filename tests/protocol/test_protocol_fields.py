"""Messages: every field rule, cross-field rule and hello rule, each rejection with its code and
one-line message (the envelope and round trips are in test_protocol_messages.py)."""

from __future__ import annotations

import dataclasses
import math
import pickle
import re

import msgpack
import msgspec
import pytest
from protocol_testlib import (
    DEL,
    DELEGATION,
    ERROR,
    EVENT,
    HELLO,
    START,
    TERMINAL,
    make_event,
    rejects,
    wire,
)

from protocol.codec import (
    decode,
    decode_delegation,
    decode_error,
    decode_intervention,
)
from protocol.errors import ProtocolError
from protocol.fit import check_delegation_against_hello, check_event_against_hello
from protocol.messages import (
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
)

# --- field rejections -------------------------------------------------------------------------


def field_names(cls: type) -> list[str]:
    """A message's required data fields (the version field is tested apart)."""
    if hasattr(cls, "__struct_fields__"):
        return [f.name for f in msgspec.structs.fields(cls) if f.required and f.name != "protocol"]
    return [f.name for f in dataclasses.fields(cls) if f.name != "protocol"]


EVENT_FIELDS = field_names(Intervention)


@pytest.mark.parametrize(
    ("message", "name"),
    [(EVENT, f) for f in EVENT_FIELDS]
    + [(DELEGATION, f) for f in field_names(Delegation)]
    + [(HELLO, f) for f in field_names(Hello)]
    + [(ERROR, f) for f in ("sender", "code", "message")],
)
def test_missing_field(message: object, name: str) -> None:
    err = rejects(wire(message, **{name: DEL}), "field", name, "missing")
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


BADDELEGATION_VALUES = [
    ("sim_id", "a b", "str matching"),
    ("episode", -3, "int >= 0"),
    ("seq", None, "got nil"),
    ("driver", "", "expected str of length >= 1"),
    ("driver", ["ai"], "expected str, got array"),
    ("manager_id", "@admin", "str matching"),
    ("manager_id", 17, "expected str, got int 17"),
]


@pytest.mark.parametrize(("name", "value", "fragment"), BADDELEGATION_VALUES)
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

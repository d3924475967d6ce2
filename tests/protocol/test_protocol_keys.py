"""The key scheme: one place builds every key; ids and prefixes cannot smuggle wildcards."""

from __future__ import annotations

import pytest
import zenoh

from protocol.keys import DEFAULT_PREFIX, KeySpace, is_key_safe


def test_default_prefix_and_every_key() -> None:
    k = KeySpace()
    assert k.prefix == DEFAULT_PREFIX == "hdt"
    assert k.event("s1") == "hdt/sim/s1/event"
    assert k.delegation("s1") == "hdt/sim/s1/delegation"
    assert k.hello("s1") == "hdt/sim/s1/hello"
    assert k.sim_error("s1") == "hdt/sim/s1/error"
    assert k.stats("s1") == "hdt/sim/s1/stats"
    assert k.manager_error("m1") == "hdt/manager/m1/error"
    assert k.alive_sim("s1") == "hdt/alive/sim/s1"
    assert k.alive_manager("m1") == "hdt/alive/manager/m1"
    assert k.sim_instance("s1", "ab12") == "hdt/alive/sim/s1/instance/ab12"
    assert k.sim_instances("s1") == "hdt/alive/sim/s1/instance/*"
    assert k.all_events == "hdt/sim/*/event"
    assert k.all_hellos == "hdt/sim/*/hello"
    assert k.all_sim_errors == "hdt/sim/*/error"
    assert k.all_stats == "hdt/sim/*/stats"
    assert k.all_delegations == "hdt/sim/*/delegation"
    assert k.all_manager_errors == "hdt/manager/*/error"
    assert k.alive_sims == "hdt/alive/sim/*"
    assert k.alive_managers == "hdt/alive/manager/*"


def test_keys_are_valid_zenoh_key_expressions_and_patterns_match() -> None:
    k = KeySpace("lab/run-7")
    pattern = zenoh.KeyExpr(k.all_events)
    assert pattern.includes(zenoh.KeyExpr(k.event("sim.0")))
    assert not pattern.includes(zenoh.KeyExpr(k.delegation("sim.0")))
    assert not pattern.includes(zenoh.KeyExpr(k.hello("sim.0")))
    assert not pattern.includes(zenoh.KeyExpr(k.stats("sim.0")))
    assert zenoh.KeyExpr(k.all_stats).includes(zenoh.KeyExpr(k.stats("sim.0")))
    assert not zenoh.KeyExpr(k.all_hellos).includes(zenoh.KeyExpr(k.stats("sim.0")))
    assert zenoh.KeyExpr(k.alive_managers).includes(zenoh.KeyExpr(k.alive_manager("m")))
    assert not zenoh.KeyExpr(k.alive_managers).includes(zenoh.KeyExpr(k.alive_sim("m")))
    # No version in any key: a peer of another version is heard (and rejected loudly).
    assert "1" not in k.event("s").replace("run-7", "")


@pytest.mark.parametrize(
    "bad", ["", "a/b", "*", "**", "a*", "$x", "a b", "@admin", "é", "a?b", "#"]
)
def test_ids_must_be_one_safe_chunk(bad: str) -> None:
    assert not is_key_safe(bad)
    with pytest.raises(ValueError, match="sim_id"):
        KeySpace().event(bad)
    with pytest.raises(ValueError, match="manager_id"):
        KeySpace().alive_manager(bad)


@pytest.mark.parametrize("ok", ["a", "sim-0", "sim_0", "sim.0", "A9", "-", "manager.gpu-1"])
def test_safe_ids(ok: str) -> None:
    assert is_key_safe(ok)
    assert KeySpace().event(ok).split("/")[2] == ok


@pytest.mark.parametrize("bad", ["", "/hdt", "hdt/", "a//b", "a/*", "a/**/b", "x y", 3])
def test_bad_prefixes(bad: object) -> None:
    with pytest.raises(ValueError, match="prefix"):
        KeySpace(bad)  # type: ignore[arg-type]


def test_parsing_ids_back() -> None:
    k = KeySpace("p/q")
    assert k.sim_id_of(k.event("s1")) == "s1"
    assert k.sim_id_of(k.alive_sim("s2")) == "s2"
    assert k.sim_id_of(k.sim_error("s3")) == "s3"
    assert k.sim_id_of(k.stats("s4")) == "s4"
    assert k.manager_id_of(k.manager_error("m1")) == "m1"
    assert k.manager_id_of(k.alive_manager("m2")) == "m2"
    for junk in ("p/q/sim/s1", "other/sim/s1/event", "p/q/sim/s1/event/x", "p/q/alive/sim/a/b"):
        assert k.sim_id_of(junk) is None
    assert k.manager_id_of(k.event("s1")) is None

"""protocol/README.md against the programs: every concrete claim the document makes (keys,
counters, the Zenoh configuration, the vocabulary and the reward, limits, the stats queryable,
the printed endpoint, the observation's units, the aborted end) is read out of the document
and compared with what the code does, so that the two cannot drift apart silently."""

from __future__ import annotations

import ast
import functools
import inspect
import json
import re
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import msgpack
import pytest
import zenoh
from protocol_testlib import ROOT, make_test_hello, unique_prefix, wait_until

from experiments.processes import free_port
from manager_agent.learning.reward import RewardConfig, episodic_reward
from protocol import (
    CUE_COSTS,
    CUES,
    OUTCOMES,
    KeySpace,
    ManagerStats,
    SimulatorStats,
    hellos,
    inbox,
    messages,
    simulator_link,
    stats,
    transport,
)
from protocol.transport import TransportConfig, open_session

README = (ROOT / "protocol" / "README.md").read_text()
FLAT = " ".join(README.split())  # for phrases that the document wraps across lines
ENDPOINT_LINE = re.compile(r"sim-server: (\S+) listening on (.+) \(prefix '([^']*)'\)")


def section(title: str) -> str:
    """The text of the README's section (any level) whose heading starts with ``title``."""
    m = re.search(rf"^(#+) {re.escape(title)}.*$", README, re.M)
    assert m, f"no section {title!r}"
    level = len(m[1])
    rest = README[m.end() :]
    end = re.search(rf"^#{{1,{level}}} ", rest, re.M)
    return rest[: end.start()] if end else rest


def table_after(text: str, marker: str) -> list[list[str]]:
    """The rows (cells stripped) of the first table after ``marker`` in ``text``."""
    lines = text[text.index(marker) :].splitlines()
    while not lines[0].startswith("|"):
        lines.pop(0)
    rows = []
    for line in lines:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    assert rows[1][0].startswith("---"), f"no table after {marker!r}"
    return rows[2:]


def ticked(cell: str) -> str:
    m = re.fullmatch(r"`([^`]*)`", cell)
    assert m, cell
    return m[1]


# --- keys ------------------------------------------------------------------------------------


def keyspace_keys(k: KeySpace) -> dict[str, str]:
    """Every per-id key KeySpace builds, as README templates, by method name."""
    out = {}
    for name, fn in inspect.getmembers(KeySpace, inspect.isfunction):
        params = list(inspect.signature(fn).parameters)[1:]
        if name.startswith("_") or params not in (["sim_id"], ["manager_id"]):
            continue
        arg = "{" + params[0] + "}"
        out[name] = getattr(k, name)(params[0].upper()).replace(params[0].upper(), arg)
    return out


def keyspace_patterns() -> dict[str, str]:
    return {
        name: getattr(KeySpace("P"), name)
        for name, v in vars(KeySpace).items()
        if isinstance(v, property)
    }


def test_the_key_table_lists_exactly_the_keys_of_keyspace() -> None:
    documented = {ticked(r[0]) for r in table_after(section("Keys"), "| key |")}
    built = {v.replace("P/", "{P}/", 1) for v in keyspace_keys(KeySpace("P")).values()}
    assert documented == built
    assert "{P}/sim/{sim_id}/stats" in documented  # the queryable added within version 1


def test_every_pattern_is_documented_and_named_in_the_python_api() -> None:
    patterns = keyspace_patterns()
    for pattern in patterns.values():
        assert f"`{pattern.replace('P/', '{P}/', 1)}`" in README, pattern
    api = section("Python API")
    listed = re.search(r"the patterns (.*?), and `sim_id_of", api, re.S)
    assert listed
    assert set(re.findall(r"`(\w+)`", listed[1])) == set(patterns)
    methods = set(re.findall(r"`(\w+)\((?:sim|mgr)\)`", api))
    assert methods == set(keyspace_keys(KeySpace()))


def test_the_managers_steps_subscribe_to_what_the_manager_link_subscribes_to() -> None:
    steps = section("Writing a manager in another language")
    numbered = dict(re.findall(r"^(\d)\. (.*?)(?=^\d\. |^\*\*|\Z)", steps, re.M | re.S))
    k = KeySpace("PFX")
    # Step 2 subscribes to everything the ManagerLink subscribes to, then declares the token.
    for key in (k.all_events, k.all_hellos, k.all_sim_errors, k.alive_sims):
        assert f"`{key.replace('PFX/', '{P}/')}`" in numbered["2"], key
    assert "`{P}/alive/manager/{your_id}`" in numbered["2"]
    assert "`{P}/sim/*/stats`" in steps
    assert "SIM listening on tcp/127.0.0.1:PORT" in numbered["1"]


# --- counters and the stats queryable ----------------------------------------------------------


def counter_comments(cls: type) -> dict[str, str]:
    """Each counter's definition: the comment lines above its field in protocol/stats.py."""
    src = Path(stats.__file__).read_text().splitlines()
    node = next(
        n
        for n in ast.parse("\n".join(src)).body
        if isinstance(n, ast.ClassDef) and n.name == cls.__name__
    )
    out = {}
    for item in node.body:
        if isinstance(item, ast.AnnAssign):
            lines, i = [], item.lineno - 2
            while src[i].strip().startswith("#"):
                lines.insert(0, src[i].strip()[1:].strip())
                i -= 1
            out[item.target.id] = " ".join(lines)  # type: ignore[union-attr]
    return out


@pytest.mark.parametrize("cls", [SimulatorStats, ManagerStats])
def test_the_counter_tables_define_every_counter_as_stats_py_does(cls: type) -> None:
    rows = table_after(section("Counters"), f"`{cls.__name__}` (")
    documented = {ticked(name): definition for name, definition in rows}
    assert list(documented) == [f.name for f in fields(cls)]
    comments = counter_comments(cls)
    assert all(comments.values()), "every counter has its definition in stats.py"
    assert documented == comments


def documented_stats_fields() -> set[str]:
    sim_rows = table_after(section("Counters"), "`SimulatorStats` (")
    return {"protocol", "type", "sim_id"} | {ticked(r[0]) for r in sim_rows}


def test_the_stats_example_has_exactly_the_documented_fields() -> None:
    example = re.search(r"```json\n(\{\"protocol\": 1, \"type\": \"stats\".*?)```", README, re.S)
    assert example
    assert set(json.loads(example[1])) == documented_stats_fields()


def test_the_stats_queryable_answers_another_session_with_the_documented_fields(net) -> None:
    hello = make_test_hello("sim-st")
    with simulator_link.SimulatorLink(net.session, net.keys, hello) as sim, net.open_peer() as peer:
        # One rejected delegation, so the reply carries live counters, not only zeros.
        peer.put(net.keys.delegation("sim-st"), b"\xc1 not msgpack")
        assert wait_until(lambda: sim.stats.rejected == 1)

        def query(key: str) -> list[dict]:
            replies = peer.get(key, timeout=2.0)
            return [msgpack.unpackb(r.ok.payload.to_bytes()) for r in replies if r.ok]

        assert wait_until(lambda: bool(query(net.keys.stats("sim-st"))), 5.0)
        (reply,) = query(net.keys.stats("sim-st"))
        assert set(reply) == documented_stats_fields()
        assert (reply["protocol"], reply["type"], reply["sim_id"]) == (1, "stats", "sim-st")
        assert reply["rejected"] == 1 and reply["rejected_by_code"] == {"malformed": 1}
        assert reply["errors_sent"] + reply["errors_suppressed"] == reply["rejected"]
        assert [r["sim_id"] for r in query(net.keys.all_stats)] == ["sim-st"]
        assert sim.stats.hello_queries == 0  # a stats query is not a hello query


# --- transport -------------------------------------------------------------------------------


def snippet() -> dict:
    block = re.search(r"```json5\n(.*?)```", section("The reference configuration"), re.S)
    assert block
    return json.loads(block[1])  # written as strict JSON, which is JSON5 too


def inserted_keys() -> set[str]:
    """The Zenoh keys TransportConfig.to_zenoh_config writes, read from its source."""
    tree = ast.parse(Path(transport.__file__).read_text())
    return {
        node.args[0].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and getattr(node.func, "attr", None) == "insert_json5"
        and isinstance(node.args[0], ast.Constant)
    }


def leaf(tree: dict, path: str) -> object:
    return functools.reduce(lambda t, part: t[part], path.split("/"), tree)


def test_the_config_snippet_is_exactly_what_transport_config_sets() -> None:
    doc, keys = snippet(), inserted_keys() - {"connect/endpoints"}  # empty by default
    assert '"connect": {"endpoints": [' in section("The reference configuration")
    cfg = TransportConfig().to_zenoh_config()
    pasted = zenoh.Config.from_json5(json.dumps(doc))  # Zenoh itself accepts every key
    for key in keys:
        assert json.loads(cfg.get_json(key)) == leaf(doc, key), key
        assert json.loads(pasted.get_json(key)) == leaf(doc, key), key

    def paths(tree: dict, head: str = "") -> set[str]:
        out = set()
        for name, value in tree.items():
            path = f"{head}{name}"
            out |= (
                {path} if path in keys or not isinstance(value, dict) else paths(value, path + "/")
            )
        return out

    assert paths(doc) == keys  # nothing documented that the code does not set


# --- vocabulary, reward, limits -----------------------------------------------------------------


def test_the_cue_vocabulary_outcomes_and_costs_are_protocol_vocabulary() -> None:
    vocab = README[README.index("The cue vocabulary of version 1 (`CUES`):") :].split("\n\n")[0]
    assert tuple(re.findall(r"`(\w+)`", vocab)[1:]) == CUES
    assert "one of `goal`, `collision`, `timeout`, `aborted`" in README
    assert set(OUTCOMES) == {"goal", "collision", "timeout", "aborted"}
    rows = table_after(README, "| cue | c_x |")
    assert {ticked(c): float(v) for c, v in rows} == CUE_COSTS
    others = re.search(r"The other cues \(([^)]*)\) cost 0", README)
    assert others
    assert set(re.findall(r"`(\w+)`", others[1])) == set(CUES) - set(CUE_COSTS)
    assert f"δ = {RewardConfig().delta:g}" in README
    assert f"≈ {episodic_reward(True, {'speed': 2, 'proximity': 1}):.3f}" in README


def test_the_limits_and_constants_are_the_codes() -> None:
    assert f"last **{simulator_link.RECENT_EXCHANGES}** finished exchanges" in FLAT
    assert f"newest {simulator_link.RECENT_EXCHANGES} whenever" in FLAT
    assert f"**{messages.MAX_PAYLOAD_BYTES // 1024} KiB**" in FLAT
    assert f"strings at most {messages.MAX_STR_LEN // 1024} KiB" in FLAT
    assert f"arrays at most {messages.MAX_ARRAY_LEN} items" in FLAT
    assert f"maps at most {messages.MAX_MAP_LEN} entries" in FLAT
    assert f"at most {inbox.MAX_WAITING} events wait" in FLAT
    assert f"MAX_WAITING ({inbox.MAX_WAITING})" in FLAT
    assert f"`RETRY_AFTER_S` = {hellos.RETRY_AFTER_S:g} s" in FLAT
    assert f"to {TransportConfig().lease_ms} ms" in FLAT
    rate = inspect.signature(simulator_link.SimulatorLink).parameters["max_errors_per_s"].default
    assert f"{rate:g} per second per link, bursts of {rate:g}" in FLAT


# --- the simulator program ---------------------------------------------------------------------


def test_sim_server_prints_the_endpoint_it_listens_on() -> None:
    prefix, sim_id = unique_prefix(), "sim-endpoint"
    cmd = [str(Path(sys.executable).with_name("sim-server")), "--seeds", "0:1", "--tasks", "left"]
    cmd += ["--prefix", prefix, "--sim-id", sim_id, "--manager-wait", "30"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        assert proc.stderr is not None
        deadline, m = time.monotonic() + 60, None
        while m is None and time.monotonic() < deadline:
            line = proc.stderr.readline()
            assert line, "sim-server ended before printing its endpoint"
            m = ENDPOINT_LINE.fullmatch(line.strip())
        assert m and (m[1], m[3]) == (sim_id, prefix)
        endpoint = m[2]
        assert re.fullmatch(r"tcp/127\.0\.0\.1:\d+", endpoint) and not endpoint.endswith(":0")
        # That endpoint is where it listens: a session that only connects there reaches it.
        keys = KeySpace(prefix)
        with open_session(TransportConfig(connect=(endpoint,))) as session:

            def answers() -> bool:
                return any(r.ok for r in session.get(keys.stats(sim_id), timeout=1.0))

            assert wait_until(answers, 10.0)
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert ENDPOINT_LINE.search(section("A simulator's endpoint"))  # the documented line


def test_sim_server_prints_the_endpoint_it_was_told_to_listen_on() -> None:
    from protocol.transport import listen_endpoints, with_known_ports

    port = free_port()
    told = TransportConfig(listen=(f"tcp/127.0.0.1:{port}",))
    assert with_known_ports(told) is told
    assert listen_endpoints(told) == [f"tcp/127.0.0.1:{port}"]
    chosen = listen_endpoints(with_known_ports(TransportConfig(listen=("tcp/127.0.0.1:0",))))
    assert len(chosen) == 1 and re.fullmatch(r"tcp/127\.0\.0\.1:[1-9]\d*", chosen[0])
    assert listen_endpoints(TransportConfig(mode="client", connect=("tcp/127.0.0.1:1",))) == []


def test_every_observation_unit_is_one_of_the_documented_scales() -> None:
    from sim_server.episodes import Scenario, load_scenario
    from sim_server.episodes.observation import _CAR_FIELDS, DIST, TIME
    from sim_server.parameters import DrivingParams
    from sim_server.perception import CONTEXT_FEATURE_NAMES, REDMEAN_MAX
    from sim_server.perception.features import RADIUS_SCALE
    from sim_server.teams import load_team
    from sim_server.wire import hello_for

    obs = section("The observation of sim_server")
    scales = {ticked(r[0]) for r in table_after(obs, "| unit | the entry is |")}
    hello = hello_for(
        "s", load_team("night1_colorblind1"), Scenario(load_scenario(None)), observe_detections=True
    )
    ablated = hello_for(
        "s", load_team("night1_colorblind1"), Scenario(load_scenario(None)), observe_contexts=False
    )
    units = hello.obs_units + ablated.obs_units
    used = {messages.unit_head(unit) for unit in units}
    assert all(": " in unit and "see perception" not in unit for unit in units)
    assert used == scales
    assert f"v_max_straight = {DrivingParams().v_max_straight:g} m/s" in obs
    assert f"DIST = {DIST:g} m" in obs and f"TIME = {TIME:g} s" in obs
    assert f"`m/{RADIUS_SCALE:g}`" in obs and f"divided by {REDMEAN_MAX:.1f}" in obs
    layout = {ticked(r[0]): r[1] for r in table_after(obs, "| entries | how many | what |")}
    assert layout["car{k}.*"].startswith(f"{len(_CAR_FIELDS)} per other car")
    assert layout["context.{driver}.*"].startswith(f"{len(CONTEXT_FEATURE_NAMES)} per driver")
    assert layout["cue.*"] == str(len(CUES))
    team = [n for n in hello.obs_names if n.startswith("team.") and n.count(".") == 1]
    assert layout["team.*"] == str(len(team))


class _Vanishing:
    """A DelegationChannel whose manager answers until ``seq`` ``gone_at``, then vanishes."""

    def __init__(self, hello, gone_at: int) -> None:
        self.keys, self.hello, self.gone_at = KeySpace(), hello, gone_at
        self.published: list = []
        self.asked: list = []

    def request(self, event, timeout_s=None):
        from protocol import Delegation, NoManagerError

        self.asked.append(event)
        if event.seq < self.gone_at:
            return Delegation.answer(event, self.hello.drivers[-1], "m")
        raise NoManagerError("gone")

    def publish(self, event) -> None:
        self.published.append(event)

    def managers_alive(self) -> set[str]:
        return {"m"}

    def wait_for_manager(self, timeout_s, manager_id=None) -> bool:
        return True


@pytest.mark.parametrize("gone_at", [0, 1])
def test_an_aborted_end_is_the_unanswered_event_as_documented(gone_at: int) -> None:
    from sim_server.episodes import Scenario, load_scenario
    from sim_server.server import EpisodeRunner, ManagerUnavailable
    from sim_server.teams import load_team
    from sim_server.wire import hello_for

    team, scenario = load_team("night1_colorblind1"), Scenario(load_scenario(None))
    link = _Vanishing(hello_for("sim-ab", team, scenario), gone_at)
    runner = EpisodeRunner(scenario, team, None, log=lambda _m: None)
    with pytest.raises(ManagerUnavailable):
        runner.run_managed([("left", 0)], link, 1.0, max_attempts=1)
    unanswered, (end,) = link.asked[-1], link.published
    assert unanswered.seq == gone_at
    assert (end.seq, end.terminal, end.outcome, end.cues, end.onsets) == (
        unanswered.seq + 1,
        True,
        "aborted",
        (),
        {},
    )
    assert (end.step, end.t, end.driver, end.obs) == (
        unanswered.step,
        unanswered.t,
        unanswered.driver,
        unanswered.obs,
    )
    flags = {
        n[4:]: v for n, v in zip(link.hello.obs_names, end.obs, strict=True) if n.startswith("cue.")
    }
    assert {c for c, v in flags.items() if v} == set(unanswered.cues) != set(end.cues)
    shape = " ".join(section("`intervention`").split())
    assert '`seq` + 1, `terminal` true, `outcome` `"aborted"`, `cues` `[]`, `onsets` `{}`' in shape
    assert "`step`, `t`, `driver` and `obs` stay those of the unanswered event" in shape

"""A team file that names a plugin module: the context it registers works in a real sim-server;
and the rule every registry a plugin registers in follows."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim_server.drivers import register_policy
from sim_server.roads.maps import register_map
from sim_server.teams import load_team

HERE = Path(__file__).parent / "plugin_example"
TEAM = """
name = "rain_team"
plugins = ["rain_context"]
[drivers.human]
context = { kind = "test_rain", visibility = 25.0 }
[drivers.ai]
context = { kind = "none" }
"""


def test_a_plugin_named_in_a_team_file_is_imported_and_runs(tmp_path, monkeypatch):
    team_file = tmp_path / "rain.toml"
    team_file.write_text(TEAM)
    monkeypatch.syspath_prepend(str(HERE))
    team = load_team(str(team_file))
    assert team.drivers[0].context.kind == "test_rain"
    results = tmp_path / "solo.jsonl"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
    }
    sim = Path(sys.executable).with_name("sim-server")
    subprocess.run(
        [
            str(sim),
            "--team",
            str(team_file),
            "--solo",
            "human",
            "--seeds",
            "0:2",
            "--tasks",
            "left",
            "--results",
            str(results),
        ],
        check=True,
        env=env,
        capture_output=True,
        timeout=60,
    )
    lines = [json.loads(x) for x in results.read_text().splitlines()]
    assert lines[0]["team_spec"]["plugins"] == ["rain_context"]
    assert [x["seed"] for x in lines[1:]] == [0, 1]


def test_a_missing_plugin_is_one_clear_error(tmp_path):
    team_file = tmp_path / "bad.toml"
    team_file.write_text(TEAM.replace('"rain_context"', '"no_such_module_here"'))
    with pytest.raises(ValueError, match="cannot import plugin 'no_such_module_here'"):
        load_team(str(team_file))


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('glance_steps = "x"', "glance_steps must be an integer >= 1, got 'x'"),
        ("glance_steps = 2.5", "glance_steps must be an integer >= 1, got 2.5"),
        ("context = 5", "context must be a table, got 5"),
        ("policy_params = 5", "policy_params must be a table, got 5"),
        ('context = { kind = "fog", y_tau = 2 }', r"fog: y_tau must be in \(0.0, 1.0\)"),
    ],
)
def test_a_badly_typed_driver_is_one_clear_error_naming_it(tmp_path, line, message):
    team_file = tmp_path / "bad.toml"
    team_file.write_text(f'name = "bad"\n[drivers.human]\n{line}\n[drivers.ai]\n')
    with pytest.raises(ValueError, match=f"team 'bad', driver 'human': {message}"):
        load_team(str(team_file))


def test_an_unknown_top_level_key_of_a_team_file_is_an_error(tmp_path):
    team_file = tmp_path / "typo.toml"
    team_file.write_text('name = "typo"\nhighlighted_car = 1\n[drivers.human]\n[drivers.ai]\n')
    with pytest.raises(ValueError, match=r"team 'typo': unknown key\(s\) \['highlighted_car'\]"):
        load_team(str(team_file))


@pytest.mark.parametrize(
    ("register", "table", "what"),
    [
        (register_policy, "sim_server.drivers.registry._POLICIES", "driver policy"),
        (register_map, "sim_server.roads.maps._MAPS", "map"),
    ],
)
def test_every_registry_refuses_a_second_entry_and_takes_a_reloaded_one(
    register, table, what, monkeypatch
):
    """The one rule of the plugins' registries (sim_server.config.register_named): another
    entry under a taken name is an error naming the owner; the same one again (a module
    reloaded in a notebook) replaces it."""
    module, name = table.rsplit(".", 1)
    monkeypatch.setattr(importlib.import_module(module), name, {})

    def first():
        pass

    register("mine")(first)

    def again():
        pass

    again.__qualname__ = first.__qualname__  # what a reload of first's module defines
    assert register("mine")(again) is again

    def other():
        pass

    with pytest.raises(ValueError, match=f"{what} 'mine' is already registered by .*first$"):
        register("mine")(other)

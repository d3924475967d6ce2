"""Scenarios on other maps: the map registry, scenario files, and the programs that read them.

The paper's experiments use one four-way junction; a researcher picks another registered map
(or registers one of their own) in a scenario file, and every program follows it: the tasks
are what the map offers, the hello says so, the results file records the scenario."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sim_server.episodes import TASKS, Episode, Scenario, ScenarioConfig, load_scenario
from sim_server.episodes.scenario import ARMS
from sim_server.roads import build_map, map_names, register_map, single_intersection
from sim_server.scenarios import builtin_scenario_files
from sim_server.teams import load_team
from sim_server.wire import hello_for

PLUGINS = Path(__file__).parent / "plugin_example"
T_JUNCTION = {"map": "t_junction", "map_options": {"closed": "N"}}  # arms E, S, W


def _program(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def _env() -> dict[str, str]:
    path = os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


# --- the registry -------------------------------------------------------------------------------


def test_the_builtin_maps_are_registered_and_bad_requests_are_one_clear_error():
    assert {"four_way", "t_junction"} <= set(map_names())
    assert build_map("t_junction", closed="E").arms == ("N", "S", "W")
    with pytest.raises(ValueError, match=r"unknown map 'roundabout'; maps: \[.*'four_way'"):
        build_map("roundabout")
    with pytest.raises(ValueError, match=r"map 't_junction': .*'wall'.*its parameters: \["):
        build_map("t_junction", wall="N")


def test_a_map_must_be_a_junction_map_and_a_name_is_registered_once():
    register_map("test_not_a_junction")(lambda **_kw: object())
    with pytest.raises(ValueError, match="built a object, not a JunctionMap"):
        build_map("test_not_a_junction")
    with pytest.raises(ValueError, match="map 'four_way' is already registered by "):
        register_map("four_way")(lambda **_kw: single_intersection())


# --- the scenario on another map ----------------------------------------------------------------


def test_the_default_scenario_keeps_its_episodes():
    """Maps became configurable without changing one episode of the default scenario: the
    hash below was computed with the code before that change (commit 370b4a4). The recorded
    results in docs/ depend on it; so does the order the background draws use."""
    sc = Scenario()
    assert sc.tasks == TASKS
    assert list(sc.paths) == [(arm, task) for arm in ARMS for task in TASKS]
    h = hashlib.sha256()
    for seed in range(30):
        for task in TASKS:
            lay = sc.layout(task, seed, highlight=((200, 30, 30),))
            cars = [(c.path.name, round(c.s, 6), round(c.v, 6), c.color) for c in lay.cars]
            h.update(repr(cars).encode())
            h.update(repr((round(lay.s_goal, 6), lay.max_steps)).encode())
    team = load_team("night1_colorblind1")
    for seed in range(5):
        r = Episode(sc, team, "left", seed).run(lambda p: "human" if p.seq % 2 else "ai")
        h.update(repr((r.outcome, r.onset_counts, r.decisions)).encode())
    assert h.hexdigest() == "2f4f76315b2d37d82264357c9c0872238ab4dee1678acc2529c18baa1a8985a9"


def _digest(sc: Scenario) -> str:
    """Layouts (30 seeds) and mixed-driver episodes (5 seeds) of every task, hashed."""
    h = hashlib.sha256()
    for seed in range(30):
        for task in sc.tasks:
            lay = sc.layout(task, seed, highlight=((200, 30, 30),))
            cars = [(c.path.name, round(c.s, 6), round(c.v, 6), c.color) for c in lay.cars]
            h.update(repr(cars).encode())
            h.update(repr((round(lay.s_goal, 6), lay.max_steps)).encode())
    team = load_team("night1_colorblind1")
    for seed in range(5):
        for task in sc.tasks:
            r = Episode(sc, team, task, seed).run(lambda p: "human" if p.seq % 2 else "ai")
            h.update(
                repr((r.outcome, r.onset_counts, r.decisions, r.background_collisions)).encode()
            )
    return h.hexdigest()


@pytest.mark.parametrize(
    ("scenario", "digest"),
    [
        ("four_way", "beef307b95a619d1010279b8fa9e3469ff654db79977107827ae24c8ac589051"),
        ("t_junction", "fe9093ce65b9bf86a50aa33c14ad8abccd562a8e2310be00effb92910692d247"),
        (
            {**T_JUNCTION, "map_options": {"closed": "W"}, "team_arm": "N", "n_background": 3},
            "36d316b917274bc4647a8e0d21cc20c783904f16f62d47ace9305ae8c428b49f",
        ),
        (
            {"arm_cells": 2, "n_background": 3},
            "d007323350a83ef0a1b585ce377bc64667ca95a5097ef0cff0de19253390772d",
        ),
        (
            {"plugins": ["long_t_map"], "map": "test_long_t", "map_options": {"stem": "S"}},
            "cd968bc9851510c5d2b3547576f79a1cf2f5414fdc1d88420bc896d06f81dbc8",
        ),
        (  # a grid of one junction is the four-way junction
            {"map": "grid_junction", "map_options": {"columns": 1, "rows": 1, "focus": [0, 0]}},
            "beef307b95a619d1010279b8fa9e3469ff654db79977107827ae24c8ac589051",
        ),
    ],
)
def test_the_one_junction_maps_keep_their_episodes(scenario, digest, monkeypatch):
    """Background traffic at every junction of a grid changed no episode of a map with one
    junction: the digests were computed with the code before that change (commit 35e85b5)."""
    monkeypatch.syspath_prepend(str(PLUGINS))
    assert _digest(Scenario(load_scenario(scenario))) == digest


def test_a_t_junction_offers_the_maneuvers_of_its_stem_and_runs_them():
    sc = Scenario(load_scenario({**T_JUNCTION, "n_background": 3}))
    assert sc.tasks == ("left", "right")
    team = load_team("night1_colorblind1")
    hello = hello_for("t", team, sc)
    assert hello.tasks == ("left", "right")
    for task in sc.tasks:
        for seed in range(5):
            # Fewer candidates than n_background: the missing cars are zero-padded.
            assert len(Episode(sc, team, task, seed).next_point().obs) == len(hello.obs_names)
            result = Episode(sc, team, task, seed).run(lambda _p: "ai")
            assert result.outcome in ("goal", "collision", "timeout")
    again = Episode(sc, team, "left", 3).run(lambda _p: "human")
    assert again == Episode(sc, team, "left", 3).run(lambda _p: "human")  # seeded


def test_a_task_or_arm_the_map_does_not_offer_is_one_clear_error():
    sc = Scenario(load_scenario(T_JUNCTION))
    with pytest.raises(
        ValueError, match=r"'straight' is not offered from arm S .*\['left', 'right'\]"
    ):
        sc.layout("straight", 0)
    with pytest.raises(
        ValueError, match=r"team_arm must be one of the map's arms \('E', 'S', 'W'\)"
    ):
        Scenario(ScenarioConfig(map="t_junction", team_arm="N"))


def test_a_scenario_round_trips_through_plain_data():
    config = load_scenario({**T_JUNCTION, "team_start": [1.0, 5.0]})
    assert ScenarioConfig.from_mapping(json.loads(json.dumps(config.to_mapping()))) == config


# --- the programs -------------------------------------------------------------------------------


def test_a_plugin_map_in_a_scenario_file_runs_in_a_real_sim_server(tmp_path):
    scenario = tmp_path / "long_t.toml"
    scenario.write_text(
        'plugins = ["long_t_map"]\nmap = "test_long_t"\nmap_options = { stem = "S" }\n'
    )
    results = tmp_path / "solo.jsonl"
    cmd = [_program("sim-server"), "--scenario", str(scenario), "--team", "night1_none"]
    cmd += ["--solo", "ai", "--seeds", "0:2", "--results", str(results)]
    subprocess.run(cmd, check=True, env=_env(), capture_output=True, timeout=120)
    lines = [json.loads(x) for x in results.read_text().splitlines()]
    header, episodes = lines[0], lines[1:]
    assert header["scenario"]["map"] == "test_long_t"
    assert header["tasks"] == ["left", "right"]  # the map's tasks, by default
    assert [(e["seed"], e["task"]) for e in episodes] == [
        (0, "left"),
        (0, "right"),
        (1, "left"),
        (1, "right"),
    ]
    described = subprocess.run(
        [_program("sim-server"), "describe", "--scenario", str(scenario)],
        check=True,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert json.loads(described.stdout)["tasks"] == ["left", "right"]
    # A replay rebuilds the recorded scenario, importing its plugins (no --scenario given).
    if importlib.util.find_spec("PIL") is not None:
        png = tmp_path / "ep.png"
        render = [_program("sim-server"), "render", str(results), "--index", "1", "--out", str(png)]
        subprocess.run(render, check=True, env=_env(), capture_output=True, timeout=120)
        assert png.stat().st_size > 1000


def test_the_programs_refuse_a_task_the_map_does_not_offer(tmp_path):
    scenario = tmp_path / "t.toml"
    scenario.write_text('map = "t_junction"\nmap_options = { closed = "N" }\n')
    for cmd in (
        [_program("sim-server"), "--solo", "ai", "--tasks", "straight"],
        [
            _program("hybrid-run"),
            "--tasks",
            "left,straight",
            "--results",
            str(tmp_path / "r.jsonl"),
        ],
    ):
        done = subprocess.run(
            [*cmd, "--scenario", str(scenario)], capture_output=True, text=True, timeout=60
        )
        assert done.returncode == 2, done.stderr
        assert "['straight'] not offered by map 't_junction'" in done.stderr
        assert not (tmp_path / "r.jsonl").exists()


def test_a_managed_run_on_a_t_junction_over_zenoh(tmp_path):
    """The real sim-server and manager-agent over Zenoh: the manager learns the tasks from the
    hello alone."""
    from experiments.processes import run_cell
    from sim_server.results import read_results

    scenario = tmp_path / "t.toml"
    scenario.write_text('map = "t_junction"\nmap_options = { closed = "W" }\nteam_arm = "N"\n')
    results = tmp_path / "managed.jsonl"
    code = run_cell(
        team="night1_colorblind1",
        seeds="0:3",
        tasks="left,straight",
        results=results,
        manager="random",
        quiet=True,
        extra_sim_args=["--scenario", str(scenario)],
    )
    assert code == 0
    runs, episodes = read_results(results)
    assert runs[0]["scenario"]["team_arm"] == "N" and runs[0]["mode"] == "managed"
    assert sorted(e["task"] for e in episodes) == ["left"] * 3 + ["straight"] * 3
    assert all(e["outcome"] != "aborted" and e["decisions"] for e in episodes)


def test_the_builtin_scenarios_load_by_name():
    assert load_scenario("four_way") == ScenarioConfig()  # the paper's, spelled out
    assert Scenario(load_scenario("t_junction")).tasks == ("left", "right")
    with pytest.raises(ValueError, match=r"unknown scenario 'roundabout'; built-in scenarios: \["):
        load_scenario("roundabout")


def test_each_episode_of_an_appended_file_keeps_its_own_run_header(tmp_path):
    """Two runs into one results file: a replay must use the header of the episode's run."""
    from sim_server.results import read_episodes_with_runs

    results = tmp_path / "both.jsonl"
    base = [_program("sim-server"), "--solo", "ai", "--seeds", "0:1", "--results", str(results)]
    subprocess.run([*base, "--scenario", "t_junction"], check=True, capture_output=True, timeout=60)
    subprocess.run([*base, "--team", "night1_none"], check=True, capture_output=True, timeout=60)
    pairs = read_episodes_with_runs(results)
    assert [(run["scenario"]["map"], run["team"], ep["task"]) for run, ep in pairs] == [
        ("t_junction", "night1_colorblind1", "left"),
        ("t_junction", "night1_colorblind1", "right"),
        ("four_way", "night1_none", "left"),
        ("four_way", "night1_none", "right"),
        ("four_way", "night1_none", "straight"),
    ]


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("map = ", "not valid TOML"),
        ('mapp = "t_junction"', r"unknown scenario parameter\(s\) \['mapp'\]"),
        ('map_options = "closed N"', "map_options must be a table"),
        ('plugins = ["no_such_module_here"]', "cannot import plugin 'no_such_module_here'"),
        ('arm_cells = "two"', "arm_cells must be an integer >= 0, got 'two'"),
        ("n_background = -1", "n_background must be an integer >= 0"),
        ("cell_size = -3.0", "cell_size must be a number >= 0"),
        ("goal_before_end = true", "goal_before_end must be a number >= 0, got True"),
        ("team_start = 5", r"team_start must be a range \[lo, hi\] of two numbers"),
        ("team_speed = [9.5, 6.0]", r"team_speed must be a range \[lo, hi\].*lo <= hi"),
        ("team_arm = 3", "team_arm must be a non-empty string"),
        ('plugins = "my.maps"', "plugins must be a list of module names"),
        ('map_options = { closed = "X" }', "unknown edge 'X'"),
        ("time_limit_factor = 0.0", "time_limit_factor must be a number > 0"),
        ("goal_before_end = 1000.0", "puts the goal at -88.*not beyond team_start"),
        ("team_start = [130.0, 140.0]", r"not beyond team_start \[130.0, 140.0\]"),
        ('map = "grid_junction"\nmap_options = { columns = 2.5 }', "columns and rows must be"),
        ('map = "grid_junction"\nmap_options = { focus = [1.7, 1] }', "focus must be"),
    ],
)
def test_a_bad_scenario_file_is_one_clear_error(tmp_path, line, message):
    """Read (load_scenario) or built (Scenario): one line, never a TypeError from deeper in."""
    path = tmp_path / "bad.toml"
    head = "" if line.startswith("map =") else 'map = "t_junction"\n'
    path.write_text(f"{head}{line}\n")
    try:
        config = load_scenario(str(path))
    except ValueError as exc:
        error = str(exc)
        assert str(path) in error  # an error in reading the file names it
    else:
        with pytest.raises(ValueError) as info:  # an error in building the map
            Scenario(config)
        error = str(info.value)
    assert re.search(message, error) and "\n" not in error


def test_a_missing_scenario_file_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"scenario file .*missing\.toml: No such file"):
        load_scenario(str(tmp_path / "missing.toml"))


@pytest.mark.parametrize("name", sorted(builtin_scenario_files()))
def test_every_builtin_scenario_runs_every_task_it_offers(name):
    sc = Scenario(load_scenario(name))
    team = load_team("night1_colorblind1")
    hello = hello_for("s", team, sc)
    assert sc.tasks and hello.tasks == sc.tasks
    for task in sc.tasks:
        ep = Episode(sc, team, task, 11)
        assert len(ep.next_point().obs) == len(hello.obs_names)
        ep.delegate("ai")
        while not (point := ep.next_point()).terminal:
            ep.delegate("human" if point.seq % 2 else "ai")
        assert point.outcome in ("goal", "collision", "timeout")

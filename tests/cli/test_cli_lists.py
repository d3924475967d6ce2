"""--list-teams, --list-scenarios and --list-managers: one definition each, the same output on
every program that has the flag; and the up-front check of a manager's name."""

from __future__ import annotations

import pytest
from cli_testlib import run

from manager_agent.cli import check_manager_name, manager_names
from sim_server.scenarios import builtin_scenario_files
from sim_server.teams import team_names


def _names(stdout: str) -> list[str]:
    return [line.split("\t")[0] for line in stdout.splitlines()]


@pytest.mark.parametrize("program", ["sim-server", "hybrid-run"])
def test_teams_and_scenarios_are_listed(program: str) -> None:
    teams = run(program, "--list-teams")
    assert teams.returncode == 0 and _names(teams.stdout) == team_names()
    assert "night1_colorblind1\thuman (night), ai (color_blind)" in teams.stdout
    scenarios = run(program, "--list-scenarios")
    assert scenarios.returncode == 0
    assert _names(scenarios.stdout) == list(builtin_scenario_files())
    assert "t_junction\tmap t_junction, tasks left, right" in scenarios.stdout


def test_managers_are_listed_with_the_entry_points() -> None:
    agent = run("manager-agent", "--list-managers")
    assert agent.returncode == 0
    names = agent.stdout.splitlines()
    assert names == manager_names()
    assert {"random", "always-<driver>", "sac", "cautious"} <= set(names)  # cautious: entry point
    assert run("hybrid-run", "--list-managers").stdout == agent.stdout


@pytest.mark.parametrize("spec", ["random", "always-ai", "sac", "cautious", "pkg.mod:Cls"])
def test_managers_that_can_serve_the_team_pass(spec: str) -> None:
    check_manager_name(spec, ["human", "ai"])


@pytest.mark.parametrize("spec", ["always-bob", "nosuch", ":Cls", "pkg.mod:", "always-"])
def test_other_managers_are_refused_naming_the_known_ones(spec: str) -> None:
    with pytest.raises(
        ValueError, match=r"unknown manager .*known: \['event-random', 'random', 'always-human'"
    ):
        check_manager_name(spec, ["human", "ai"])

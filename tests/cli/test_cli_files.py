"""Paths in a suite file are relative to the suite file; calibrate takes team files and labels
its rows by the team's name."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.calibrate import main as calibrate_main
from experiments.suite import Suite

TEAM = """
name = "my-team"
[drivers.human]
context = { kind = "night" }
[drivers.ai]
"""

SUITE = """
name = "relative"
teams = ["teams/mine.toml", "night1_none"]
tasks = ["left", "right"]
controls = ["solo"]
test_seeds = [0, 2]
train_seed0 = 100000
train_episodes = 3
training_seeds = [0]
oracle_budget = 10
scenario = "maps/t.toml"

[sac]
load_path = "models/start.pt"
tensorboard_dir = "tb"
batch_size = 8
"""


@pytest.fixture
def suite_file(tmp_path: Path) -> Path:
    home = tmp_path / "project" / "suites"
    (home / "teams").mkdir(parents=True)
    (home / "maps").mkdir()
    (home / "teams" / "mine.toml").write_text(TEAM)
    (home / "maps" / "t.toml").write_text('map = "t_junction"\nmap_options = { closed = "N" }\n')
    path = home / "relative.toml"
    path.write_text(SUITE)
    return path


def test_suite_paths_resolve_against_the_suite_file_from_any_folder(
    suite_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    suite = Suite.load(Path("..") / "project" / "suites" / "relative.toml")
    home = Path("..") / "project" / "suites"
    assert suite.teams == [str(home / "teams" / "mine.toml"), "night1_none"]  # a name stays
    assert suite.scenario == str(home / "maps" / "t.toml")
    assert suite.build_scenario().tasks == ("left", "right")
    assert suite.sac["load_path"] == str(home / "models" / "start.pt")
    assert suite.sac["tensorboard_dir"] == str(home / "tb") and suite.sac["batch_size"] == 8


def test_a_suite_naming_a_missing_team_file_says_which_suite(suite_file: Path) -> None:
    suite_file.write_text(SUITE.replace("teams/mine.toml", "teams/gone.toml"))
    with pytest.raises(ValueError, match=r"suite .*relative.toml: team file .*teams/gone.toml"):
        Suite.load(suite_file)


def test_calibrate_takes_a_team_file_and_labels_rows_by_the_teams_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    team = tmp_path / "file-name.toml"
    team.write_text(TEAM)
    assert calibrate_main(["--episodes", "1", "--teams", f"{team},night1_none"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    labels = {row.split("|")[1].strip() for row in rows[2:]} - {"team"}
    assert labels == {"my-team", "night1_none"}, rows
    assert not any(str(team) in row or "file-name" in row for row in rows)

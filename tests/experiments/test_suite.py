"""The experiment suite end to end on a tiny suite, through the real processes: every control
case on the same seeds, the report, and resuming without re-running finished cells."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.suite import Suite, main

TINY = """
name = "tiny"
teams = ["distracted_none"]
tasks = ["left", "straight"]
controls = ["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"{extra}]
test_seeds = [0, 3]
train_seed0 = 100_000
train_episodes = 24
training_seeds = [0]
oracle_budget = 300
calibration_seeds = [900_000, 900_010]
lookahead_rollouts = 4
lookahead_screen = 2
workers = 2
sb3_timesteps = 300

[sac]
solo_episodes = 4
random_episodes = 4
"""


def write_suite(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(extra=extra))
    return path


def test_tiny_suite_runs_every_control_on_the_same_seeds_and_resumes(tmp_path):
    suite_file = write_suite(tmp_path)
    out = tmp_path / "out"
    assert main([str(suite_file), "--out", str(out)]) == 0
    report = json.loads((out / "results.json").read_text())
    team = report["teams"][0]
    assert set(team["controls"]) == {
        "solo-human",
        "solo-ai",
        "task-best",
        "random",
        "sac-s0",
        "sac-s0-first",
        "lookahead",
    }
    for per in team["controls"].values():
        assert per["all"]["n"] == 6  # 3 seeds x 2 tasks, the same for every control
        lo, hi = per["all"]["ci95"]
        assert lo <= per["all"]["n_g"] <= hi
    assert team["oracle"]["all"]["n"] == 6
    assert team["oracle"]["all"]["upper"] >= team["controls"]["solo-ai"]["all"]["n_g"]
    assert "sac-s0 vs solo-ai / all" in team["paired"]
    assert "sac-s0 vs task-best / all" in team["paired"]
    assert "lookahead vs task-best / all" in team["paired"]
    # task-best is, task by task, the episodes of the driver picked on calibration seeds
    cells = out / "cells" / "distracted_none"
    choice = json.loads((cells / "task-best.choice.json").read_text())
    assert choice["calibration_seeds"] == [900_000, 900_010]
    for task, driver in choice["choice"].items():
        assert team["controls"]["task-best"][task] == team["controls"][f"solo-{driver}"][task]
    # the lookahead keeps the error-free driver of this biased team whenever it matters
    assert team["controls"]["lookahead"]["all"]["n_g"] >= team["controls"]["solo-ai"]["all"]["n_g"]
    assert set(team["decomposition"]["sac-s0"]) == {"total", "first_choice", "switching"}
    assert report["provenance"]["versions"]["eclipse-zenoh"]
    md = (out / "results.md").read_text()
    assert "Wilson" in md and "McNemar" in md and "**target**" in md
    assert "**decomposition** (sac-s0" in md and "Asking rule: `every_step` (the paper's)" in md
    assert "Scenario:" not in md  # only a suite on another map names its scenario
    assert (out / "figures" / "distracted_none.png").stat().st_size > 1000
    before = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.jsonl")}
    assert main([str(suite_file), "--out", str(out)]) == 0  # resumed: nothing runs again
    after = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.jsonl")}
    assert before == after
    resumed = json.loads((out / "results.json").read_text())
    assert resumed["invocations"] == 2 and resumed["wall_s"] >= report["wall_s"]
    # a changed lookahead budget runs the lookahead again, and nothing else
    suite_file.write_text(
        suite_file.read_text().replace("lookahead_rollouts = 4", "lookahead_rollouts = 3")
    )
    assert main([str(suite_file), "--out", str(out)]) == 0
    again = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.jsonl")}
    assert {n for n in again if again[n] != after[n]} == {"lookahead.jsonl"}


def test_a_bad_suite_file_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.format(extra="").replace("oracle_budget", "oracle_budgte"))
    assert main([str(bad)]) == 2
    assert "unknown key(s) ['oracle_budgte']" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown team"):
        p = write_suite(tmp_path)
        p.write_text(p.read_text().replace("distracted_none", "nobody"))
        Suite.load(p)


def test_sb3_control_case(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "out"
    assert main([str(write_suite(tmp_path, ', "sb3"')), "--out", str(out)]) == 0
    team = json.loads((out / "results.json").read_text())["teams"][0]
    assert team["controls"]["sb3-s0"]["all"]["n"] == 6
    assert "sb3-s0 vs solo-ai / all" in team["paired"]


@pytest.mark.parametrize(
    "path", sorted((Path(__file__).parents[2] / "experiments" / "suites").glob("*.toml"))
)
def test_every_shipped_suite_file_loads(path: Path) -> None:
    suite = Suite.load(path)  # known keys, known teams
    assert suite.teams and suite.test_seeds[0] < suite.test_seeds[1]
    assert suite.train_seed0 >= suite.test_seeds[1]  # training never touches a test seed


THREE_DRIVERS = """
name = "three_on_a_t"
[drivers.human]
context = { kind = "night", x_tau = 20.0, y_tau = 0.3 }
glance_steps = 5
[drivers.ai]
context = { kind = "color_blind", blind_color = [200, 30, 30], p0 = 0.35 }
glance_steps = 40
[drivers.copilot]
context = { kind = "fog" }
"""


def test_a_suite_on_another_map_with_a_three_driver_team_file(tmp_path, capsys):
    """No built-in team, not the paper's map: the suite follows the scenario and the team."""
    team_file = tmp_path / "three.toml"
    team_file.write_text(THREE_DRIVERS)
    text = TINY.format(extra="").replace('["distracted_none"]', json.dumps([str(team_file)]))
    text = text.replace(
        '["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"]',
        '["solo", "task-best", "random", "lookahead", "oracle"]',
    )
    text += '\n[scenario]\nmap = "t_junction"\nmap_options = { closed = "E" }\n'  # arms N, S, W
    suite_file = tmp_path / "t.toml"
    suite_file.write_text(text)
    out = tmp_path / "out"
    assert main([str(suite_file), "--out", str(out)]) == 0
    report = json.loads((out / "results.json").read_text())
    assert report["suite"]["scenario"]["map_options"] == {"closed": "E"}
    assert (
        "Scenario: map `t_junction` with options {'closed': 'E'}"
        in (out / "results.md").read_text()
    )
    team = report["teams"][0]
    assert team["team"] == "three_on_a_t" and team["drivers"] == ["human", "ai", "copilot"]
    assert set(team["controls"]) == {
        *("solo-human", "solo-ai", "solo-copilot", "task-best", "random", "lookahead")
    }
    assert "lookahead vs solo-copilot / all" in team["paired"]
    for per in team["controls"].values():
        assert per["all"]["n"] == 6 and set(per) == {"left", "straight", "all"}
    assert (out / "cells" / "three_on_a_t" / "oracle.jsonl").exists()
    # The cells ran on the suite's map.
    head = (out / "cells" / "three_on_a_t" / "random.jsonl").read_text().splitlines()[0]
    assert json.loads(head)["scenario"]["map"] == "t_junction"

    # Resuming into the same folder with another scenario would reuse the old map's cells.
    suite_file.write_text(text + "arm_cells = 2\n")
    assert main([str(suite_file), "--out", str(out)]) == 2
    assert (
        "holds the results of another scenario, asking rule or observation"
        in capsys.readouterr().err
    )

    suite_file.write_text(text.replace('"straight"]', '"right"]'))
    with pytest.raises(ValueError, match=r"task\(s\) \['right'\] not offered"):
        Suite.load(suite_file)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("test_seeds = [0, 3]", "test_seeds = [3, 0]", r"test_seeds must be \[first, end\)"),
        ("train_episodes = 24", 'train_episodes = "many"', "train_episodes must be an integer"),
        ('"oracle"{extra}]', '"dqn"]', "controls must be a non-empty list drawn from"),
        ("training_seeds = [0]", "training_seeds = 0", "training_seeds must be a list"),
        ("oracle_budget = 300", "", r"missing key\(s\) \['oracle_budget'\]"),
        ('"solo", ', "", "controls: 'task-best' needs 'solo'"),
        ("workers = 2", 'asking_rule = "sometimes"', "asking_rule must be one of"),
        (
            "calibration_seeds = [900_000, 900_010]",
            "calibration_seeds = [0, 10]",
            "calibration_seeds must be .* disjoint from test_seeds",
        ),
    ],
)
def test_a_badly_typed_suite_is_one_clear_error(tmp_path, old, new, message):
    assert old in TINY
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace(old, new).format(extra=""))
    with pytest.raises(ValueError, match=message):
        Suite.load(path)

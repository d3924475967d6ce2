"""The experiment suite end to end on a tiny suite, through the real processes: every control
case on the same seeds, the report, and resuming without re-running finished cells."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from suite_testlib import THREE_DRIVERS, TINY

from experiments.stats import mcnemar
from experiments.suite import Suite, main
from experiments.suite.report import control_rows, scenario_lines
from experiments.suite.targets import targets
from protocol import CUE_COSTS
from sim_server.episodes import ScenarioConfig
from sim_server.teams import load_team


def write_suite(tmp_path: Path, extra: str = "", training_seeds: str = "[0, 1]") -> Path:
    """The tiny suite; two training seeds by default (the aggregate over seeds needs two)."""
    path = tmp_path / "tiny.toml"
    text = TINY.format(extra=extra).replace(
        "training_seeds = [0, 1]", f"training_seeds = {training_seeds}"
    )
    path.write_text(text)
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
        "sac-s1",
        "sac-s1-first",
        "lookahead",
    }
    for per in team["controls"].values():
        assert per["all"]["n"] == 6  # 3 seeds x 2 tasks, the same for every control
        for x in per.values():
            assert x["ci95"][0] <= x["n_g"] <= x["ci95"][1]
            assert x["decisions_ci95"][0] <= x["decisions"] <= x["decisions_ci95"][1]
    # one aggregate per family of training seeds, its mean the seeds' mean n_g
    assert {f: a["seeds"] for f, a in team["aggregates"].items()} == {
        "sac": ["sac-s0", "sac-s1"],
        "sac-first": ["sac-s0-first", "sac-s1-first"],
    }
    for agg in team["aggregates"].values():
        assert set(agg["tasks"]) == {"left", "straight", "all"}
        for task, a in agg["tasks"].items():
            seeds = [team["controls"][s][task]["n_g"] for s in agg["seeds"]]
            assert a["n_g"] == pytest.approx(sum(seeds) / 2)
            assert 0.0 <= a["ci95"][0] <= a["n_g"] <= a["ci95"][1] <= 1.0
    # every comparison has its q-value; the targets' comparisons are named
    assert team["multiplicity"]["comparisons"] == len(team["paired"])
    for r in team["paired"].values():
        assert r["p_value"] <= r["q_value"] <= 1.0
        assert -1.0 <= r["diff_ci95"][0] <= r["diff"] <= r["diff_ci95"][1] <= 1.0
    # 3 seeds per task cannot show non-inferiority by 5 points, nor its failure: undecided
    for sac in ("sac-s0", "sac-s1"):
        target = team["targets"][sac]
        assert target["verdict"] == "undecided" and not target["met"]
        assert target["comparisons"] == [f"{sac} vs solo-ai / left", f"{sac} vs solo-ai / straight"]
        assert set(target["comparisons"]) <= set(team["multiplicity"]["targets"])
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
    assert md.index("![summary](figures/summary.png)") < md.index("## distracted_none")
    assert "| **sac** (mean of 2 seeds, bootstrap) |" in md
    assert "| **sac-first** (mean of 2 seeds, bootstrap) |" in md
    assert "**undecided**: an interval straddles -0.050: n too small to decide" in md
    assert "q = " in md and "**(target)**" in md and "Multiplicity:" in md
    assert "Benjamini-Hochberg" in md and f"{len(team['paired'])} paired comparisons" in md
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
    # a changed [sac] table trains again and evaluates the new managers, and nothing else
    suite_file.write_text(
        suite_file.read_text().replace("random_episodes = 4", "random_episodes = 3")
    )
    assert main([str(suite_file), "--out", str(out)]) == 0
    retrained = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.jsonl")}
    sac = {f"sac-s{k}{x}.jsonl" for k in (0, 1) for x in ("", "-first", ".train", ".train.log")}
    assert {n for n in retrained if retrained[n] != again[n]} == sac
    assert "random_episodes = 3" in (cells / "sac-s0.train.toml").read_text()


def test_an_edited_team_file_chooses_its_per_task_driver_again(tmp_path):
    """The per-task choice (and so task-best and the lookahead's base rule) is kept only for
    the team definition it was made for, like every other cell of the team."""
    from experiments.suite.cells import choice_kept, per_task_choice

    suite = Suite.load(write_suite(tmp_path))
    team_file = tmp_path / "team.toml"
    team_file.write_text(THREE_DRIVERS)
    cells = tmp_path / "cells"
    cells.mkdir()
    made = per_task_choice(suite, str(team_file), cells)
    assert choice_kept(suite, cells, load_team(str(team_file)).spec) == made
    team_file.write_text(THREE_DRIVERS.replace("p0 = 0.35", "p0 = 0.9"))
    edited = load_team(str(team_file)).spec
    assert choice_kept(suite, cells, edited) is None
    assert per_task_choice(suite, str(team_file), cells)["team_spec"] == json.loads(
        json.dumps(edited)
    )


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
    suite_file = write_suite(tmp_path, ', "sb3"', training_seeds="[0]")  # one seed is enough
    assert main([str(suite_file), "--out", str(out)]) == 0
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
        'Scenario: `map = "t_junction"`, `map_options = {"closed": "E"}`; every other setting '
        "is the default" in (out / "results.md").read_text()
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
        ("training_seeds = [0, 1]", "training_seeds = 0", "training_seeds must be a list"),
        ("oracle_budget = 300", "", r"missing key\(s\) \['oracle_budget'\]"),
        ('"solo", ', "", "controls: 'task-best' needs 'solo'"),
        ("reference_processes = 2", 'asking_rule = "sometimes"', "asking_rule must be one of"),
        ("sb3_timesteps = 300", '[executor]\nkind = "slurm"', "executor must be a table"),
        (
            "reference_processes = 2",
            'sim_args = "--concurrent 4"',
            "sim_args must be a list of strings",
        ),
        (
            "calibration_seeds = [900_000, 900_010]",
            "calibration_seeds = [0, 10]",
            "calibration_seeds must be .* disjoint from test_seeds",
        ),
        (
            "lookahead_screen = 2",
            "lookahead_screen = 2\nlookahead_holds = [0, 30, 0]",
            "lookahead_holds must be a non-empty list of distinct integers",
        ),
        # checked at load as the programs will check them, not when the first cell fails
        ("random_episodes = 4", 'credit = "bogus"', r"\[sac\]: .*credit"),
        ("random_episodes = 4", "nosuch = 1", r"\[sac\]: unknown SAC setting\(s\) \['nosuch'\]"),
        ("reference_processes = 2", 'sim_args = ["--bogus"]', r"sim_args \['--bogus'\]: "),
        (
            "reference_processes = 2",
            'sim_args = ["--no-context-estimate"]',
            "the suite's in-process cells cannot follow it",
        ),
    ],
)
def test_a_badly_typed_suite_is_one_clear_error(tmp_path, old, new, message):
    assert old in TINY
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace(old, new).format(extra=""))
    with pytest.raises(ValueError, match=message):
        Suite.load(path)


def _by_task(ng: dict[str, float], tasks: list[str]) -> dict[str, dict]:
    return {c: {t: {"n_g": v} for t in [*tasks, "all"]} for c, v in ng.items()}


def _paired(outcomes: dict[str, list[bool]], pairs: list[tuple[str, str]], tasks: list[str]):
    """Paired tests of constructed outcomes, the same list for every task and for all."""
    return {
        f"{a} vs {b} / {t}": mcnemar(outcomes[a], outcomes[b])
        for a, b in pairs
        for t in [*tasks, "all"]
    }


def test_biased_target_met_not_met_undecided_by_the_paired_interval():
    team = load_team("distracted_none")  # the AI is error-free
    tasks = ["left"]
    free = [True] * 900 + [False] * 100
    outcomes = {
        "solo-ai": free,
        "sac-s0": free,  # 0 discordant of 1000: within 5 points, shown
        "sac-s1": [not x for x in free[:200]] + free[200:],  # 200 discordant, all against it
    }
    paired = _paired(outcomes, [("sac-s0", "solo-ai"), ("sac-s1", "solo-ai")], tasks)
    # 0 discordant of 20 (the quick suite's n): too few to show anything
    paired["sac-s2 vs solo-ai / left"] = mcnemar(free[:20], free[:20])
    got = targets(team, ["sac-s0", "sac-s1", "sac-s2"], {}, paired, tasks)
    assert {k: v["verdict"] for k, v in got.items()} == {
        "sac-s0": "met",
        "sac-s1": "not met",
        "sac-s2": "undecided",
    }
    assert "n too small to decide" in got["sac-s2"]["why"]


def test_mixed_targets_decided_by_the_paired_interval():
    team = load_team("night1_colorblind1")  # both drivers degraded: a mixed team
    tasks = ["left", "straight"]
    base = [True] * 600 + [False] * 400
    better = [True] * 700 + [False] * 300  # 100 more goals, none fewer: clearly above
    outcomes = {"solo-human": base, "solo-ai": base[::-1], "task-best": base, "sac-s0": better}
    outcomes["lookahead"] = better
    pairs = [("sac-s0", "solo-human"), ("sac-s0", "task-best"), ("sac-s0", "lookahead")]
    paired = _paired(outcomes, pairs, tasks)
    ng = {c: sum(v) / len(v) for c, v in outcomes.items()}
    got = targets(team, ["sac-s0"], _by_task(ng, tasks), paired, tasks)
    assert got["sac-s0"]["best_solo"] in ("solo-human", "solo-ai")
    assert got["sac-s0"]["verdict"] == "met"
    assert got["sac-s0 vs task-best"]["verdict"] == "met"  # clear gain: superiority needed
    assert got["sac-s0 vs lookahead"]["verdict"] == "met" and got["sac-s0 vs lookahead"][
        "share"
    ] == pytest.approx(1.0)
    # worse than the lookahead by 20 % of its n_g: NOT met; a small sample: undecided
    outcomes["sac-s0"] = [True] * 560 + [False] * 440
    paired = _paired(outcomes, pairs, tasks)
    ng["sac-s0"] = 0.56
    got = targets(team, ["sac-s0"], _by_task(ng, tasks), paired, tasks)
    assert got["sac-s0 vs lookahead"]["verdict"] == "not met"
    assert got["sac-s0"]["verdict"] == "not met"  # significantly worse than the best solo
    assert got["sac-s0"]["significantly_worse_on"] == tasks


def test_the_report_names_every_non_default_scenario_setting():
    default = ScenarioConfig().to_mapping()
    assert scenario_lines(default) == [] and scenario_lines(None) == []
    line = scenario_lines({**default, "n_background": 4, "team_speed": [5.0, 8.0]})[0]
    assert "`n_background = 4`" in line and "`team_speed = [5.0, 8.0]`" in line
    assert "map" not in line.split(";")[0]  # a default setting is not named


def test_one_aggregate_row_after_the_last_of_its_seeds():
    row = {
        "n_g": 0.5,
        "ci95": [0.2, 0.8],
        "decisions": 2.0,
        "onsets": dict.fromkeys(CUE_COSTS, 0.0),
    }
    per = {"left": row, "all": row}
    t = {
        "oracle": {},
        "controls": {"sac-s10": per, "sac-s2": per, "solo-ai": per},  # the cells' file order
        "aggregates": {
            "sac": {
                "seeds": ["sac-s2", "sac-s10"],
                "tasks": {x: {"n_g": 0.5, "ci95": [0.3, 0.7]} for x in ("left", "all")},
            }
        },
    }
    rows = control_rows(t, ["left"])
    assert [r.split(" | ")[0] for r in rows] == [
        "| sac-s10",
        "| sac-s2",
        "| **sac** (mean of 2 seeds, bootstrap)",
        "| solo-ai",
    ]
    assert "0.500 [0.30, 0.70]" in rows[2]

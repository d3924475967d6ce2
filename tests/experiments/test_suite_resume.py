"""Resuming a suite folder: a cell is reused only if it is this suite's and this team's, and
a damaged or odd file in the folder is one line naming it (never a traceback)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from suite_testlib import THREE_DRIVERS, TINY, cell_files

from experiments.suite import Suite, main

SOLO = """
name = "solo"
teams = ["distracted_none"]
tasks = ["left"]
controls = ["solo"]
test_seeds = [0, 2]
train_seed0 = 100_000
train_episodes = 30
training_seeds = [0]
oracle_budget = 200
"""


def test_resuming_after_a_team_file_or_the_test_seeds_changed_runs_the_cells_again(tmp_path):
    """A finished cell is reused only if it is this team's, on these (task, seed) pairs: an
    edited team file or other test seeds would otherwise be reported from the old episodes."""
    team_file = tmp_path / "pair.toml"
    team_file.write_text(THREE_DRIVERS.split("[drivers.copilot]")[0])
    text = TINY.format(extra="").replace('["distracted_none"]', json.dumps([str(team_file)]))
    text = text.replace(
        '["solo", "task-best", "random", "sac", "sac-first", "lookahead", "oracle"]',
        '["solo"]',
    )
    suite_file, out = tmp_path / "s.toml", tmp_path / "out"
    suite_file.write_text(text)

    def header(cell: str) -> dict:
        path = out / "cells" / "three_on_a_t" / f"{cell}.jsonl"
        return json.loads(path.read_text().splitlines()[0])

    assert main([str(suite_file), "--out", str(out)]) == 0
    team_file.write_text(team_file.read_text().replace("p0 = 0.35", "p0 = 0.5"))
    assert main([str(suite_file), "--out", str(out)]) == 0
    for cell in ("solo-ai", "solo-human"):  # the whole team's cells, not only the edited driver's
        assert header(cell)["team_spec"]["drivers"]["ai"]["context"]["p0"] == 0.5, cell
    suite_file.write_text(text.replace("test_seeds = [0, 3]", "test_seeds = [0, 2]"))
    assert main([str(suite_file), "--out", str(out)]) == 0
    per = json.loads((out / "results.json").read_text())["teams"][0]["controls"]
    assert {c: per[c]["all"]["n"] for c in per} == dict.fromkeys(per, 4)
    assert header("solo-human")["seeds"] == "0:2"


def test_team_names_that_cannot_be_a_cells_folder_are_one_clear_error(tmp_path):
    base = TINY.format(extra="")
    for body, message in (
        ('name = "../../escaped"', "its name must match"),
        ('name = "..x"', "may not start with '.'"),
    ):
        team = tmp_path / "bad_team.toml"
        team.write_text(THREE_DRIVERS.replace('name = "three_on_a_t"', body))
        path = tmp_path / "bad.toml"
        path.write_text(base.replace('["distracted_none"]', json.dumps([str(team)])))
        with pytest.raises(ValueError, match=message):
            Suite.load(path)
    twin = tmp_path / "twin.toml"
    twin.write_text(THREE_DRIVERS.replace('name = "three_on_a_t"', 'name = "distracted_none"'))
    path = tmp_path / "twins.toml"
    path.write_text(base.replace('["distracted_none"]', json.dumps(["distracted_none", str(twin)])))
    with pytest.raises(ValueError, match="have the same name 'distracted_none'"):
        Suite.load(path)


@pytest.fixture(scope="module")
def solo_run(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("solo")
    suite_file = tmp / "solo.toml"
    suite_file.write_text(SOLO)
    assert main([str(suite_file), "--out", str(tmp / "out"), "-q"]) == 0
    return suite_file, tmp / "out"


CELL = "cells/distracted_none/solo-ai"
DAMAGES = [
    ("scenario.json", "truncate", "scenario.json: cannot be read back"),
    ("wall_time.json", "truncate", "wall_time.json: cannot be read back"),
    (f"{CELL}.time.json", "truncate", "solo-ai.time.json: cannot be read back"),
    (f"{CELL}.time.json", "[1]", "solo-ai.time.json: not a JSON object"),
    (f"{CELL}.jsonl", "folder", "is a folder where a cell's results go"),
    (f"{CELL}.jsonl", "binary", "solo-ai.jsonl: not a results file (not UTF-8 text"),
]


@pytest.mark.parametrize(
    ("name", "damage", "message"), DAMAGES, ids=[f"{n} {d}" for n, d, _ in DAMAGES]
)
def test_a_damaged_file_in_the_folder_is_one_line_naming_it(
    solo_run, tmp_path, capsys, name, damage, message
):
    suite_file, done = solo_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    target = out / name
    if damage == "truncate":
        target.write_text(target.read_text()[:10])
    elif damage == "folder":
        target.unlink()
        target.mkdir()
    elif damage == "binary":
        target.write_bytes(b"\xff\xfe")
    else:
        target.write_text(damage)
    assert main([str(suite_file), "--out", str(out), "-q"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and message in err[0] and err[0].startswith("hybrid-suite: "), err


def test_a_record_that_is_no_episode_runs_its_cell_again(solo_run, tmp_path):
    """A line that is JSON but not an episode of the suite's pairs: the cell is not complete."""
    suite_file, done = solo_run
    out = tmp_path / "out"
    shutil.copytree(done, out)
    cell = out / f"{CELL}.jsonl"
    cell.write_text(cell.read_text() + '{"type": "episode"}\n')
    assert main([str(suite_file), "--out", str(out), "-q"]) == 0
    assert '{"type": "episode"}' not in cell.read_text()
    assert cell_files(out) == cell_files(done)  # the same episodes, run again

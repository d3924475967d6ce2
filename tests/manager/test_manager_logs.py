"""The training logs: one episode row definition shared by the JSONL log, the CSV file and
TensorBoard; a resumed run's logs read as one run; a missing tensorboard package is one line."""

from __future__ import annotations

import json
import math
import sys

import pytest
from sac_testlib import EPISODES, csv_rows, resume, trained
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from manager_agent.learning.logs import FIELD_NAMES, TrainingLog, episode_row, open_tensorboard
from manager_agent.policies.sac_manager import SACManager


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    m = trained(2, csv_path=d / "log.csv", log_path=d / "log.jsonl", tensorboard_dir=d / "tb")
    m.log({"eval_after": EPISODES, "n_g": 0.75, "n": 12})
    m.close()
    return d


def test_jsonl_and_csv_hold_the_same_rows_of_the_same_fields(logged):
    records = [json.loads(x) for x in (logged / "log.jsonl").read_text().splitlines()]
    episodes, evals = records[:-1], records[-1:]
    assert [r["episode"] for r in episodes] == list(range(1, EPISODES + 1))
    assert evals[0]["eval_after"] == EPISODES and evals[0]["n_g"] == 0.75
    assert all(list(r)[: len(FIELD_NAMES)] == list(FIELD_NAMES) for r in episodes)
    rows = csv_rows(logged / "log.csv", without=())
    assert list(rows[0]) == [*FIELD_NAMES, "share_human", "share_ai"]
    for rec, row in zip(episodes, rows, strict=True):
        for k in FIELD_NAMES:
            want = "" if rec[k] is None else rec[k]
            got = row[k] if isinstance(want, str) else type(want)(row[k])
            assert got == want, k  # floats as repr: read back exactly
        assert float(row["share_ai"]) == rec["shares"]["ai"]
    learn = [r for r in episodes if r["phase"] == "learn"]
    assert learn and all(math.isfinite(r["critic_loss"]) and r["updates"] > 0 for r in learn)
    assert episodes[0]["critic_loss"] is None  # before learning: empty, not missing


def test_tensorboard_has_every_numeric_field_per_episode(logged):
    acc = EventAccumulator(str(logged / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    numeric = {"return", "decisions", "updates", "critic_loss", "alpha", "entropy", "wall_s"}
    assert {f"train/{k}" for k in numeric} | {"train/goal", "share/ai", "eval/n_g"} <= tags
    ret = acc.Scalars("train/return")
    assert [e.step for e in ret] == list(range(1, EPISODES + 1))
    records = [json.loads(x) for x in (logged / "log.jsonl").read_text().splitlines()]
    assert [e.value for e in ret] == pytest.approx([r["return"] for r in records[:-1]])
    assert [(e.step, e.value) for e in acc.Scalars("eval/n_g")] == [(EPISODES, 0.75)]


def test_a_resumed_run_purges_what_tensorboard_got_after_the_checkpoint(tmp_path):
    tb, folder = tmp_path / "tb", tmp_path / "ck"
    trained(2, episodes=10, checkpoint_every=4, checkpoint_dir=folder, tensorboard_dir=tb)
    m = SACManager(seed=2, checkpoint=folder, tensorboard_dir=tb)
    resume(m)
    m.close()
    acc = EventAccumulator(str(tb))
    acc.Reload()
    assert [e.step for e in acc.Scalars("train/return")] == list(range(1, EPISODES + 1))


def test_an_unknown_row_field_is_an_error():
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['retrun'\]"):
        episode_row({"retrun": 1.0}, {})


def test_a_csv_of_another_kind_is_refused_before_anything_is_written(tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="is not a training log of this format"):
        SACManager(csv_path=other)
    assert other.read_text() == "a,b\n1,2\n"


def test_tensorboard_missing_is_one_clear_error(monkeypatch, tmp_path):
    for name in ("tensorboard", "torch.utils.tensorboard"):
        monkeypatch.setitem(sys.modules, name, None)  # as if the package were not installed
    with pytest.raises(ValueError, match=r"needs the tensorboard package: pip install"):
        open_tensorboard(tmp_path / "tb")
    with pytest.raises(ValueError, match="tensorboard"):
        TrainingLog(tensorboard_dir=tmp_path / "tb")
    assert not (tmp_path / "tb").exists()


def test_a_csv_of_another_team_is_refused_at_the_first_hello_before_any_episode(tmp_path):
    """The per-driver share columns differ: found when the drivers are known, not after an
    episode has been counted (which would also skip its checkpoint)."""
    from protocol import make_hello

    log = tmp_path / "run.csv"
    log.write_text(",".join([*FIELD_NAMES, "share_alice", "share_bob"]) + "\n")
    m = SACManager(csv_path=log)
    hello = make_hello(
        "sim-x",
        team="t",
        drivers=("human", "ai"),
        tasks=("left",),
        obs_names=("a",),
        obs_units=("",),
    )
    with pytest.raises(ValueError, match="has the columns"):
        m._ensure(hello)
    assert m.episodes_done == 0 and m.nets is None

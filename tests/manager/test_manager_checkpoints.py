"""Periodic checkpoints: atomic, resumable exactly (also after kill -9 of a real training
process), one-line errors for old or foreign files, and settings given with a checkpoint either
applied or refused, never dropped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import torch
from sac_testlib import CLI, EPISODES, SMALL, csv_rows, resume, same_nets, trained

from manager_agent.learning import checkpoints as ckpt
from manager_agent.managers.loading import load_manager
from manager_agent.policies.sac import SACConfig
from manager_agent.policies.sac_checkpoints import CHECKPOINT_FORMAT
from manager_agent.policies.sac_manager import SACManager

SEED = 4


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[dict, Path, Path]:
    """The reference: EPISODES episodes in one go; its final state, CSV and JSONL logs."""
    d = tmp_path_factory.mktemp("whole")
    m = trained(SEED, csv_path=d / "log.csv", log_path=d / "log.jsonl")
    m.close()
    return m.state(), d / "log.csv", d / "log.jsonl"


def test_abandoned_run_resumes_from_its_last_checkpoint_exactly(tmp_path, uninterrupted):
    whole, whole_csv, whole_jsonl = uninterrupted
    logs = {"csv_path": tmp_path / "log.csv", "log_path": tmp_path / "log.jsonl"}
    folder = tmp_path / "ck"
    # a run that dies after episode 10 without close(): its last checkpoint is after episode 8
    trained(SEED, episodes=10, checkpoint_every=4, checkpoint_dir=folder, **logs)
    assert [n for n, _ in ckpt.snapshots(folder)] == [4, 8]
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
    m = SACManager(seed=SEED, checkpoint=folder, **logs)  # the folder: its latest.pt
    assert (m.episodes_done, m.phase()) == (8, "learn")
    resume(m)
    m.close()
    assert m.updates == whole["updates"] == 9 * SMALL["updates_per_episode"]
    assert same_nets(m.state(), whole)
    for name in ("actor_opt", "critic_opt"):
        a, b = m.state()[name]["state"], whole[name]["state"]
        assert all(torch.equal(a[k]["exp_avg_sq"], b[k]["exp_avg_sq"]) for k in a)
    # the logs read as one uninterrupted run: episodes 9 and 10 of the dead run are gone
    assert csv_rows(logs["csv_path"]) == csv_rows(whole_csv)
    lines = [json.loads(x) for x in logs["log_path"].read_text().splitlines()]
    ref = [json.loads(x) for x in whole_jsonl.read_text().splitlines()]
    assert [r["episode"] for r in lines] == list(range(1, EPISODES + 1))
    assert [{**r, "wall_s": 0} for r in lines] == [{**r, "wall_s": 0} for r in ref]


def test_kill_9_of_a_real_training_process_then_resume(tmp_path, uninterrupted):
    """train_inprocess killed by SIGKILL after its first periodic checkpoint; the run resumed
    from the checkpoint folder ends with the nets of the uninterrupted run."""
    whole, whole_csv, _ = uninterrupted
    folder, log = tmp_path / "ck", tmp_path / "log.csv"
    cmd = [sys.executable, "-m", "experiments.train_inprocess", *CLI, "--seed", str(SEED)]
    periodic = ["--checkpoint-every", "2", "--checkpoint-dir", str(folder), "--csv", str(log)]
    proc = subprocess.Popen(
        [*cmd, *periodic],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while (
        not (folder / ckpt.LATEST).exists() and proc.poll() is None and time.monotonic() < deadline
    ):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL, "it finished before it could be killed"
    latest = torch.load(folder / ckpt.LATEST, weights_only=True)  # never half-written
    assert latest["episodes_done"] < EPISODES
    for _, snap in ckpt.snapshots(folder):  # a kill mid-write leaves a temporary file only
        torch.load(snap, weights_only=True)
    resumed = [*periodic, "--resume", str(folder), "--save", str(tmp_path / "end.pt")]
    done = subprocess.run(
        [*cmd, *resumed],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "95 % Wilson" in done.stdout
    assert same_nets(torch.load(tmp_path / "end.pt", weights_only=True), whole)
    assert csv_rows(log) == csv_rows(whole_csv)
    assert [n for n, _ in ckpt.snapshots(folder)] == list(range(2, EPISODES, 2))
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_a_write_that_fails_never_replaces_the_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "latest.pt"
    ckpt.save_atomically({"format": CHECKPOINT_FORMAT, "n": 1}, path)

    def half_then_die(obj, f):
        f.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", half_then_die)
    with pytest.raises(OSError, match="disk full"):
        ckpt.save_atomically({"format": CHECKPOINT_FORMAT, "n": 2}, path)
    monkeypatch.undo()
    assert torch.load(path, weights_only=True)["n"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["latest.pt"]


def test_an_old_or_foreign_checkpoint_is_one_clear_error(tmp_path):
    old = tmp_path / "old.pt"
    torch.save({"format": 1, "actor": {}}, old)
    with pytest.raises(
        ValueError, match=r"format 1 is not supported \(this version reads formats 2, 3 or 4\)"
    ):
        SACManager(checkpoint=old)
    foreign = tmp_path / "model.pt"
    torch.save([1, 2, 3], foreign)
    with pytest.raises(ValueError, match="format 'list' is not supported"):
        SACManager(checkpoint=foreign)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("saved") / "ck"
    trained(SEED, episodes=6, checkpoint_every=3, checkpoint_dir=folder)
    return folder


def test_sac_settings_given_with_a_checkpoint_must_agree(saved):
    with pytest.raises(ValueError, match=r"trained with hidden = 16 \(given 32\): SAC settings"):
        SACManager(checkpoint=saved, hidden=32)
    with pytest.raises(ValueError, match=r"tau = 0\.05 \(given 0\.5\)"):
        SACManager(checkpoint=saved, sac={"tau": 0.5}, greedy=True)
    with pytest.raises(ValueError, match="trained with autotune = True"):
        SACManager(checkpoint=saved, config=SACConfig(**{**SMALL, "autotune": False}))
    # the same values are fine, an integer for a float too
    m = SACManager(checkpoint=saved, seed=SEED, hidden=16, tau=0.05, sac={"per_eps": 0.001})
    assert m.episodes_done == 6


def test_the_seed_of_a_resumed_training_run_is_the_checkpoints(saved):
    with pytest.raises(ValueError, match="continues the random streams of seed 4; seed 7"):
        SACManager(checkpoint=saved, seed=7)
    assert SACManager(checkpoint=saved).seed == SEED
    assert SACManager(checkpoint=saved, seed=7, greedy=True).greedy  # no draws when greedy


def test_manager_settings_given_with_a_checkpoint_apply(saved, tmp_path):
    log = tmp_path / "eval.csv"
    m = SACManager(checkpoint=saved, greedy=True, first_choice=True, csv_path=log)
    assert m.greedy and m.first_choice and m.phase() == "greedy"
    m.close()
    text = f'checkpoint = "{saved}"\ncheckpoint_every = 2\ncheckpoint_dir = "{tmp_path / "more"}"\n'
    m = load_manager("sac", seed=SEED, **tomllib.loads(text))
    assert m.checkpoint_every == 2 and m.checkpoint_dir == tmp_path / "more"


def test_a_snapshot_is_for_evaluation_and_latest_for_training(saved):
    snap = dict(ckpt.snapshots(saved))[3]
    assert snap.stat().st_size < (saved / ckpt.LATEST).stat().st_size
    assert SACManager(checkpoint=snap, greedy=True).episodes_done == 3
    with pytest.raises(ValueError, match=r"policy snapshot without its replay.*latest\.pt"):
        SACManager(checkpoint=snap)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"checkpoint_every": 5}, "checkpoint_every and checkpoint_dir go together"),
        ({"checkpoint_dir": "x"}, "checkpoint_every and checkpoint_dir go together"),
        ({"checkpoint_every": True, "checkpoint_dir": "x"}, "checkpoint_every must be an integer"),
        ({"checkpoint_every": -1, "checkpoint_dir": "x"}, "checkpoint_every must be an integer"),
    ],
)
def test_bad_checkpoint_settings_are_one_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SACManager(**kwargs)


def test_integers_are_floats_and_bools_never_numbers(tmp_path):
    cfg = SACConfig(tau=1, actor_lr=1, per_alpha=0)
    assert (cfg.tau, cfg.actor_lr, cfg.per_alpha) == (1.0, 1.0, 0.0)
    assert all(isinstance(v, float) for v in (cfg.tau, cfg.actor_lr, cfg.per_alpha))
    toml = tmp_path / "sac.toml"
    toml.write_text("[sac]\ntau = 1\ngrad_clip = 5\n")
    m = load_manager("sac", seed=0, **tomllib.loads(toml.read_text()))
    assert m.cfg.tau == 1.0 and isinstance(m.cfg.grad_clip, float)
    assert SACManager(config=toml).cfg.tau == 1.0
    for bad in ({"tau": True}, {"actor_lr": False}, {"hidden": True}):
        with pytest.raises(ValueError, match=f"SAC setting {next(iter(bad))} must be"):
            SACConfig(**bad)

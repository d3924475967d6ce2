"""Is SAC training bit-reproducible with one simulator and one seed? In-process (the harness of
experiments.train_inprocess) and over Zenoh (the real sim-server and manager-agent programs):
two runs, the saved nets compared exactly. And an attempt the simulator aborts and runs again
(a late reply under load) must not change what the manager learns."""

from __future__ import annotations

from pathlib import Path

import torch
from sac_testlib import SMALL, TEAM, csv_rows, same_nets, trained

from experiments.processes import run_cell
from experiments.train_inprocess import PAPER, SIM_ID, TRAIN_SEED0, hello_for, play, to_event
from manager_agent.managers.base import Decision
from manager_agent.policies.sac_manager import SACManager
from sim_server.episodes import Scenario
from sim_server.teams import load_team


def test_in_process_training_is_bit_reproducible():
    a, b, other = trained(1), trained(1), trained(2)
    assert a.updates > 0
    assert same_nets(a.state(), b.state())
    assert not same_nets(a.state(), other.state())  # the comparison can fail


def _aborted_attempt(m: SACManager, hello, team, scenario, task: str, seed: int, index: int):
    """The first two decisions of an episode, then the simulator gives up on it."""
    ep = PAPER.episode(scenario, team, task, seed)
    point = ep.next_point()
    m.episode_start(hello, to_event(index, ep, point))
    for _ in range(2):
        if point.terminal:
            break
        ep.delegate(m.decide(Decision(hello, to_event(index, ep, point))))
        point = ep.next_point()
    m.episode_dropped(SIM_ID, index, "no delegation within 5 s")


def test_an_aborted_and_rerun_attempt_changes_nothing(tmp_path):
    team, scenario = load_team(TEAM), Scenario()
    hello = hello_for(team, scenario)
    clean = trained(3, csv_path=tmp_path / "clean.csv")
    clean.close()
    m = SACManager(seed=3, csv_path=tmp_path / "rerun.csv", **SMALL)
    index = 0
    for k in range(13):
        task = scenario.tasks[k % len(scenario.tasks)]
        seed = TRAIN_SEED0 + k  # the seeds train() plays
        if k in (3, 5, 9):  # in the random phase and while learning (draws from pi)
            _aborted_attempt(m, hello, team, scenario, task, seed, index)
            index += 1
        play(m, hello, team, scenario, task, seed, index)
        index += 1
    m.close()
    assert same_nets(m.state(), clean.state())
    assert csv_rows(tmp_path / "rerun.csv") == csv_rows(tmp_path / "clean.csv")


def _zenoh_run(folder: Path) -> dict:
    folder.mkdir()
    cfg = folder / "sac.toml"
    sac = "\n".join(f"{k} = {v}" for k, v in SMALL.items())
    cfg.write_text(
        f'save_path = "{folder / "sac.pt"}"\ncsv_path = "{folder / "log.csv"}"\n[sac]\n{sac}\n'
    )
    code = run_cell(
        team=TEAM,
        seeds="0:4",
        tasks="left,right,straight",
        results=folder / "results.jsonl",
        manager="sac",
        manager_config=cfg,
        manager_seed=5,
        quiet=True,
    )
    assert code == 0
    return torch.load(folder / "sac.pt", weights_only=True)


def test_training_over_zenoh_is_bit_reproducible(tmp_path):
    """Two real sim-server + manager-agent runs with the same seeds: the same nets, the same
    per-episode rows (returns, losses, ...), wall time aside; the same nets as in-process."""
    first, second = _zenoh_run(tmp_path / "a"), _zenoh_run(tmp_path / "b")
    assert first["updates"] > 0 and first["episodes_done"] == 12
    assert same_nets(first, second)
    assert csv_rows(tmp_path / "a" / "log.csv") == csv_rows(tmp_path / "b" / "log.csv")
    # and the in-process harness, given the simulator's order of episodes, trains the same nets
    team, scenario = load_team(TEAM), Scenario()
    hello = hello_for(team, scenario)
    m = SACManager(seed=5, **SMALL)
    order = [(task, seed) for seed in range(4) for task in ("left", "right", "straight")]
    for index, (task, seed) in enumerate(order):
        play(m, hello, team, scenario, task, seed, index)
    assert same_nets(m.state(), first)

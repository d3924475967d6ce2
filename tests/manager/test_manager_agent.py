"""The agent's bookkeeping when a manager fails: one simulator's events that the manager cannot
take spoil that simulator's episodes only (synthetic hellos and events: no simulator needed)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from sac_testlib import synthetic_event

from manager_agent.agent import Agent
from manager_agent.managers.base import Decision, Manager
from manager_agent.policies.sac_manager import SACManager
from protocol import Hello, Intervention, make_hello

OBS_DIM = 4


def hello(sim_id: str) -> Hello:
    return make_hello(
        sim_id,
        team="t",
        drivers=("human", "ai"),
        tasks=("left",),
        obs_names=tuple(f"o{i}" for i in range(OBS_DIM)),
        obs_units=("1",) * OBS_DIM,
    )


def event(sim_id: str, episode: int, seq: int, value: float = 0.1, end: bool = False):
    return synthetic_event(sim_id, episode, seq, (value,) * OBS_DIM, end)


def episodes(sims: dict[str, float], n: int, decisions: int = 3):
    """``n`` episodes of every simulator in ``sims`` (sim id -> the value of its obs), their
    events interleaved one batch per step, as a batched link would hand them over."""
    for ep in range(n):
        for seq in range(decisions + 1):
            end = seq == decisions
            yield [(hello(s), event(s, ep, seq, v, end)) for s, v in sims.items()]


def finite(m: SACManager) -> bool:
    return all(bool(torch.isfinite(p).all()) for p in m.nets.actor.parameters())


def test_a_peer_with_huge_obs_spoils_only_its_own_episodes() -> None:
    """1e300 is a valid float64 on the wire; in a shared learner's float32 replay it would
    turn every net into NaN. The agent refuses that simulator's events alone."""
    lines: list[str] = []
    m = SACManager(seed=0, solo_episodes=1, random_episodes=1, hidden=8, batch_size=4)
    agent = Agent(m, log=lines.append)
    for batch in episodes({"honest": 0.1, "hostile": 1e300}, 6):
        answers = agent.handle_batch(batch)
        if not batch[0][1].terminal:
            assert answers[0] in ("human", "ai") and answers[1] is None
    assert m.updates > 0 and finite(m)
    assert m.episodes_done == 6  # the honest simulator's, every one learned from
    assert agent.stats.episodes_ended == 12
    assert any("input o0 = 1e+300: the input's norm is beyond 1000" in line for line in lines)


def test_a_refused_event_leaves_the_other_simulators_draws_as_they_were() -> None:
    """In the random phase each episode draws from its own stream: a batch that fails on a
    hostile event and is asked again decision by decision must give the honest simulator
    the answers it gets when the events come one at a time (nothing drawn twice)."""

    def answers(batched: bool) -> list[str | None]:
        m = SACManager(seed=0, solo_episodes=0, random_episodes=100, hidden=8, batch_size=4)
        agent = Agent(m, log=lambda _line: None)
        out = []
        for batch in episodes({"honest": 0.1, "hostile": 1e300}, 3):
            if batched:
                out.append(agent.handle_batch(batch)[0])
            else:
                each = [agent.handle(h, e) for h, e in batch]  # every event, in order
                out.append(each[0])
        return out

    assert answers(batched=True) == answers(batched=False)


class _BrokenBatch(Manager):
    """A manager whose own decide_batch always fails, while decide works."""

    name = "broken-batch"

    def decide(self, decision: Decision) -> str:
        return "ai"

    def decide_batch(self, decisions: list[Decision]) -> list[str]:
        raise RuntimeError("a bug in the batched path")


def test_a_broken_decide_batch_is_said_not_hidden_by_the_fallback() -> None:
    lines: list[str] = []
    agent = Agent(_BrokenBatch(), log=lines.append)
    batch = next(episodes({"a": 0.1, "b": 0.1}, 1))
    assert agent.handle_batch(batch) == ["ai", "ai"]
    assert lines == [
        "manager-agent: broken-batch failed to decide a batch (RuntimeError: a bug in the "
        "batched path); answered one decision at a time"
    ]


class _FailsFor(Manager):
    """A user's manager that cannot decide for, or learn from, one simulator."""

    name = "fails-for"

    def __init__(self, bad: str) -> None:
        self.bad, self.ended = bad, []

    def decide(self, decision: Decision) -> str:
        if decision.event.sim_id == self.bad:
            raise ZeroDivisionError("float division by zero")
        return "ai"

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        if event.sim_id == self.bad:
            raise OSError(28, "No space left on device")
        self.ended.append(event.sim_id)


def test_one_simulators_failure_leaves_the_rest_of_its_batch_answered() -> None:
    lines: list[str] = []
    manager = _FailsFor("bad")
    agent = Agent(manager, log=lines.append)
    for batch in episodes({"a": 0.1, "bad": 0.1, "b": 0.1}, 2):
        answers = agent.handle_batch(batch)
        if not batch[0][1].terminal:
            assert answers == ["ai", None, "ai"]
    # Every episode ended (an --episodes count is reached), the failing ones in one line each.
    assert agent.stats.episodes_ended == 6 and manager.ended == ["a", "b"] * 2
    ends = [line for line in lines if "failed to end the episode" in line]
    assert len(ends) == 2 and all(line.count("\n") == 0 for line in ends)
    assert any("fails-for failed to decide (ZeroDivisionError" in line for line in lines)


def test_a_checkpoint_dir_that_cannot_hold_checkpoints_is_refused_at_the_start(
    tmp_path: Path,
) -> None:
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    with pytest.raises(ValueError, match=r"checkpoint_dir '.*afile': File exists"):
        SACManager(checkpoint_every=1, checkpoint_dir=a_file)
    SACManager(checkpoint_every=1, checkpoint_dir=tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir()


def test_a_decay_of_zero_on_the_wire_is_the_limit_not_an_error() -> None:
    from protocol.perception import exp_decay

    assert exp_decay(0.0, 0.0) == 1.0 and exp_decay(3.0, 0.0) == 0.0
    assert exp_decay(3.0, math.inf) == 1.0

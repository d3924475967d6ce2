"""ConcurrentRun's bookkeeping when the run ends for want of a manager between two episodes.

The channel here is scripted: the moment the manager vanishes (right after one slot's episode
ends, while the other slots wait for their replies) cannot be hit reliably with real sessions,
whose liveliness travels asynchronously. The real channel's behaviour is tested in
tests/protocol/test_protocol_concurrent.py and the runs over real processes in
tests/process/test_process_concurrent.py.
"""

from __future__ import annotations

import pytest

from protocol import Delegation, KeySpace
from sim_server.episodes import Scenario, load_scenario
from sim_server.results import ResultsWriter, read_results
from sim_server.server import EpisodeRunner, ManagerUnavailable
from sim_server.teams import load_team
from sim_server.wire import hello_for


class _VanishesAfterFirstEpisode:
    """Answers every posted event with the first driver; gone once a terminal is published."""

    def __init__(self, hello) -> None:
        self.keys, self.hello = KeySpace(), hello
        self.alive, self.posted, self.published, self.pending = True, [], [], {}

    def post(self, event) -> None:
        self.posted.append(event)
        self.pending[(event.episode, event.seq)] = event

    def wait(self, episode: int, seq: int, timeout_s: float | None = None):
        return Delegation.answer(self.pending.pop((episode, seq)), self.hello.drivers[0], "m")

    def publish(self, event) -> None:
        self.published.append(event)
        self.alive = self.alive and not event.terminal

    def managers_alive(self) -> set[str]:
        return {"m"} if self.alive else set()

    def wait_for_manager(self, timeout_s: float, manager_id: str | None = None) -> bool:
        return self.alive


def test_a_manager_gone_between_episodes_leaves_no_attempt_unrecorded(tmp_path) -> None:
    team, scenario = load_team("night1_colorblind1"), Scenario(load_scenario(None))
    chan = _VanishesAfterFirstEpisode(hello_for("sim-c", team, scenario, concurrent=4))
    path = tmp_path / "results.jsonl"
    writer = ResultsWriter(path, {"team": team.name})
    runner = EpisodeRunner(scenario, team, writer, log=lambda _m: None)
    with pytest.raises(ManagerUnavailable, match="no manager appeared"):
        runner.run_managed([("left", s) for s in range(8)], chan, 0.01, concurrent=4)
    writer.close()
    _, episodes = read_results(path)
    started = sorted({e.episode for e in chan.posted if e.seq == 0})
    assert started == [0, 1, 2, 3]
    # Every attempt started is recorded (one reached its end, the others aborted), and each
    # has its terminal event on the wire, so that a manager closes it too.
    assert sorted(e["episode"] for e in episodes) == started
    assert sum(e["outcome"] == "aborted" for e in episodes) == 3
    assert all("the run ends" in e["abort_reason"] for e in episodes if e["outcome"] == "aborted")
    assert sorted(e.episode for e in chan.published if e.terminal) == started

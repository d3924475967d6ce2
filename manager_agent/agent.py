"""The manager agent: a Manager behind a ManagerLink, with the bookkeeping the Manager should not
have to do (which episode an event belongs to, the episodic reward, dropped episodes).

It serves every simulator under its key prefix (or one), each with its own open episodes (a
simulator may run several at once: ``hello.episodes_at_once``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from manager_agent.learning.reward import EpisodeTally, RewardConfig, episodic_reward
from manager_agent.managers.base import Decision, Manager
from protocol import Hello, Intervention


@dataclass
class AgentStats:
    decisions: int = 0
    episodes_ended: int = 0
    goals: int = 0
    dropped: int = 0
    manager_errors: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)


@dataclass
class _Open:
    tally: EpisodeTally
    complete: bool  # heard from its start event; a partial episode is never learned from


class Agent:
    def __init__(self, manager: Manager, reward: RewardConfig | None = None, log=print) -> None:
        self.manager = manager
        self.reward = reward or RewardConfig()
        self.stats = AgentStats()
        self.ended = threading.Condition()
        self._open: dict[tuple[str, int], _Open] = {}
        self._log = log

    def handle(self, hello: Hello, event: Intervention) -> str | None:
        """The ManagerLink's handler: the driver for a non-terminal event, None otherwise.
        (The same steps as ``handle_batch`` for one event, without its lists: the hot path.)"""
        ep = self._track(hello, event)
        if ep is None:
            return None
        try:
            driver = self.manager.decide(Decision(hello, event))
        except Exception as exc:  # a user's manager must not take the agent down
            self._manager_failed(exc, 1)
            return None
        self.stats.decisions += 1
        return driver

    def handle_batch(self, items: list[tuple[Hello, Intervention]]) -> list[str | None]:
        """The batched handler: the events in arrival order, one ``decide_batch`` for the
        events that need a driver up to each episode's end. An end (where a learning manager
        learns) is booked after the decisions for the events that came before it and before
        those for the events after it, as ``handle`` one event at a time would: so the answers
        do not depend on how the events were split into batches (several episodes of one
        simulator in flight, protocol/README.md "Concurrent episodes")."""
        answers: list[str | None] = [None] * len(items)
        asked: list[tuple[int, Decision]] = []
        for i, (hello, event) in enumerate(items):
            if event.terminal and asked:
                self._decide(asked, answers)
                asked = []
            ep = self._track(hello, event)
            if ep is not None:
                asked.append((i, Decision(hello, event)))
        if asked:
            self._decide(asked, answers)
        return answers

    def _decide(self, asked: list[tuple[int, Decision]], answers: list[str | None]) -> None:
        """One ``decide_batch`` for ``asked``, written into ``answers`` by position. If it
        fails, each decision is asked alone: one simulator's event that the manager cannot
        decide must not leave the other simulators of the batch without an answer. (A manager
        without its own ``decide_batch`` is asked one decision at a time from the start, so
        that none is asked twice.)"""
        decisions = [d for _, d in asked]
        if type(self.manager).decide_batch is Manager.decide_batch:
            drivers = self._one_by_one(decisions)
        else:
            try:
                drivers = self.manager.decide_batch(decisions)
            except Exception as exc:  # a user's manager must not take the agent down
                drivers = self._one_by_one(decisions)
                if None not in drivers:  # the batch failed where each decision did not
                    self._log(
                        f"manager-agent: {self.manager.name} failed to decide a batch "
                        f"({type(exc).__name__}: {exc}); answered one decision at a time"
                    )
        for (i, _), driver in zip(asked, drivers, strict=True):
            answers[i] = driver
            self.stats.decisions += driver is not None

    def _one_by_one(self, decisions: list[Decision]) -> list[str | None]:
        """Each decision alone; one that fails gets no answer (and one line)."""
        drivers: list[str | None] = []
        for decision in decisions:
            try:
                drivers.append(self.manager.decide(decision))
            except Exception as exc:
                self._manager_failed(exc, 1)
                drivers.append(None)
        return drivers

    def _manager_failed(self, exc: Exception, n: int, what: str = "decide") -> None:
        self.stats.manager_errors += n
        self._log(
            f"manager-agent: {self.manager.name} failed to {what} ({type(exc).__name__}: {exc})"
        )

    def _track(self, hello: Hello, event: Intervention) -> _Open | None:
        """Book one event into its episode; the episode if it needs a decision, else None."""
        key = (event.sim_id, event.episode)
        if event.seq == 0:
            # A simulator runs at most episodes_at_once episodes: beyond, the oldest open ones
            # (in the order they opened) lost their terminal event.
            mine = [k for k in self._open if k[0] == event.sim_id]
            for old in mine[: max(0, len(mine) + 1 - hello.episodes_at_once)]:
                self._drop(old, "the simulator started another episode")
            self._open[key] = _Open(EpisodeTally(), complete=True)
            try:
                self.manager.episode_start(hello, event)
            except Exception as exc:  # as in decide: never learned from, one line, go on
                self._open[key].complete = False
                self._manager_failed(exc, 1, "start the episode")
        elif key not in self._open:
            self._open[key] = _Open(EpisodeTally(), complete=False)
        ep = self._open[key]
        ep.tally.add(event.onsets)
        if event.terminal:
            del self._open[key]
            self._end(hello, event, ep)
            return None
        return ep

    def sim_lost(self, sim_id: str) -> None:
        for key in [k for k in self._open if k[0] == sim_id]:
            self._drop(key, "the simulator vanished")

    def _end(self, hello: Hello, event: Intervention, ep: _Open) -> None:
        st = self.stats
        st.outcomes[event.outcome] = st.outcomes.get(event.outcome, 0) + 1
        if event.outcome == "aborted" or not ep.complete:
            why = "aborted by the simulator" if event.outcome == "aborted" else "joined mid-episode"
            self._dropped(event.sim_id, event.episode, why)
        else:
            reward = episodic_reward(event.outcome == "goal", ep.tally.onsets, self.reward)
            st.goals += event.outcome == "goal"
            try:
                self.manager.episode_end(hello, event, reward)
            except Exception as exc:  # as in decide: one line, and the episode still ended
                self._manager_failed(exc, 1, "end the episode")
        with self.ended:
            st.episodes_ended += 1
            self.ended.notify_all()

    def _drop(self, key: tuple[str, int], reason: str) -> None:
        del self._open[key]
        self._dropped(key[0], key[1], reason)

    def _dropped(self, sim_id: str, episode: int, reason: str) -> None:
        """Count, log (one line: an operator must see that learning skipped it) and tell the
        manager that an episode will not be learned from."""
        self.stats.dropped += 1
        self._log(f"manager-agent: dropped episode {episode} of {sim_id} ({reason})")
        self.manager.episode_dropped(sim_id, episode, reason)

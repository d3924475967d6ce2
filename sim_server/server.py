"""Running episodes for a remote manager (managed) or a fixed driver (solo), and recording them.

Managed: every point where β = 1 becomes an intervention event; non-terminal ones wait for the
delegation; the terminal one is published with its outcome and needs no reply. Faults:
- no manager at start: wait up to ``manager_wait_s``, say so, then stop (exit code 3); nothing
  is recorded as a success;
- the manager vanishes or does not answer in time mid-episode: the attempt is recorded as
  ``aborted`` (and an ``aborted`` terminal event is published); when a manager is back within
  ``manager_wait_s`` the same seed runs again from its start, so the set of seeds stays complete;
- a manager that stays alive but never answers (abstains, hangs without losing its lease):
  after ``max_attempts`` aborted attempts in a row of one episode the run stops (exit code 3)
  instead of recording aborted attempts for ever;
- replies the link does not apply (counted in the link stats sim-server prints at the end):
  for another episode or seq (``stale``, ``late``), a second one for an answered exchange
  (``duplicates``), malformed or invalid ones (``rejected``, by code, and reported back on the
  simulator's error key). The run goes on with the valid reply, or times out as above;
- several managers answering: the first valid delegation for the pending exchange wins and
  the others are ``duplicates``; with ``--accept-from ID`` only that manager's delegations
  count (the others: ``foreign``), and the simulator waits for that manager only;
- Ctrl-C / SIGTERM: the attempt in progress is not recorded, the file holds every finished
  episode (each line is flushed and fsynced), exit code 130 (sim_server.cli).
A finished episode is written to the results file *before* its terminal event is published, so
an interruption between the two can only leave the manager without an episode the file has,
never the file without one the manager learned from.
Solo: one driver throughout; β is still computed, so the would-be interventions are counted.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from protocol import DelegationChannel, Intervention, NoManagerError
from sim_server.episodes import Episode, EpisodeResult, Scenario
from sim_server.results import ResultsWriter
from sim_server.teams import Team
from sim_server.wire import to_event


class ManagerUnavailable(RuntimeError):
    pass


class Aborted(RuntimeError):
    pass


@dataclass
class RunStats:
    finished: int = 0
    goals: int = 0
    aborted: int = 0
    decisions: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)


class EpisodeRunner:
    def __init__(
        self,
        scenario: Scenario,
        team: Team,
        writer: ResultsWriter | None,
        *,
        asking_rule: str = "every_step",
        observe_contexts: bool = True,
        observe_detections: bool = False,
        log: Callable[[str], None] = lambda m: print(m, file=sys.stderr, flush=True),
    ) -> None:
        self.scenario, self.team, self.writer = scenario, team, writer
        self.asking_rule, self.observe_contexts = asking_rule, observe_contexts
        self.observe_detections = observe_detections
        self.stats = RunStats()
        self.log = log
        self._episode_counter = 0

    def _episode(self, task: str, seed: int) -> Episode:
        return Episode(
            self.scenario,
            self.team,
            task,
            seed,
            self.asking_rule,
            self.observe_contexts,
            observe_detections=self.observe_detections,
        )

    def _record(self, result: EpisodeResult, mode: str, **extra) -> None:
        st = self.stats
        st.outcomes[result.outcome] = st.outcomes.get(result.outcome, 0) + 1
        if result.outcome == "aborted":
            st.aborted += 1
        else:
            st.finished += 1
            st.goals += result.outcome == "goal"
        st.decisions += len(result.decisions)
        if self.writer is not None:
            self.writer.episode(result, mode=mode, **extra)

    # ------------------------------------------------------------------ solo
    def run_solo(self, episodes: Iterable[tuple[str, int]], driver: str) -> None:
        self.team.index(driver)  # a clear error before anything runs
        for task, seed in episodes:
            result = self._episode(task, seed).run(lambda _p: driver)
            self._record(result, "solo", episode=self._next_id(), solo_driver=driver)

    # ------------------------------------------------------------------ managed
    def run_managed(
        self,
        episodes: Iterable[tuple[str, int]],
        link: DelegationChannel,
        manager_wait_s: float,
        max_attempts: int = 5,
    ) -> None:
        for task, seed in episodes:
            attempts = 0
            while True:
                if attempts >= max_attempts:
                    raise ManagerUnavailable(
                        f"episode (seed {seed}, {task}) aborted {attempts} times in a row; "
                        "a manager is alive but does not answer"
                    )
                attempts += 1
                if not link.managers_alive():
                    self.log(f"sim-server: no manager alive; waiting up to {manager_wait_s:g} s")
                    if not link.wait_for_manager(manager_wait_s):
                        raise ManagerUnavailable(
                            f"no manager appeared within {manager_wait_s:g} s "
                            f"(prefix {link.keys.prefix!r}, sim {link.hello.sim_id!r})"
                        )
                episode_id = self._next_id()
                try:
                    result, events, terminal = self._managed_episode(task, seed, episode_id, link)
                except Aborted as exc:
                    self.log(
                        f"sim-server: episode {episode_id} (seed {seed}, {task}) aborted: {exc}; "
                        "it runs again from its start when a manager is back"
                    )
                    continue
                self._record(result, "managed", episode=episode_id, events=events)
                link.publish(terminal)  # after the record: see the module docstring
                break

    def _managed_episode(self, task: str, seed: int, episode_id: int, link: DelegationChannel):
        ep = self._episode(task, seed)
        sim_id, run = link.hello.sim_id, link.hello.run
        events: list[list] = []
        point = ep.next_point()
        while not point.terminal:
            event = to_event(sim_id, episode_id, ep, point, run)
            try:
                reply = link.request(event)
            except NoManagerError as exc:
                self._abort(ep, link, event, episode_id, events, str(exc))
            if reply is None:
                self._abort(
                    ep,
                    link,
                    event,
                    episode_id,
                    events,
                    f"no delegation within {link.hello.reply_timeout_s:g} s",
                )
            ep.delegate(reply.driver)
            events.append([point.seq, point.step, list(point.cues), reply.driver])
            point = ep.next_point()
        events.append([point.seq, point.step, list(point.cues), None])
        return ep.result(), events, to_event(sim_id, episode_id, ep, point, run)

    def _abort(
        self,
        ep: Episode,
        link: DelegationChannel,
        event: Intervention,
        episode_id: int,
        events,
        why: str,
    ):
        aborted = ep.result(aborted=True)
        self._record(aborted, "managed", episode=episode_id, events=events, abort_reason=why)
        # The unanswered event, turned into the episode's end: the next seq, no new cues.
        terminal = event.replace(
            seq=event.seq + 1, cues=(), onsets={}, terminal=True, outcome="aborted"
        )
        with contextlib.suppress(Exception):  # best effort: the abort is already recorded
            link.publish(terminal)
        raise Aborted(why)

    def _next_id(self) -> int:
        self._episode_counter += 1
        return self._episode_counter - 1

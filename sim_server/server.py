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
Concurrent (``--concurrent K``, :class:`ConcurrentRun`): K episodes of the plan at once, in a
fixed order, so that one steps while another waits; the same faults end every episode in
flight at once (each recorded ``aborted``, each run again from its start; when the run itself
ends for want of a manager, every attempt in flight is recorded ``aborted`` first).
Solo: one driver throughout; β is still computed, so the would-be interventions are counted.
"""

from __future__ import annotations

import contextlib
import itertools
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from protocol import ConcurrentChannel, DelegationChannel, Intervention, NoManagerError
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
        concurrent: int = 1,
    ) -> None:
        """Every episode of the plan, managed over ``link``; ``concurrent`` > 1 runs that many
        at once (``ConcurrentRun``: ``link`` must then be a ``ConcurrentChannel``)."""
        if concurrent > 1:
            run = ConcurrentRun(self, link, manager_wait_s, max_attempts)  # type: ignore[arg-type]
            run.run(episodes, concurrent)
            return
        for task, seed in episodes:
            attempts = 0
            while True:
                if attempts >= max_attempts:
                    raise ManagerUnavailable(
                        f"episode (seed {seed}, {task}) aborted {attempts} times in a row; "
                        "a manager is alive but does not answer"
                    )
                attempts += 1
                self._await_manager(link, manager_wait_s)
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

    def _await_manager(self, link: DelegationChannel, manager_wait_s: float) -> None:
        """Return once a manager is alive; ManagerUnavailable after ``manager_wait_s``."""
        if link.managers_alive():
            return
        self.log(f"sim-server: no manager alive; waiting up to {manager_wait_s:g} s")
        if not link.wait_for_manager(manager_wait_s):
            raise ManagerUnavailable(
                f"no manager appeared within {manager_wait_s:g} s "
                f"(prefix {link.keys.prefix!r}, sim {link.hello.sim_id!r})"
            )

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
        self._record_abort(ep, link, event, episode_id, events, why)
        raise Aborted(why)

    def _record_abort(
        self,
        ep: Episode,
        link: DelegationChannel,
        event: Intervention,
        episode_id: int,
        events: list,
        why: str,
    ) -> None:
        """Record an attempt as ``aborted``, then publish its aborted terminal event: the
        unanswered ``event`` turned into the episode's end (the next seq, no new cues)."""
        aborted = ep.result(aborted=True)
        self._record(aborted, "managed", episode=episode_id, events=events, abort_reason=why)
        terminal = event.replace(
            seq=event.seq + 1, cues=(), onsets={}, terminal=True, outcome="aborted"
        )
        with contextlib.suppress(Exception):  # best effort: the abort is already recorded
            link.publish(terminal)

    def _next_id(self) -> int:
        self._episode_counter += 1
        return self._episode_counter - 1


@dataclass
class _Slot:
    """One of the episodes a concurrent run has in flight: its plan item, its attempt, the
    episode and the event of it that waits for a delegation."""

    task: str
    seed: int
    attempts: int  # this attempt and those before it that failed on their own delegation
    episode_id: int
    ep: Episode
    event: Intervention
    events: list[list] = field(default_factory=list)


class ConcurrentRun:
    """K episodes of the plan at once, in a fixed order (docs/design.md, "Concurrent episodes").

    The slots are visited in turn, always in the same order: take the slot's delegation
    (posted one visit ago, answered while the other slots stepped), apply it, step the episode
    to its next decision point and post that event at once. An episode that ends is recorded,
    its terminal event published, and its slot takes the next (task, seed) of the plan.
    Nothing depends on when a reply arrives, only on what it says, so the same plan, K and
    replies give the same episodes, ids and order of events on the wire. A failure (no
    delegation in time, no manager left) aborts every episode in flight, in slot order; each
    runs again from its start, as in a run of one episode at a time.
    """

    def __init__(
        self,
        runner: EpisodeRunner,
        link: ConcurrentChannel,
        manager_wait_s: float,
        max_attempts: int,
    ) -> None:
        self.runner, self.link = runner, link
        self.manager_wait_s, self.max_attempts = manager_wait_s, max_attempts
        self._live: list[_Slot] = []  # attempts started and not yet recorded

    def run(self, episodes: Iterable[tuple[str, int]], k: int) -> None:
        """The plan, ``k`` at a time. When the run ends for want of a manager (none came back,
        or one that does not answer), every attempt still in flight is recorded ``aborted``
        first, with its aborted terminal event: none is left unrecorded."""
        try:
            self._run(iter(episodes), k)
        except ManagerUnavailable as exc:
            self._abort_live(f"{exc}; the run ends")
            raise

    def _run(self, plan: Iterator[tuple[str, int]], k: int) -> None:
        slots = [self._start(task, seed, 1) for task, seed in itertools.islice(plan, k)]
        i = 0
        while slots:
            slot = slots[i]
            try:
                reply = self.link.wait(slot.episode_id, slot.event.seq)
                why = f"no delegation within {self.link.hello.reply_timeout_s:g} s"
            except NoManagerError as exc:
                reply, why = None, str(exc)
            if reply is None:
                slots, i = self._abort_all(slots, i, why), 0
                continue
            if not self._step(slot, reply.driver):  # the episode goes on: its next event posted
                i += 1
            elif (item := next(plan, None)) is None:
                del slots[i]
            else:
                slots[i] = self._start(*item, 1)
                i += 1
            if i >= len(slots):
                i = 0

    def _start(self, task: str, seed: int, attempts: int) -> _Slot:
        """A new attempt of (task, seed): its start event posted."""
        runner, link = self.runner, self.link
        if attempts > self.max_attempts:
            raise ManagerUnavailable(
                f"episode (seed {seed}, {task}) aborted {attempts - 1} times in a row; "
                "a manager is alive but does not answer"
            )
        runner._await_manager(link, self.manager_wait_s)
        episode_id = runner._next_id()
        ep = runner._episode(task, seed)
        event = to_event(link.hello.sim_id, episode_id, ep, ep.next_point(), link.hello.run)
        link.post(event)
        self._live.append(slot := _Slot(task, seed, attempts, episode_id, ep, event))
        return slot

    def _step(self, slot: _Slot, driver: str) -> bool:
        """Apply ``driver`` and step to the next point; True when that ended the episode (it
        is recorded, then its terminal event published), else its next event is posted."""
        hello = self.link.hello
        ep, point = slot.ep, slot.event
        ep.delegate(driver)
        slot.events.append([point.seq, point.step, list(point.cues), driver])
        nxt = ep.next_point()
        event = to_event(hello.sim_id, slot.episode_id, ep, nxt, hello.run)
        if not nxt.terminal:
            slot.event = event
            self.link.post(event)
            return False
        slot.events.append([nxt.seq, nxt.step, list(nxt.cues), None])
        self.runner._record(ep.result(), "managed", episode=slot.episode_id, events=slot.events)
        self._live.remove(slot)
        self.link.publish(event)  # after the record: see the module docstring
        return True

    def _abort_all(self, slots: list[_Slot], failed: int, why: str) -> list[_Slot]:
        """Abort every episode in flight (in slot order), then start each again."""
        link = self.link
        for j, slot in enumerate(slots):
            reason = why
            if j != failed:
                with contextlib.suppress(NoManagerError):
                    link.wait(slot.episode_id, slot.event.seq, 0.0)  # give up on its exchange
                reason = f"{why} (in flight with episode {slots[failed].episode_id})"
            self._abort(slot, reason, "it runs again from its start when a manager is back")
        # an attempt counts against the episode whose delegation failed, not against those
        # that were only in flight with it (max_attempts: that episode's failures in a row)
        return [
            self._start(s.task, s.seed, s.attempts + (j == failed)) for j, s in enumerate(slots)
        ]

    def _abort(self, slot: _Slot, reason: str, then: str) -> None:
        """Record one attempt ``aborted`` (its aborted terminal event published) and say so."""
        runner = self.runner
        runner._record_abort(slot.ep, self.link, slot.event, slot.episode_id, slot.events, reason)
        self._live.remove(slot)
        runner.log(
            f"sim-server: episode {slot.episode_id} (seed {slot.seed}, {slot.task}) "
            f"aborted: {reason}; {then}"
        )

    def _abort_live(self, reason: str) -> None:
        """Abort every attempt still in flight, in the order they started."""
        for slot in list(self._live):
            with contextlib.suppress(NoManagerError):
                self.link.wait(slot.episode_id, slot.event.seq, 0.0)  # give up on its exchange
            self._abort(slot, reason, "not run again")

"""One episode of the Intervening MDP, stepped to the points where β = 1.

    ep = Episode(scenario, team, task="left", seed=7)
    point = ep.next_point()           # the start: β = 1
    while not point.terminal:
        ep.delegate("ai")             # who drives from here on
        point = ep.next_point()       # runs the world until β = 1 again
    ep.result()                       # outcome, cue onsets, decisions, driver shares

Between points the manager sees nothing. An episode is exactly reproducible from (seed, task,
team, delegations): the layout is drawn from the seed at reset and every detection draw is a
counter-based hash of (seed, step, driver, observed car). ``snapshot``/``restore`` branch it at
any point (the oracle does this).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from protocol import EVENT_CUE_ORDER
from sim_server.cars.car import Car
from sim_server.cars.interaction import Meeting, closest_contact
from sim_server.cars.physics import CarBodies
from sim_server.constraints import CueTracker, QuietTest, Situation, outcome_of, violations_of
from sim_server.drivers import Neighbour
from sim_server.episodes.observation import observation_builder
from sim_server.episodes.records import DecisionPoint, EpisodeResult, Snapshot, State
from sim_server.episodes.scenario import Layout, Scenario
from sim_server.episodes.stepping import NO_PIECE, TOUCH_MARGIN, Stepping
from sim_server.perception import CarView, make_context, stream_seed
from sim_server.teams import Team

_BACKGROUND_SIGHT = make_context({"kind": "none"})  # error-free, shared by every episode


class Episode(Stepping):
    def __init__(
        self,
        scenario: Scenario,
        team: Team,
        task: str,
        seed: int,
        asking_rule: str = "every_step",
        observe_contexts: bool = True,
        layout: Layout | None = None,
        observe_detections: bool = False,
        on_step: Callable[[Episode, tuple[str, ...]], None] | None = None,
    ) -> None:
        """``layout`` replaces the scenario's draw (tests build exact situations with it);
        ``on_step(episode, cues)`` is called at every step (rendering records frames with it)."""
        self.on_step = on_step
        self.scenario, self.team, self.task, self.seed = scenario, team, task, int(seed)
        self.params = scenario.params
        highlight = tuple(
            c for d in team.drivers if (c := getattr(d.context, "blind_color", None)) is not None
        )
        layout = layout or scenario.layout(task, self.seed, highlight, team.highlighted_cars)
        self.cars: list[Car] = layout.cars
        self.team_car = self.cars[0]
        self.s_goal, self.max_steps = layout.s_goal, layout.max_steps
        self.meetings: dict[tuple[int, int], tuple[Meeting, ...]] = layout.meetings
        self.bodies = CarBodies(self.cars)
        self.tracker = CueTracker(asking_rule)
        self.observation = observation_builder(scenario, team, observe_contexts, observe_detections)
        self._state = State(
            [c.s for c in self.cars],
            [c.v for c in self.cars],
            [True] * len(self.cars),
            driver_steps=[0] * len(team.drivers),
        )
        r = _BACKGROUND_SIGHT.sensing_radius  # the background cars' sight (stepping inlines it)
        self._background_r2 = r * r
        self._team_meetings = [(c, self.meetings[(0, c.id)]) for c in self.cars[1:]]
        # The team driver's possible neighbours, built once (a Neighbour is immutable): each
        # step passes the ones it detects.
        self._team_neighbours = [
            (c, Neighbour(c, meetings, False, False)) for c, meetings in self._team_meetings
        ]
        # background car i's neighbours: other background cars (they give way to each other by
        # arrival) and the team car, followed only (background cars ignore it otherwise)
        self._bg_neighbours = {
            c.id: [
                (o, Neighbour(o, self.meetings[(c.id, o.id)], not o.is_team, o.is_team))
                for o in self.cars
                if o.id != c.id
            ]
            for c in self.cars[1:]
        }
        # every car's view at its current position, rebuilt only for a car that moved
        self._active_for: list[bool] = []
        self._others: list[tuple[Car, tuple[Meeting, ...]]] = []
        self._views_now: list[CarView] = []
        self._view_s: list[float | None] = [None] * len(self.cars)
        self._view_tails = [(c.length, c.width, c.color, c.id) for c in self.cars]
        self._poses_now: list[tuple[float, float, float]] = []
        self._pieces = [NO_PIECE] * len(self.cars)
        radius = max(math.hypot(c.length, c.width) / 2.0 for c in self.cars)
        self._touch_reach2 = (2.0 * radius + TOUCH_MARGIN) ** 2
        self._touch_pairs = [(i, j) for j in range(len(self.cars)) for i in range(j)]
        self._quiet = QuietTest(self.team_car, self.s_goal, self.max_steps, self.params)
        self._touch(0.0)

    # ------------------------------------------------------------------ public API
    @property
    def done(self) -> bool:
        return self._state.done

    @property
    def step_count(self) -> int:
        return self._state.step

    @property
    def controller(self) -> str | None:
        st = self._state
        return None if st.ctrl is None else self.team.drivers[st.ctrl].name

    @property
    def controller_index(self) -> int | None:
        return self._state.ctrl

    def is_active(self, car_id: int) -> bool:
        """False once a background car has left the map at the end of its path."""
        return self._state.active[car_id]

    def state_key(self) -> tuple:
        """What decides the future from a decision point: the physical state, the step and the
        cues active (for onsets and asking); not who drove before. Equal keys, equal futures
        under equal delegations and draws (the oracle merges branches with it)."""
        st = self._state
        return (
            st.step,
            tuple(st.s),
            tuple(st.v),
            tuple(st.active),
            self.tracker.active,
            st.draw_seed,
        )

    def rekey_draws(self, stream: int, keep_glance: bool = False) -> None:
        """From the current step on, draw every detection from independent stream ``stream``
        (>= 1) instead of the episode's own: a branch that knows the present but not the
        future draws (the lookahead reference). Draws already made, the layout and the
        background cars are unchanged. A glance in progress is drawn afresh for its remaining
        steps, since what the drivers detect now is not part of the known present; with
        ``keep_glance`` it keeps its draw (the present includes the drivers' detections, as
        with ``observe_detections``). The stream is state: a snapshot carries it and
        ``restore`` brings the old one back."""
        st = self._state
        st.draw_seed, st.rekey_step, st.keep_glance = (
            stream_seed(self.seed, stream),
            st.step,
            keep_glance,
        )

    def detections(self, n_cars: int) -> list[float]:
        """For each driver and each of the first ``n_cars`` background cars, 1.0 when that
        driver detects it at this step (0.0 when it does not or the car has gone)."""
        st = self._state
        views = self._views_now
        out = []
        for driver in self.team.drivers:
            seed = self._draw_seed(driver.glance_steps)
            out += [
                1.0
                if st.active[car.id] and driver.sees(views[0], views[car.id], seed, st.step)
                else 0.0
                for car in self.cars[1 : 1 + n_cars]
            ]
        out += [0.0] * (len(self.team.drivers) * n_cars - len(out))
        return out

    def next_point(self) -> DecisionPoint:
        """Run the world until β = 1 (the start, a violated constraint, or the end)."""
        st = self._state
        if st.done:
            raise RuntimeError("the episode is over")
        if st.awaiting:
            raise RuntimeError("delegate() a driver for the pending point first")
        if st.step > 0 or st.seq > 0:
            self._advance()
        while True:
            point = self._evaluate()
            if point is not None:
                return point
            self._advance()

    def delegate(self, driver: str | int) -> None:
        st = self._state
        if not st.awaiting:
            raise RuntimeError("no point awaits a delegation")
        idx = driver if isinstance(driver, int) else self.team.index(driver)
        if not 0 <= idx < len(self.team.drivers):
            raise ValueError(f"driver index {idx} out of range for team {self.team.name!r}")
        if st.ctrl is not None and idx != st.ctrl:
            st.switches += 1
            st.switch_points.append(self._where())
        st.ctrl = idx
        st.decisions.append(self.team.drivers[idx].name)
        st.awaiting = False

    def run(self, decide: Callable[[DecisionPoint], str | int]) -> EpisodeResult:
        point = self.next_point()
        while not point.terminal:
            self.delegate(decide(point))
            point = self.next_point()
        return self.result()

    def result(self, aborted: bool = False) -> EpisodeResult:
        """The record of a finished episode; ``aborted=True`` records an unfinished one as
        ``aborted`` (never a success: the simulator lost its manager)."""
        st = self._state
        if not st.done and not aborted:
            raise RuntimeError("the episode is not over")
        return EpisodeResult(
            seed=self.seed,
            task=self.task,
            team=self.team.name,
            outcome="aborted" if aborted else (st.outcome or ""),
            steps=st.step,
            decisions=list(st.decisions),
            points=st.seq,
            onset_counts=dict(self.tracker.onset_counts),
            driver_steps={
                d.name: n for d, n in zip(self.team.drivers, st.driver_steps, strict=True)
            },
            switches=st.switches,
            background_collisions=st.bg_collisions,
            cue_steps=dict(st.cue_steps),
            switch_points=[dict(w) for w in st.switch_points],
        )

    def snapshot(self) -> Snapshot:
        return Snapshot(self._state.copy(), self.tracker.copy())

    def restore(self, snap: Snapshot) -> None:
        self._state = st = snap.state.copy()
        self.tracker = snap.tracker.copy()
        for car, s, v in zip(self.cars, st.s, st.v, strict=True):
            car.s, car.v = s, v
        self._park()
        self._place()  # Box2D re-evaluates contacts from these poses at the next step

    # ------------------------------------------------------------------ internals
    def _where(self) -> dict:
        """Where the team is at the pending point: what a switch is recorded with."""
        st, team = self._state, self.team_car
        near = [
            c.distance
            for car, meetings in self._team_meetings
            if st.active[car.id]
            and (c := closest_contact(meetings, team.s, car.s, self.params.clear_distance))
        ]
        return {
            "step": st.step,
            "progress": round(min(1.0, max(0.0, team.s / self.s_goal)), 4),
            "nearest_m": round(min(near), 3) if near else None,
            "cues": list(st.point_cues),
        }

    def _situation(self) -> Situation:
        st = self._state
        return Situation(
            team=self.team_car,
            others=self._active_meetings(),
            team_contact=bool(st.contacts),  # only the team car's contacts are kept
            s_goal=self.s_goal,
            step=st.step,
            max_steps=self.max_steps,
            params=self.params,
        )

    def _active_meetings(self) -> list[tuple[Car, tuple[Meeting, ...]]]:
        """The active background cars with their meetings with the team: the same list
        until a car leaves (kept with the activity it was made for)."""
        active = self._state.active
        if active != self._active_for:
            self._active_for = list(active)
            self._others = [(c, m) for c, m in self._team_meetings if active[c.id]]
        return self._others

    def _evaluate(self) -> DecisionPoint | None:
        st, p = self._state, self.params
        if (  # most steps: no cue fires and nothing is recorded (what the rest would find)
            st.seq
            and self.on_step is None
            and self.tracker.quiet(st.step)
            and self._quiet.quiet(self._active_meetings(), bool(st.contacts), st.step)
        ):
            return None
        situation = self._situation()
        violations = violations_of(situation)
        onsets, ask = self.tracker.update(violations, st.step)
        for cue in violations:
            st.cue_steps[cue] = st.cue_steps.get(cue, 0) + 1
        outcome = outcome_of(situation)
        start = st.seq == 0 and st.step == 0
        if outcome is None and not ask and not start and self.on_step is None:
            return None  # nothing to record: no onset (an onset asks), no point
        fired = set(violations)
        new = set(onsets)
        if outcome is not None:
            fired.add(outcome)
            new.add(outcome)
        if start:
            fired.add("start")
            new.add("start")
            self.tracker.onset_counts["start"] = 1
        for cue in new:
            st.onsets_since[cue] = st.onsets_since.get(cue, 0) + 1
        if self.on_step is not None:
            self.on_step(self, tuple(c for c in EVENT_CUE_ORDER if c in fired))
        if outcome is None and not start and not ask:
            return None
        if outcome is not None:
            st.done, st.outcome = True, outcome
            self.tracker.onset_counts[outcome] = self.tracker.onset_counts.get(outcome, 0) + 1
        else:
            st.awaiting = True
        point = DecisionPoint(
            seq=st.seq,
            step=st.step,
            t=round(st.step * p.dt, 9),
            cues=tuple(c for c in EVENT_CUE_ORDER if c in fired),
            onsets=dict(st.onsets_since),
            driver=self.controller,
            obs=self.observation.observe(self, fired),
            terminal=outcome is not None,
            outcome=outcome,
        )
        st.seq += 1
        st.onsets_since = {}
        st.point_cues = point.cues
        return point

"""One world step of an episode: every active car's driver acts on the same state, the cars
move, the views follow them, and Box2D, placed while two cars are near, reports contacts.

The part of :class:`~sim_server.episodes.episode.Episode` that runs at every simulated step
(the episode's stepping between points), kept apart from the points, delegations and records.
It is the simulator's hot path: docs/benchmarks.md, "Where a simulator step's time goes", says
where its time goes and which shortcuts it takes; each keeps the episode bit-identical.
"""

from __future__ import annotations

import math

from sim_server.cars.car import Car
from sim_server.cars.physics import CarBodies
from sim_server.drivers import Neighbour, RuleBasedPolicy
from sim_server.episodes.records import State
from sim_server.parameters import DrivingParams
from sim_server.perception import CarView, detects
from sim_server.teams import Team

PARKED = 1.0e4  # where finished background cars wait, far from everything
#: Metres beyond the sum of two cars' bounding radii within which Box2D is asked for contacts
#: (a box touches another only within Box2D's 1 cm polygon skin of it).
TOUCH_MARGIN = 1.0

_BG_POLICY = RuleBasedPolicy()  # background cars: error-free rule-based drivers
_new_tuple = tuple.__new__  # CarView(*pose, *tail) without the named tuple's __new__ call
#: No piece (a car not yet placed, before its path's start or past its end): pose looked up.
NO_PIECE = (math.inf, -math.inf, 0.0, None)


class Stepping:
    """The stepping state and step of an episode (set up by ``Episode.__init__``)."""

    seed: int
    team: Team
    params: DrivingParams
    cars: list[Car]
    team_car: Car
    bodies: CarBodies
    _state: State
    _background_r2: float
    _team_neighbours: list[tuple[Car, Neighbour]]
    _bg_neighbours: dict[int, list[tuple[Car, Neighbour]]]
    _views_now: list[CarView]
    _view_s: list[float | None]
    _poses_now: list[tuple[float, float, float]]
    _touch_reach2: float
    _pieces: list[tuple]  # per car, Route.piece_at of its last pose (or NO_PIECE)
    _touch_pairs: list[tuple[int, int]]
    _view_tails: list[tuple[float, float, tuple[int, int, int], int]]

    def _advance(self) -> None:
        """One world step: every active car's driver acts on the same state (in increasing
        vehicle number), then all actions apply and Box2D reports contacts."""
        st, p = self._state, self.params
        cars = self.cars
        active = st.active
        views = self._views_now
        actions = [0.0] * len(cars)
        team = self.team_car
        driver = self.team.drivers[st.ctrl]
        me = views[0]
        seed = self.seed if st.draw_seed is None else self._draw_seed(driver.glance_steps)
        step = st.step
        prob, uid, glance = driver.context.detection_probability, driver.uid, driver.glance_steps
        neighbours = []
        for car, nb in self._team_neighbours:  # driver.sees(me, view, seed, step), inlined
            if active[car.id]:
                view = views[car.id]
                q = prob(me, view)
                if q >= 1.0 or (q > 0.0 and detects(q, seed, step, uid, view.id, glance)):
                    neighbours.append(nb)
        actions[0] = driver.policy.act(team, neighbours, p)
        # background cars see every car within the sensing radius: their context ("none")
        # is 1.0 there and 0.0 beyond, as NoneContext.detection_probability computes it
        r2 = self._background_r2
        bg_act = _BG_POLICY.act
        bg_neighbours = self._bg_neighbours
        for car in cars[1:]:
            i = car.id
            if not active[i]:
                continue
            mx, my = views[i].x, views[i].y
            nbs = []
            for o, nb in bg_neighbours[i]:
                if active[o.id]:
                    other = views[o.id]
                    dx = other.x - mx
                    dy = other.y - my
                    if dx * dx + dy * dy <= r2:
                        nbs.append(nb)
            actions[i] = bg_act(car, nbs, p)
        dt = p.dt
        left = False
        for k, car in enumerate(cars):
            if active[k]:
                v = car.v + actions[k] * dt  # Car.advance(a, dt), without the call
                car.v = v = 0.0 if v < 0.0 else v
                car.s += v * dt
                if not car.is_team and car.s >= car.path.length:
                    active[k] = False
                    left = True
        st.driver_steps[st.ctrl] += 1
        st.step += 1
        st.s[:] = [car.s for car in cars]
        st.v[:] = [car.v for car in cars]
        if left:  # only a car that has just left needs parking (restore parks the others)
            self._park()
        self._touch(dt)

    def _views(self) -> list[CarView]:
        """Every car's view at this step (the definition: built afresh from each pose)."""
        return [CarView(*c.path.pose(c.s), c.length, c.width, c.color, c.id) for c in self.cars]

    def _place(self) -> None:
        """Bring the views and the poses to the cars' positions: a car that has not moved
        since (stopped, parked) keeps its view and its pose, which are the same. A view is the
        pose tuple joined to the car's fixed fields (``_view_tails``), which is what
        ``CarView(*pose, length, width, color, id)`` builds."""
        views, view_s, poses = self._views_now, self._view_s, self._poses_now
        tails = self._view_tails
        if not views:
            views[:] = [None] * len(self.cars)  # type: ignore[list-item]
            poses[:] = [None] * len(self.cars)  # type: ignore[list-item]
        pieces = self._pieces
        for i, c in enumerate(self.cars):
            s = c.s
            if s != view_s[i]:
                lo, hi, start, pose_at = pieces[i]
                if lo <= s < hi:  # on the same piece of its path: c.path.pose(s)
                    pose = pose_at(s - start)
                else:
                    pose = c.path.pose(s)
                    pieces[i] = c.path.piece_at(s) or NO_PIECE
                poses[i] = pose
                views[i] = _new_tuple(CarView, pose + tails[i])
                view_s[i] = s

    def _apart(self) -> bool:
        """True when no two cars' centres are within ``_touch_reach`` (their bodies' bounding
        circles and a margin): no two boxes can touch, and Box2D, which would report nothing,
        is neither placed nor stepped."""
        views, reach2 = self._views_now, self._touch_reach2
        for i, j in self._touch_pairs:
            a, b = views[i], views[j]
            dx = b.x - a.x
            dy = b.y - a.y
            if dx * dx + dy * dy <= reach2:
                return False
        return True

    def _draw_seed(self, glance_steps: int) -> int:
        """The seed of this step's draws for a driver of this glance length."""
        st = self._state
        if st.draw_seed is None or (
            st.keep_glance and st.step // glance_steps == st.rekey_step // glance_steps
        ):
            return self.seed
        return st.draw_seed

    def _touch(self, dt: float) -> None:
        """Place the bodies and let Box2D report contacts: the team car's end the episode,
        those between background cars are only counted. While the cars are apart, Box2D
        waits: its contacts after ``place`` and ``step`` depend only on the poses placed
        (sim_server.cars.physics), so bodies left behind meanwhile change nothing."""
        st = self._state
        self._place()
        if self._apart():  # most steps
            st.contacts = ()
            return
        self.bodies.place(self._poses_now)
        contacts = self.bodies.step(dt)
        if not contacts:
            st.contacts = ()
            return
        st.contacts = tuple(c for c in contacts if 0 in c)
        st.bg_collisions += len(contacts) - len(st.contacts)

    def _park(self) -> None:
        """Finished background cars leave the map: far away, where nothing touches them."""
        for car in self.cars:
            if not self._state.active[car.id] and car.s < PARKED:
                car.s = PARKED + 100.0 * car.id

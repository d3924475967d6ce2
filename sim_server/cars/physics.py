"""Car bodies in Box2D, used for what Box2D is good at: telling which car bodies touch.

Cars follow their path exactly, so their poses are set from the path (by the episode, at the
steps where two cars are near enough to touch: elsewhere it leaves Box2D waiting). Box2D
creates no contacts between two kinematic bodies, so cars are *dynamic* bodies with sensor
fixtures: they report overlaps without pushing each other. ``SetTransform`` in Box2D 2.3 registers new pairs at
once and ``Step`` evaluates them, so after ``place`` + ``step`` the contact list depends only on
the current poses: a restored snapshot gets the right contacts from one placement, and a world
reused from the pool carries nothing over from its previous episode.
"""

from __future__ import annotations

import weakref

from Box2D import _Box2D, b2World

from sim_server.cars.car import Car

#: What ``body.transform = ...`` calls, without the property's wrapper; the public setter
#: where a pybox2d build names its binding otherwise.
_set_transform = getattr(_Box2D, "b2Body___SetTransform", None) or (
    lambda body, position, angle: setattr(body, "transform", (position, angle))
)

# pybox2d leaks about 1 KiB of native memory per world (and per body) created and destroyed, which
# a long training run notices. Worlds with their bodies are therefore pooled, keyed by the car
# shapes, and handed back when the CarBodies that held one is collected.
_POOL: dict[tuple[tuple[float, float], ...], list[tuple[b2World, list]]] = {}


def _release(key: tuple, world: b2World, bodies: list) -> None:
    _POOL.setdefault(key, []).append((world, bodies))


def _new_world(shapes: tuple[tuple[float, float], ...]) -> tuple[b2World, list]:
    world = b2World(gravity=(0.0, 0.0), doSleep=False)
    bodies = []
    for length, width in shapes:
        # allowSleep=False: Box2D does not update contacts between two sleeping bodies, and
        # bodies moved only by SetTransform have no velocity, so they would fall asleep.
        body = world.CreateDynamicBody(position=(0.0, 0.0), fixedRotation=True, allowSleep=False)
        body.CreatePolygonFixture(box=(length / 2.0, width / 2.0), density=1.0, isSensor=True)
        bodies.append(body)
    return world, bodies


class CarBodies:
    def __init__(self, cars: list[Car]) -> None:
        key = tuple((car.length, car.width) for car in cars)
        free = _POOL.get(key)
        self.world, self._bodies = free.pop() if free else _new_world(key)
        for car, body in zip(cars, self._bodies, strict=True):
            body.userData = car.id
        self._cars = cars
        self._placed: list[tuple[float, float, float] | None] = [None] * len(cars)
        weakref.finalize(self, _release, key, self.world, self._bodies)

    def place(self, poses: list[tuple[float, float, float]] | None = None) -> None:
        """Move every body to its car's pose on the path (``poses``: those poses, computed by
        the caller). A body already at its pose is left alone: ``SetTransform`` to the same
        pose leaves its fixtures' boxes where they are, so it registers nothing new (a
        stopped or parked car costs no Box2D call)."""
        if poses is None:
            poses = [car.path.pose(car.s) for car in self._cars]
        placed = self._placed
        for k, pose in enumerate(poses):
            if pose != placed[k]:
                x, y, h = pose
                _set_transform(self._bodies[k], (x, y), h)
                placed[k] = pose

    def move(self, k: int, pose: tuple[float, float, float]) -> None:
        """Move body ``k`` (car ``k`` of the list) to ``pose``, which differs from where it
        is: for a caller that knows which cars moved (:meth:`place` compares every pose)."""
        x, y, h = pose
        _set_transform(self._bodies[k], (x, y), h)
        self._placed[k] = pose

    def step(self, dt: float) -> list[tuple[int, int]]:
        """Advance Box2D and return the touching pairs of car ids, lower id first."""
        world = self.world
        world.Step(dt, 1, 1)
        if not world.contactCount:  # no two boxes' AABBs overlap: nothing can touch
            return []
        touching = []
        for c in world.contacts:
            if c.touching:
                a, b = c.fixtureA.body.userData, c.fixtureB.body.userData
                touching.append((a, b) if a < b else (b, a))
        touching.sort()
        return touching

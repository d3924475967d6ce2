"""Car bodies in Box2D, used for what Box2D is good at: telling which car bodies touch.

Cars follow their path exactly, so each step their pose is set from the path. Box2D creates no
contacts between two kinematic bodies, so cars are *dynamic* bodies with sensor fixtures: they
report overlaps without pushing each other. ``SetTransform`` in Box2D 2.3 registers new pairs at
once and ``Step`` evaluates them, so after ``place`` + ``step`` the contact list depends only on
the current poses: a restored snapshot gets the right contacts from one placement, and a world
reused from the pool carries nothing over from its previous episode.
"""

from __future__ import annotations

import weakref

from Box2D import b2World

from sim_server.cars.car import Car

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
        weakref.finalize(self, _release, key, self.world, self._bodies)

    def place(self) -> None:
        """Move every body to its car's pose on the path."""
        for car, body in zip(self._cars, self._bodies, strict=True):
            x, y, h = car.path.pose(car.s)
            body.transform = ((x, y), h)

    def step(self, dt: float) -> list[tuple[int, int]]:
        """Advance Box2D and return the touching pairs of car ids, lower id first."""
        self.world.Step(dt, 1, 1)
        touching = []
        for c in self.world.contacts:
            if c.touching:
                a, b = c.fixtureA.body.userData, c.fixtureB.body.userData
                touching.append((a, b) if a < b else (b, a))
        touching.sort()
        return touching

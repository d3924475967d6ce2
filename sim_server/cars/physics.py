"""Car bodies in Box2D, used for what Box2D is good at: telling which car bodies touch.

Cars follow their path exactly, so each step their pose is set from the path. Box2D creates no
contacts between two kinematic bodies, so cars are *dynamic* bodies with sensor fixtures: they
report overlaps without pushing each other. ``SetTransform`` in Box2D 2.3 registers new pairs at
once and ``Step`` evaluates them, so after ``place`` + ``step`` the contact list depends only on
the current poses: a restored snapshot gets the right contacts from one placement.
"""

from __future__ import annotations

from Box2D import b2World

from sim_server.cars.car import Car


class CarBodies:
    def __init__(self, cars: list[Car]) -> None:
        self.world = b2World(gravity=(0.0, 0.0), doSleep=False)
        self._bodies = []
        for car in cars:
            x, y, h = car.pose()
            # allowSleep=False: Box2D does not update contacts between two sleeping bodies, and
            # bodies moved only by SetTransform have no velocity, so they would fall asleep.
            body = self.world.CreateDynamicBody(
                position=(x, y), angle=h, fixedRotation=True, allowSleep=False
            )
            body.CreatePolygonFixture(
                box=(car.length / 2.0, car.width / 2.0), density=1.0, isSensor=True
            )
            body.userData = car.id
            self._bodies.append(body)
        self._cars = cars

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

    def close(self) -> None:
        for body in self._bodies:
            self.world.DestroyBody(body)
        self._bodies = []

"""An example of a user-written manager, in a file of its own: copy it to start yours.

Run it against a simulator by import path, with its keyword arguments from a TOML file:

    manager-agent --manager manager_agent.examples.my_manager:CautiousManager \
                  --manager-config cautious.toml --listen tcp/127.0.0.1:7447

    # cautious.toml
    careful = "ai"

or by name, since this project registers it as an entry point (pyproject.toml)::

    [project.entry-points."hybrid_delegation.managers"]
    cautious = "manager_agent.examples.my_manager:CautiousManager"

    manager-agent --manager cautious

A package of your own registers its managers the same way in its own pyproject.toml; after
``pip install`` of that package, ``--manager <name>`` finds them. ``load_manager`` passes the
constructor only the keyword arguments it declares (``seed`` from ``--seed``, and the TOML
table), so a manager asks for exactly what it needs.

What a manager may rely on is only what the protocol carries: the simulator's hello (its
driver names, the layout of ``obs`` in ``hello.obs_names``) and the events (``cues`` that
fired, ``driver`` in control until now, ``onsets`` of each cue, ``obs``). It never sees the
simulator's state, the drivers' detections or their actions.

The rule of this one, chosen to be easy to read and to check from a results file:

* at the start of an episode, ``start`` drives (default: the simulator's first driver);
* when another car is too close (cue ``proximity``), ``careful`` takes over;
* when the car is speeding (cue ``speed``, no proximity), the driver who let it speed is
  replaced by the next one in the hello's order;
* at any other point it keeps the driver in control.
"""

from __future__ import annotations

import sys

from manager_agent.managers import Decision, Manager
from protocol import Hello, Intervention


class CautiousManager(Manager):
    """Hand the car to the careful driver near other cars; replace a driver who speeds.

    It also keeps the running mean of its episodic reward, to show the end-of-episode hooks:
    ``episode_end`` gets the episodic reward R (docs/design.md) the agent computed from the cue onsets, and
    ``episode_dropped`` marks an episode that never finished (nothing to learn from it).
    """

    name = "cautious"

    def __init__(self, careful: str = "ai", start: str | None = None) -> None:
        self.careful = careful
        self.start = start
        self.rewards: list[float] = []
        self.dropped = 0

    def decide(self, decision: Decision) -> str:
        drivers, event = decision.drivers, decision.event
        for name in (self.careful, self.start):
            if name is not None and name not in drivers:
                # Raising is safe: the agent logs it and abstains (no reply is sent).
                raise ValueError(f"{self.name}: no driver {name!r} in this team {list(drivers)}")
        if event.driver is None:  # the start event: nobody drives yet
            return self.start or drivers[0]
        if "proximity" in event.cues:
            return self.careful
        if "speed" in event.cues:
            return drivers[(drivers.index(event.driver) + 1) % len(drivers)]
        return event.driver

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        self.rewards.append(reward)

    def episode_dropped(self, sim_id: str, episode: int, reason: str) -> None:
        self.dropped += 1

    def close(self) -> None:
        """Called once when the agent stops: a learning manager would save itself here."""
        n = len(self.rewards)
        mean = sum(self.rewards) / n if n else float("nan")
        print(
            f"{self.name}: {n} episodes, mean reward {mean:.3f}, {self.dropped} dropped",
            file=sys.stderr,
            flush=True,
        )

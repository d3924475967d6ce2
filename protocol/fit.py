"""What a message must fit given its simulator's hello (code ``field``): rules a message on
its own cannot know. Both links check every event with one :class:`HelloFit` per simulator."""

from __future__ import annotations

from protocol.messages import Delegation, Hello, Intervention, field_error, show


class HelloFit:
    """What an event must fit given its simulator's hello, computed once per hello: both links
    hold one and check every event with it (the simulator its own, the manager each received).
    The common case is one flat test; only a failure is worded, by naming the field."""

    __slots__ = ("cues", "drivers", "hello", "n_obs", "run", "sim_id", "tasks")

    def __init__(self, hello: Hello) -> None:
        self.hello = hello
        self.sim_id = hello.sim_id
        self.n_obs = len(hello.obs_names)
        self.drivers = frozenset(hello.drivers)
        self.tasks = frozenset(hello.tasks)
        self.cues = frozenset(hello.cues)
        self.run = hello.run

    def check(self, event: Intervention) -> None:
        """Raise a ``field`` error unless ``event`` fits the hello."""
        if (
            event.sim_id == self.sim_id
            and len(event.obs) == self.n_obs
            and event.task in self.tasks
            and (event.driver is None or event.driver in self.drivers)
            and self.cues.issuperset(event.cues)
            and event.run == self.run
        ):
            return
        hello = self.hello
        if event.run != self.run:  # another run (process) of this simulator, or a forgery
            problem = f"{show(event.run)} is not the hello's run {show(self.run)}"
            raise field_error("intervention.run", problem, event)
        if event.sim_id != hello.sim_id:
            problem = f"{event.sim_id!r} does not match the hello's {hello.sim_id!r}"
            raise field_error("intervention.sim_id", problem, event)
        if len(event.obs) != self.n_obs:
            problem = f"{len(event.obs)} value(s), the hello declares {self.n_obs} obs_names"
            raise field_error("intervention.obs", problem, event)
        if event.driver is not None and event.driver not in self.drivers:
            problem = f"{show(event.driver)} is not one of {list(hello.drivers)}"
            raise field_error("intervention.driver", problem, event)
        if event.task not in self.tasks:
            problem = f"{show(event.task)} not in {list(hello.tasks)}"
            raise field_error("intervention.task", problem, event)
        extra = sorted(set(event.cues) - self.cues)
        problem = f"{extra} not in the hello's cues {list(hello.cues)}"
        raise field_error("intervention.cues", problem, event)


def check_event_against_hello(event: Intervention, hello: Hello) -> None:
    """The rules an event must follow given its simulator's hello (code ``field``); a message
    on its own cannot know them. (A link checks many events: it keeps a :class:`HelloFit`.)"""
    HelloFit(hello).check(event)


def check_delegation_against_hello(delegation: Delegation, hello: Hello) -> None:
    """A delegation must name this simulator and one of its drivers (code ``field``)."""
    if delegation.sim_id != hello.sim_id:
        problem = f"{delegation.sim_id!r} sent to simulator {hello.sim_id!r}"
        raise field_error("delegation.sim_id", problem, delegation)
    if delegation.driver not in hello.drivers:
        problem = f"{show(delegation.driver)} is not one of {list(hello.drivers)}"
        raise field_error("delegation.driver", problem, delegation)


__all__ = ["HelloFit", "check_delegation_against_hello", "check_event_against_hello"]

"""The Manager interface: what a delegation policy implements, and what it is told.

A manager knows only what the protocol carries: the simulator's hello (driver names, the
observation's layout) and the intervention events. The agent calls, for each episode of each
simulator: ``episode_start`` once, ``decide`` at every non-terminal event, ``episode_end`` with
the outcome and the episodic reward at the terminal event, or ``episode_dropped`` if the episode
never finished (the simulator vanished or aborted it): it must not be learned from.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol import Hello, Intervention


@dataclass(frozen=True)
class Decision:
    """One question to the manager: the event, and the hello that says how to read it."""

    hello: Hello
    event: Intervention

    @property
    def obs(self) -> tuple[float, ...]:
        return self.event.obs

    @property
    def drivers(self) -> tuple[str, ...]:
        return self.hello.drivers


class Manager:
    """Subclass and override ``decide``; the other hooks are optional."""

    name = "manager"

    def episode_start(self, hello: Hello, event: Intervention) -> None:
        """The start event of a new episode arrived (before ``decide`` is called for it)."""

    def decide(self, decision: Decision) -> str:
        """Return the name of the driver that drives from this point on."""
        raise NotImplementedError

    def decide_batch(self, decisions: list[Decision]) -> list[str]:
        """Decide for several simulators at once (``manager-agent --batch``); override to run
        one forward pass for all. Decisions of one episode never share a batch. If an override
        raises, the agent asks ``decide`` for each decision alone (so that one simulator's bad
        event costs only its own answer): it should change nothing before it can fail. This
        default is never called by the agent, which then asks ``decide`` one at a time."""
        return [self.decide(d) for d in decisions]

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        """The terminal event arrived; ``reward`` is the episodic reward R (docs/design.md)."""

    def episode_dropped(self, sim_id: str, episode: int, reason: str) -> None:
        """An episode will never finish (simulator lost, or it aborted the attempt)."""

    def close(self) -> None:
        """The agent is stopping: save what must be saved."""

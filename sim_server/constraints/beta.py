"""When β asks the manager, and which cue onsets a step carries.

β(s, d_s) = 1 when a constraint is violated and no delegation was made in s at this step, or
when s is the start or terminal. Read literally this asks again at every step a violation lasts
(``every_step``, the default); ``on_onset`` asks only when a violation begins. Either way an
onset is counted once per violation, since the manager's reward counts onsets.

``periodic`` is beyond the paper: ``every_step``, and also every ``ASK_PERIOD_STEPS`` steps
(once a simulated second) whatever the cues. At the paper's points most failures never reach a
later point where the other driver could still save them (the proximity cue fires at 10 m);
asking earlier lets a manager hand over before the conflict. A point it adds carries no cue.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol import ASKING_RULES

ASK_PERIOD_STEPS = 10  # the periodic rule's period: 1 s at the paper's 0.1 s step


@dataclass(slots=True)
class CueTracker:
    rule: str = "every_step"
    _active: frozenset[str] = field(default_factory=frozenset)
    onset_counts: dict[str, int] = field(default_factory=dict)  # whole episode, per cue

    def __post_init__(self) -> None:
        if self.rule not in ASKING_RULES:
            raise ValueError(f"unknown asking rule {self.rule!r}; known: {list(ASKING_RULES)}")

    def update(self, fired: frozenset[str], step: int = 0) -> tuple[frozenset[str], bool]:
        """Record step ``step``'s fired cues; return (onsets, whether β asks)."""
        onsets = fired - self._active
        self._active = fired
        for cue in onsets:
            self.onset_counts[cue] = self.onset_counts.get(cue, 0) + 1
        if self.rule == "on_onset":
            return onsets, bool(onsets)
        ask = bool(fired) or (self.rule == "periodic" and step % ASK_PERIOD_STEPS == 0)
        return onsets, ask

    def quiet(self, step: int) -> bool:
        """Whether an update at ``step`` with no cue fired would change nothing and not ask:
        no violation is active and the periodic rule does not ask at this step (the episode
        then skips the detectors and the update when no cue fires either)."""
        return not self._active and not (self.rule == "periodic" and step % ASK_PERIOD_STEPS == 0)

    @property
    def active(self) -> frozenset[str]:
        """The violation cues active at the last update."""
        return self._active

    def copy(self) -> CueTracker:
        return CueTracker(self.rule, self._active, dict(self.onset_counts))

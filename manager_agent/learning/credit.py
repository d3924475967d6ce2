"""Credit of the episodic reward: which transitions an episode's decisions become.

``"every"`` (the default): each decision d_k becomes (s_k, a_k, R, s_{k+1}, done=True), so Q
regresses on the episode's R with no bootstrapping; ``"last"``: (s_k, a_k, 0, s_{k+1}, False)
for k < K and (s_K, a_K, R, s_terminal, True), bootstrapped. Never both, which would count R
many times (docs/design.md, "The manager's reward"). s_{k+1} is the next decision's
observation, or the terminal event's.
"""

from __future__ import annotations

from collections.abc import Sequence

Obs = Sequence[float]
Transition = tuple[Obs, int, float, Obs, bool]
CREDITS = ("every", "last")


def transitions(
    obs: Sequence[Obs], actions: Sequence[int], terminal_obs: Obs, reward: float, credit: str
) -> list[Transition]:
    """The (s, a, r, s', done) of one finished episode under ``credit``."""
    nxt = [*obs[1:], terminal_obs]
    last = len(actions) - 1
    if credit == "every":
        return [(s, a, reward, s2, True) for s, a, s2 in zip(obs, actions, nxt, strict=True)]
    return [
        (s, a, reward if k == last else 0.0, s2, k == last)
        for k, (s, a, s2) in enumerate(zip(obs, actions, nxt, strict=True))
    ]

"""Credit of the episodic reward: which transitions an episode's decisions become.

``"every"`` (the default): each decision d_k becomes (s_k, a_k, R, s_{k+1}, done=True), so Q
regresses on the episode's R with no bootstrapping; ``"last"``: (s_k, a_k, 0, s_{k+1}, False)
for k < K and (s_K, a_K, R, s_terminal, True), bootstrapped. A transition either carries R or
bootstraps on a later decision's value, never both: both would count R many times
(docs/design.md, "Credit of the reward"). s_{k+1} is the next decision's observation, or the
terminal event's.

``"last"`` with ``n_step`` = n > 1 bootstraps n decisions ahead instead of one: d_k becomes
(s_k, a_k, 0, s_{k+n}, False) while k + n <= K, and (s_k, a_k, gamma^(K-k) R, s_terminal, True)
once the episode ends within its n decisions, so the critic's discount of every bootstrapped
transition is gamma^n (:func:`bootstrap_discount`). n = 1 is "last" itself. Why: with 30-odd
decisions per episode a one-step target moves the reward back one decision per target update,
so the first decisions learn last; n steps move it n at a time, at the price of the
intermediate actions being the behaviour's (as "every" does for the whole episode).
"""

from __future__ import annotations

from collections.abc import Sequence

Obs = Sequence[float]
Transition = tuple[Obs, int, float, Obs, bool]
CREDITS = ("every", "last")


def transitions(
    obs: Sequence[Obs],
    actions: Sequence[int],
    terminal_obs: Obs,
    reward: float,
    credit: str,
    *,
    n_step: int,
    gamma: float,
) -> list[Transition]:
    """The (s, a, r, s', done) of one finished episode under ``credit`` (``n_step`` and
    ``gamma`` are read by "last" only: required, so that no default of its own can disagree
    with ``SACConfig``'s)."""
    if credit not in CREDITS:
        raise ValueError(f"unknown credit {credit!r}; known: {', '.join(CREDITS)}")
    if credit == "every":
        nxt = [*obs[1:], terminal_obs]
        return [(s, a, reward, s2, True) for s, a, s2 in zip(obs, actions, nxt, strict=True)]
    last = len(actions) - 1
    out: list[Transition] = []
    for k, (s, a) in enumerate(zip(obs, actions, strict=True)):
        if k + n_step > last:  # the episode ends within n decisions: R, discounted to here
            out.append((s, a, reward * gamma ** (last - k), terminal_obs, True))
        else:
            out.append((s, a, 0.0, obs[k + n_step], False))
    return out


def bootstrap_discount(gamma: float, n_step: int) -> float:
    """The critic's discount of a bootstrapped transition: gamma^n (n decisions ahead)."""
    return gamma**n_step

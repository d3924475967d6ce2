"""When the lookahead may stop rolling out: the choice is the driver with the most successful
of K paired rollouts (a driver's value is its best continuation's), a tie going to the base
rule's driver, then to the team's order; once no outcome of the rollouts not yet run can
change that choice, running them would change nothing but the cost.

Exact by construction: a driver's value after all K rollouts lies between its best
continuation's wins so far (``lo``) and its best continuation's wins should all its remaining
rollouts succeed (``hi``); different drivers' rollouts are separate unknowns, so every
combination of values in those ranges is possible, and a driver can still be chosen exactly
when its ``hi`` beats every other driver's ``lo``.
"""

from __future__ import annotations

Arm = tuple[str, int]  # (driver, hold): one continuation of one driver


def _beats(a: str, va: int, b: str, vb: int, drivers: tuple[str, ...], base: str) -> bool:
    """Whether driver ``a`` with value ``va`` is chosen over ``b`` with ``vb``: more wins, or
    as many and ``a`` comes first (the base rule's driver, then the team's order)."""
    if va != vb:
        return va > vb
    return a == base or (b != base and drivers.index(a) < drivers.index(b))


def contenders(
    wins: dict[Arm, list[bool]], rollouts: int, drivers: tuple[str, ...], base: str
) -> list[str]:
    """The drivers that some outcomes of the rollouts not yet run (``rollouts`` per arm in
    all) would make the choice; one left: the choice is decided."""
    lo = {d: max(sum(w) for (e, _), w in wins.items() if e == d) for d in drivers}
    hi = {
        d: max(sum(w) + rollouts - len(w) for (e, _), w in wins.items() if e == d) for d in drivers
    }
    return [
        d
        for d in drivers
        if all(_beats(d, hi[d], c, lo[c], drivers, base) for c in drivers if c != d)
    ]


def needed(arm: Arm, wins: dict[Arm, list[bool]], rollouts: int, alive: list[str]) -> bool:
    """Whether the arm's next rollout can change the choice: its driver is a contender and the
    arm could still raise its driver's value above what another of its arms already holds.
    Both only tighten as rollouts come in, so an arm once not needed stays so."""
    driver = arm[0]
    w = wins[arm]
    held = max(sum(v) for (e, _), v in wins.items() if e == driver)
    return driver in alive and len(w) < rollouts and sum(w) + rollouts - len(w) > held

"""The in-process references (lookahead, oracle) over many episodes, on every core.

Both branch the replayable simulation themselves, so they run in this machine's processes,
not over Zenoh. Each episode is a pure function of its (team, scenario, task, seed) and the
reference's settings, so the work is spread over a pool of spawned processes (never forked:
the caller may hold a Zenoh session) and the records come back in the order of ``jobs``,
whatever the number of workers.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from typing import Any

from protocol.process import exit_when_orphaned
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.references import LookaheadBudget, lookahead, oracle
from sim_server.teams import Team, load_team


def default_workers() -> int:
    """Every core this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@lru_cache(maxsize=8)
def _world(team: str, scenario_json: str) -> tuple[Team, Scenario]:
    return load_team(team), Scenario(load_scenario(json.loads(scenario_json)))


def _episode(job: tuple[str, str, str, str, int, dict[str, Any]]) -> dict[str, Any]:
    kind, team_name, scenario_json, task, seed, settings = job
    team, scenario = _world(team_name, scenario_json)
    ep = Episode(scenario, team, task, seed, asking_rule=settings.get("asking_rule", "every_step"))
    if kind == "oracle":
        res = oracle(ep, settings["budget"])
        return {"seed": seed, "task": task, "outcome": res.verdict, "expansions": res.expansions}
    fields = LookaheadBudget.__dataclass_fields__  # a setting left out takes its default
    budget = LookaheadBudget(**{k: v for k, v in settings.items() if k in fields})
    out = lookahead(ep, settings["base"], budget)
    return {
        "result": out.result,
        "rollouts": out.rollouts,
        "contested": out.contested,
    }


def run_reference(
    kind: str,
    team: str,
    scenario: Mapping[str, Any],
    jobs: Sequence[tuple[str, int]],
    settings: Mapping[str, Any],
    workers: int | None = None,
    *,
    isolated: bool = False,
) -> Iterator[dict[str, Any]]:
    """One record per (task, seed) of ``jobs``, in that order. ``kind`` is "oracle" (settings:
    budget) or "lookahead" (settings: base and ``LookaheadBudget.settings()``); both take
    ``asking_rule``.
    The lookahead's record holds its ``EpisodeResult`` under "result".

    ``isolated``: even one worker is a spawned process, not the calling thread. A program
    that runs several references side by side in threads (the suite) needs it: in one
    process they would share its GIL, so two of them would use one core."""
    if kind not in ("oracle", "lookahead"):
        raise ValueError(f"unknown reference {kind!r}: oracle or lookahead")
    scenario_json = json.dumps(dict(scenario), sort_keys=True)
    work = [(kind, team, scenario_json, task, seed, dict(settings)) for task, seed in jobs]
    workers = min(workers or default_workers(), len(work)) or 1
    if workers == 1 and not isolated:
        yield from map(_episode, work)
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=exit_when_orphaned, initargs=(os.getpid(),)
    ) as pool:
        yield from pool.map(_episode, work, chunksize=4)

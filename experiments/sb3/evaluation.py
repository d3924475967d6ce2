"""Evaluating a manager trained with Stable-Baselines3 (or any Manager) in-process, through the
Manager interface, on validation seeds, paired with each solo driver: the numbers
``experiments.train_sb3`` prints after training.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from experiments.seeds import validation_seeds
from experiments.stats import mcnemar, wilson
from experiments.train_inprocess import SIM_ID, play_episode
from gym_env.inprocess import ManagerEnv
from manager_agent.managers.base import Manager
from protocol import Hello
from sim_server import wire
from sim_server.episodes import Episode


def validation_episodes(n_episodes: int, tasks: Sequence[str]) -> list[tuple[str, int]]:
    """The first ``n_episodes`` (task, seed) pairs of the validation seeds, every task of a
    seed in turn (``sim-server``'s order), so an evaluation covers the tasks evenly."""
    n_seeds = -(-n_episodes // len(tasks))
    pairs = [(task, seed) for seed in validation_seeds(n_seeds) for task in tasks]
    return pairs[:n_episodes]


def hello_for(env: ManagerEnv) -> Hello:
    """The hello a ``sim-server`` of this env's team and settings would send."""
    return wire.hello_for(
        SIM_ID, env.team, env.scenario, env.asking_rule, observe_contexts=env.observe_contexts
    )


def play_manager(
    manager: Manager, env: ManagerEnv, task: str, seed: int, index: int
) -> tuple[str, float, list[str]]:
    """One episode of ``env``'s team and settings through the Manager interface, as
    ``manager-agent`` would drive it: (outcome, R, decisions)."""
    ep = Episode(env.scenario, env.team, task, seed, env.asking_rule, env.observe_contexts)
    return play_episode(manager, hello_for(env), ep, index)


def evaluate(
    manager: Manager, env: ManagerEnv, seeds: Sequence[tuple[str, int]]
) -> list[tuple[str, float, list[str]]]:
    """Every (task, seed) through the Manager interface: (outcome, R, decisions) each."""
    return [
        play_manager(manager, env, task, seed, 10_000_000 + i)
        for i, (task, seed) in enumerate(seeds)
    ]


def rate_text(goals: Sequence[bool]) -> str:
    """n_g with its labelled 95 % Wilson interval."""
    lo, hi = wilson(sum(goals), len(goals))
    return f"n_g {sum(goals) / len(goals):.3f} [95 % Wilson {lo:.3f}, {hi:.3f}]"


def comparison_lines(mine: Sequence[bool], solos: Mapping[str, Sequence[bool]]) -> list[str]:
    """The manager's n_g, then each solo driver's and the paired difference on the same
    episodes (95 % interval and exact McNemar p: ``experiments.stats.mcnemar``)."""
    lines = [f"manager {rate_text(mine)} on {len(mine)} validation episodes"]
    for driver, solo in solos.items():
        m = mcnemar(list(mine), list(solo))
        lo, hi = m["diff_ci95"]
        lines.append(
            f"{driver} solo {rate_text(solo)}; manager - {driver} {m['diff']:+.3f} "
            f"[95 % CI {lo:+.3f}, {hi:+.3f}], exact McNemar p = {m['p_value']:.3g} (paired)"
        )
    return lines

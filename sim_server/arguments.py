"""The arguments every program that runs a team takes (``sim-server``, ``hybrid-run``, the
benchmarks): seeds, tasks, ``--concurrent``, ``--asking-rule``, and ``--team`` / ``--scenario``
with their listings. One definition each, so that a seed list or a task name means the same in
every program."""

from __future__ import annotations

import argparse

from protocol.messages import MAX_CONCURRENT
from protocol.program import add_list_option, int_list
from protocol.vocabulary import ASKING_RULES
from sim_server.episodes import TASKS, Scenario, load_scenario
from sim_server.scenarios import builtin_scenario_files
from sim_server.teams import load_team, team_names


def parse_seeds(text: str) -> range | list[int]:
    """``A:B`` (a lazy range: a billion seeds cost nothing until they run) or a comma list;
    never empty."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            seeds: range | list[int] = range(int(a), int(b))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"seeds must be A:B or a comma list, got {text!r}"
        ) from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r} (A:B runs A..B-1, so B > A)")
    if (seeds.start if isinstance(seeds, range) else min(seeds)) < 0:  # numpy draws the layout
        raise argparse.ArgumentTypeError(f"seeds must be >= 0, got {text!r}")  # numpy's rule
    return seeds


def seeds_text(seeds: range | list[int]) -> str | list[int]:
    """How a results header records the seeds: ``"A:B"`` for a range, else the list."""
    return f"{seeds.start}:{seeds.stop}" if isinstance(seeds, range) else list(seeds)


def concurrency(text: str) -> int:
    """``--concurrent``: 1 .. MAX_CONCURRENT episodes at once."""
    if text.strip().isdigit() and 1 <= int(text) <= MAX_CONCURRENT:
        return int(text)
    raise argparse.ArgumentTypeError(
        f"expected an integer from 1 to {MAX_CONCURRENT}, got {text!r}"
    )


def parse_tasks(text: str) -> list[str]:
    tasks = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in tasks if t not in TASKS]
    if bad or not tasks:
        raise argparse.ArgumentTypeError(f"tasks must be among {list(TASKS)}, got {text!r}")
    return tasks


def check_tasks(tasks: list[str] | None, scenario: Scenario) -> list[str]:
    """The tasks to run: all the scenario offers when none are given, else those, which it
    must offer."""
    if tasks is None:
        return list(scenario.tasks)
    missing = [t for t in tasks if t not in scenario.tasks]
    if missing:
        raise ValueError(
            f"task(s) {missing} not offered by map {scenario.config.map!r} from arm "
            f"{scenario.config.team_arm}; its tasks: {list(scenario.tasks)}"
        )
    return tasks


def team_listing() -> list[str]:
    """One line per built-in team: its name and its drivers with their contexts (the one
    definition of ``--list-teams``)."""
    lines = []
    for name in team_names():
        team = load_team(name)
        drivers = ", ".join(f"{d.name} ({d.context.kind})" for d in team.drivers)
        lines.append(f"{name}\t{drivers}")
    return lines


def scenario_listing() -> list[str]:
    """One line per built-in scenario: its name, its map and the tasks it offers (the one
    definition of ``--list-scenarios``)."""
    lines = []
    for name in builtin_scenario_files():
        scenario = Scenario(load_scenario(name))
        lines.append(f"{name}\tmap {scenario.config.map}, tasks {', '.join(scenario.tasks)}")
    return lines


def add_scenario_options(ap: argparse.ArgumentParser) -> None:
    """``--team`` and ``--scenario`` with their listings, as every program that runs a team
    takes them."""
    ap.add_argument(
        "--team",
        default="night1_colorblind1",
        help="built-in team name (--list-teams) or a .toml file",
    )
    ap.add_argument(
        "--scenario",
        default=None,
        metavar="SCENARIO",
        help="built-in scenario name (--list-scenarios) or TOML file (default: the paper's four-way)",
    )
    add_list_option(ap, "--list-teams", team_listing, "print the built-in teams and exit")
    add_list_option(
        ap, "--list-scenarios", scenario_listing, "print the built-in scenarios and exit"
    )


def add_asking_rule(ap: argparse.ArgumentParser) -> None:
    """``--asking-rule``: when β asks the manager, the paper's ``every_step`` by default."""
    ap.add_argument(
        "--asking-rule",
        choices=ASKING_RULES,
        default="every_step",
        help="when β asks the manager (docs/delegation.md)",
    )


#: An argparse type: the lookahead's continuations, a comma list of integers >= 0 (steps).
holds_arg = int_list(0)

"""Train and evaluate a SAC manager against the simulator in-process (no Zenoh, no processes).

    python -m experiments.train_inprocess --team distracted_none --learn 150 --log run.jsonl

The harness plays the agent's part exactly: it builds the protocol Hello and Intervention
messages from the episode's DecisionPoints, calls the Manager hooks in the agent's order, and
computes the episodic reward from the cue onsets with the manager's own reward function. So what
trains here trains the same way over Zenoh, only faster and reproducibly (one simulator, fixed
seeds: the same seed gives the same manager).

``--goals-out run.json`` writes the held-out outcomes seed by seed (the manager's and each solo
driver's), so that two runs on the same held-out seeds can be compared paired
(``experiments.stats.mcnemar``); ``--set features='"detection"'`` trains on the manager's own
detection features (docs/manager.md).

Training episode k plays seed ``TRAIN_SEED0 + k`` (the training range of experiments.seeds: never a
test, calibration or validation seed); held-out seeds start at ``VALIDATION_SEED0``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

from experiments.seeds import TRAIN_SEEDS, VALIDATION_SEEDS
from experiments.stats import wilson
from manager_agent.learning.reward import EpisodeTally, episodic_reward
from manager_agent.managers.base import Decision, Manager
from protocol import Hello, Intervention
from protocol.program import ProgramParser, count, positive
from sim_server import wire
from sim_server.arguments import add_asking_rule
from sim_server.episodes import TASKS, DecisionPoint, Episode, Scenario, load_scenario
from sim_server.teams import Team, load_team

if TYPE_CHECKING:  # torch (the manager extra) only when a manager is trained
    from manager_agent.policies.sac_manager import SACManager

VALIDATION_SEED0 = VALIDATION_SEEDS.start  # the held-out seeds (experiments.seeds)
TRAIN_SEED0 = TRAIN_SEEDS.start  # training episode k plays seed TRAIN_SEED0 + k
SIM_ID = "inprocess"


@dataclass(frozen=True)
class Rules:
    """How episodes ask and what they show: the paper's by default."""

    asking_rule: str = "every_step"
    observe_detections: bool = False

    def episode(self, scenario: Scenario, team: Team, task: str, seed: int) -> Episode:
        return Episode(
            scenario, team, task, seed, self.asking_rule, observe_detections=self.observe_detections
        )


PAPER = Rules()


def hello_for(team: Team, scenario: Scenario, rules: Rules = PAPER) -> Hello:
    return wire.hello_for(
        SIM_ID, team, scenario, rules.asking_rule, observe_detections=rules.observe_detections
    )


def to_event(index: int, ep: Episode, point: DecisionPoint) -> Intervention:
    return wire.to_event(SIM_ID, index, ep, point)


def play_episode(
    manager: Manager, hello: Hello, ep: Episode, index: int
) -> tuple[str, float, list[str]]:
    """One episode through the Manager interface, as ``manager-agent`` drives it: the
    outcome, the episodic reward R and the drivers named (every in-process harness plays
    episodes with this one loop)."""
    tally = EpisodeTally()
    event = to_event(index, ep, ep.next_point())
    manager.episode_start(hello, event)
    decisions: list[str] = []
    while True:
        tally.add(event.onsets)
        if event.terminal:
            break
        decisions.append(manager.decide(Decision(hello, event)))
        ep.delegate(decisions[-1])
        event = to_event(index, ep, ep.next_point())
    reward = episodic_reward(event.outcome == "goal", tally.onsets)
    manager.episode_end(hello, event, reward)
    return event.outcome or "", reward, decisions


def play(
    manager: Manager,
    hello: Hello,
    team: Team,
    scenario: Scenario,
    task: str,
    seed: int,
    index: int,
    rules: Rules = PAPER,
) -> tuple[bool, float, int]:
    """One episode of ``rules``: (goal, R, decisions)."""
    outcome, reward, decisions = play_episode(
        manager, hello, rules.episode(scenario, team, task, seed), index
    )
    return outcome == "goal", reward, len(decisions)


def heldout_seeds(n_per_task: int, tasks: Sequence[str] = TASKS) -> list[tuple[str, int]]:
    return [(task, VALIDATION_SEED0 + k) for k in range(n_per_task) for task in tasks]


def solo_goals(team: Team, scenario: Scenario, driver: str, seeds: Sequence[tuple[str, int]]):
    """1/0 per test seed for a solo driver (the baseline the manager is paired against)."""
    return [
        int(Episode(scenario, team, task, seed).run(lambda _p: driver).outcome == "goal")
        for task, seed in seeds
    ]


def manager_goals(
    manager: Manager,
    hello: Hello,
    team: Team,
    scenario: Scenario,
    seeds: Sequence,
    rules: Rules = PAPER,
) -> list[int]:
    return [
        int(play(manager, hello, team, scenario, task, seed, 10_000_000 + i, rules)[0])
        for i, (task, seed) in enumerate(seeds)
    ]


def train(
    manager: SACManager,
    team: Team,
    scenario: Scenario,
    episodes: int,
    *,
    eval_every: int = 0,
    eval_seeds: Sequence[tuple[str, int]] = (),
    progress: bool = False,
    until: Callable[[SACManager], bool] | None = None,
    rules: Rules = PAPER,
    start: int = 0,
) -> int:
    """Run training episodes ``start`` .. ``episodes - 1`` (episode k on seed TRAIN_SEED0 + k, tasks in
    rotation: a run resumed from a checkpoint after ``start`` episodes continues with the
    episodes an uninterrupted run would play); every ``eval_every`` episodes a greedy
    evaluation on ``eval_seeds`` goes into the manager's log. Returns the number of episodes
    reached (fewer if ``until`` says stop after an evaluation)."""
    hello = hello_for(team, scenario, rules)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, initial=start, desc=f"sac {team.name}", file=sys.stderr)
    for k in range(start, episodes):
        task = scenario.tasks[k % len(scenario.tasks)]
        _, reward, _ = play(manager, hello, team, scenario, task, TRAIN_SEED0 + k, k, rules)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(phase=manager.phase(), R=f"{reward:+.2f}")
        if eval_every and eval_seeds and (k + 1) % eval_every == 0:
            n_g = evaluate(manager, team, scenario, eval_seeds, rules)
            manager.log({"eval_after": k + 1, "n_g": n_g, "n": len(eval_seeds)})
            if until is not None and until(manager):
                return k + 1
    if bar is not None:
        bar.close()
    return episodes


def evaluate(
    manager: SACManager,
    team: Team,
    scenario: Scenario,
    seeds: Sequence[tuple[str, int]],
    rules: Rules = PAPER,
) -> float:
    """Greedy n_g on ``seeds``, without learning (the manager's flag is restored after)."""
    was = manager.greedy
    manager.greedy = True
    try:
        goals = manager_goals(
            manager, hello_for(team, scenario, rules), team, scenario, seeds, rules
        )
    finally:
        manager.greedy = was
    return sum(goals) / len(goals)


def settings(pairs: list[str], ap: argparse.ArgumentParser) -> dict[str, object]:
    """``KEY=VALUE`` pairs, each value read as TOML (the SAC config's own format)."""
    out: dict[str, object] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        try:
            if not sep:
                raise ValueError("no '='")
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            ap.error(f"--set {pair!r}: KEY=VALUE with a TOML value ({exc})")
    return out


def interval_text(goals: Sequence[int]) -> str:
    """n_g with its labelled 95 % Wilson interval, e.g. ``0.900 (95 % Wilson 0.84-0.94)``."""
    lo, hi = wilson(sum(goals), len(goals))
    return f"{sum(goals) / len(goals):.3f} (95 % Wilson {lo:.3f}-{hi:.3f})"


def comparison_line(mine: Sequence[int], theirs: Sequence[int], driver: str) -> str:
    """The manager against one solo driver on the same seeds: both n_g with their intervals,
    the paired difference and the seeds where only one of them reached the goal."""
    only_mine = sum(a > b for a, b in zip(mine, theirs, strict=True))
    only_theirs = sum(b > a for a, b in zip(mine, theirs, strict=True))
    diff = (sum(mine) - sum(theirs)) / len(mine)
    return (
        f"manager n_g {interval_text(mine)} vs {driver} solo {interval_text(theirs)}: "
        f"paired difference {diff:+.3f} on {len(mine)} seeds "
        f"(goal for the manager only on {only_mine}, for {driver} only on {only_theirs})"
    )


def write_goals(
    path: str,
    seeds: Sequence[tuple[str, int]],
    mine: Sequence[int],
    solos: dict[str, list[int]],
    config: dict[str, object],
    episodes: int,
) -> None:
    """The held-out outcomes as JSON: seeds, the manager's and each solo driver's goals."""
    data = {
        "seeds": [list(s) for s in seeds],
        "manager": list(mine),
        "solo": solos,
        "config": config,
        "training_episodes": episodes,
    }
    with open(path, "w") as f:
        json.dump(data, f)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = ProgramParser(prog="train_inprocess", description=__doc__)
    ap.add_argument("--team", default="distracted_none", help="team name or file")
    resumed = "on --resume, the checkpoint's"
    ap.add_argument("--seed", type=count, help=f"manager seed (default 0; {resumed})")
    ap.add_argument("--solo", type=count, help=f"solo episodes per driver (default 20; {resumed})")
    ap.add_argument("--random", type=count, help=f"random-choice episodes (default 20; {resumed})")
    ap.add_argument("--learn", type=count, default=150, help="learning episodes")
    ap.add_argument("--test-per-task", type=positive(int), default=50, help="held-out per task")
    ap.add_argument(
        "--eval-every",
        type=count,
        default=0,
        help="greedy evaluation every N episodes into the log (0: none)",
    )
    ap.add_argument("--log", default=None, help="JSONL training log")
    ap.add_argument("--csv", default=None, help="CSV training log: one row per finished episode")
    ap.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="TensorBoard event folder (needs the tensorboard extra)",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=count,
        default=0,
        metavar="N",
        help="periodic checkpoints every N finished episodes (with --checkpoint-dir)",
    )
    ap.add_argument(
        "--checkpoint-dir",
        default=None,
        metavar="DIR",
        help="where they go: latest.pt and episode-NNNNNN.pt",
    )
    ap.add_argument(
        "--resume",
        default=None,
        metavar="CHECKPOINT",
        help="a checkpoint file or folder: continue its run where it stopped",
    )
    ap.add_argument("--save", default=None, help="checkpoint path written at the end")
    ap.add_argument(
        "--goals-out",
        default=None,
        metavar="JSON",
        help="write the held-out outcomes, seed by seed (manager and each solo driver), for "
        "paired comparisons of runs on the same seeds",
    )
    ap.add_argument(
        "--scenario", default=None, metavar="SCENARIO", help="built-in scenario name or TOML file"
    )
    add_asking_rule(ap)
    ap.add_argument(
        "--observe-detections",
        action="store_true",
        help="the drivers' detections (beyond the paper)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a SACConfig setting (TOML value), e.g. --set hidden=256 --set credit='\"last\"'",
    )
    args = ap.parse_args(argv)
    args.settings = settings(args.set, ap)
    if args.goals_out and (
        Path(args.goals_out).is_dir() or not Path(args.goals_out).parent.is_dir()
    ):  # found now, not after the training
        ap.error(f"--goals-out {args.goals_out}: not a file in an existing folder")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        from manager_agent.policies.sac import SACConfig
        from manager_agent.policies.sac_manager import SACManager
    except ImportError as exc:
        print(f"train_inprocess: needs torch ({exc}): pip install 'hybrid-delegation[manager]'",
              file=sys.stderr)  # fmt: skip
        return 2
    known = {f.name for f in fields(SACConfig)}
    if unknown := sorted(set(args.settings) - known):  # e.g. seed: an option of its own
        print(f"train_inprocess: --set takes SAC settings, not {unknown}; known: {sorted(known)}",
              file=sys.stderr)  # fmt: skip
        return 2

    rules = Rules(args.asking_rule, args.observe_detections)
    # the paper's schedule for a new run; on --resume only what was given (checked against it)
    default = None if args.resume else 20
    schedule = {
        k: v if v is not None else default
        for k, v in (("solo_episodes", args.solo), ("random_episodes", args.random))
        if v is not None or default is not None
    }
    manager = None
    try:
        team, scenario = load_team(args.team), Scenario(load_scenario(args.scenario))
        manager = SACManager(
            seed=args.seed,
            checkpoint=args.resume,
            log_path=args.log,
            csv_path=args.csv,
            tensorboard_dir=args.tensorboard,
            checkpoint_every=args.checkpoint_every,
            checkpoint_dir=args.checkpoint_dir,
            save_path=args.save,
            **{**schedule, **args.settings},
        )
        cfg = manager.cfg
        total = cfg.solo_episodes * len(team.driver_names) + cfg.random_episodes + args.learn
        seeds = heldout_seeds(args.test_per_task, scenario.tasks)
        t0 = time.perf_counter()
        train(
            manager,
            team,
            scenario,
            total,
            eval_every=args.eval_every,
            eval_seeds=seeds,
            progress=True,
            rules=rules,
            start=manager.episodes_done,
        )
        wall = time.perf_counter() - t0
        hello = hello_for(team, scenario, rules)
        manager.greedy = True
        mine = manager_goals(manager, hello, team, scenario, seeds, rules)
        solos = {d: solo_goals(team, scenario, d, seeds) for d in team.driver_names}
        for driver, theirs in solos.items():
            print(comparison_line(mine, theirs, driver))
        print(f"training: {total} episodes in {wall:.1f} s")
        if args.goals_out:
            write_goals(args.goals_out, seeds, mine, solos, manager.cfg.to_dict(), total)
    except (OSError, ValueError) as exc:  # a bad file, a resumed net unlike this team's hello
        print(f"train_inprocess: {exc}", file=sys.stderr)
        return 2
    finally:  # the trained manager is saved whatever failed after its training
        if manager is not None:
            manager.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

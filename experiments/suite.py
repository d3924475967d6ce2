"""`hybrid-suite`: the paper's experiments end to end, through the real processes.

    hybrid-suite experiments/suites/paper.toml --out results/paper
    hybrid-suite --quick --out results/quick          # the smoke version (experiments/suites/quick.toml)

For every team of the suite: each driver solo, the random manager, a SAC manager trained per
training seed (over Zenoh, from the events it receives) and evaluated greedily, all on the same
test seeds; and the oracle bound (in-process branching). Writes ``results.json`` (everything,
with provenance), ``results.md`` (tables with Wilson intervals, paired McNemar tests, target
verdicts) and ``figures/``. Resumable: a finished cell (a results file with every test episode)
is not run again; an unfinished one is run again from scratch.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
import tomllib
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from experiments.processes import run_cell
from experiments.stats import mcnemar, wilson
from sim_server.config import is_int
from sim_server.episodes import Scenario, ScenarioConfig, load_scenario
from sim_server.results import provenance, read_results
from sim_server.teams import load_team

HERE = Path(__file__).parent
QUICK = HERE / "suites" / "quick.toml"
CONTROLS = ("solo", "random", "sac", "sb3", "oracle")
NON_INFERIORITY = 0.05  # points: "not worse than the error-free solo driver by more than 5"


@dataclass
class Suite:
    name: str
    teams: list[str]
    tasks: list[str]
    controls: list[str]
    test_seeds: tuple[int, int]
    train_seed0: int
    train_episodes: int
    training_seeds: list[int]
    oracle_budget: int
    sac: dict[str, Any] = field(default_factory=dict)
    sb3_algo: str = "dqn"  # the optional "sb3" control: a Stable-Baselines3 manager
    sb3_timesteps: int = 20_000  # decisions it trains on, in-process through ManagerEnv
    # ScenarioConfig keys, or a built-in scenario's name ("grid"); {}: the paper's
    scenario: dict[str, Any] | str = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        """Every field's type and range, so that a bad suite file fails at once, in one line."""

        def names(x: object) -> bool:
            return isinstance(x, list) and bool(x) and all(isinstance(v, str) for v in x)

        seeds = self.test_seeds
        checks = {
            "name": (isinstance(self.name, str) and bool(self.name), "a non-empty string"),
            "teams": (names(self.teams), "a non-empty list of team names or files"),
            "tasks": (names(self.tasks), "a non-empty list of task names"),
            "controls": (
                names(self.controls) and set(self.controls) <= set(CONTROLS),
                f"a non-empty list drawn from {list(CONTROLS)}",
            ),
            "test_seeds": (
                len(seeds) == 2 and all(map(is_int, seeds)) and seeds[0] < seeds[1],
                "[first, end) with 0 <= first < end",
            ),
            "train_seed0": (is_int(self.train_seed0), "an integer >= 0"),
            "train_episodes": (is_int(self.train_episodes, 1), "an integer >= 1"),
            "training_seeds": (
                isinstance(self.training_seeds, list) and all(map(is_int, self.training_seeds)),
                "a list of integers >= 0",
            ),
            "oracle_budget": (is_int(self.oracle_budget, 1), "an integer >= 1"),
            "sac": (isinstance(self.sac, dict), "a table"),
            "sb3_algo": (isinstance(self.sb3_algo, str), "a string"),
            "sb3_timesteps": (is_int(self.sb3_timesteps, 1), "an integer >= 1"),
            "scenario": (
                isinstance(self.scenario, dict | str),
                "a table of ScenarioConfig keys or a built-in scenario's name",
            ),
        }
        for key, (ok, want) in checks.items():
            if not ok:
                raise ValueError(f"{key} must be {want}, got {getattr(self, key)!r}")

    @classmethod
    def load(cls, path: Path) -> Suite:
        text = path.read_text(encoding="utf-8")
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"suite {path}: not valid TOML: {exc}") from None
        known = set(cls.__dataclass_fields__) - {"source"}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValueError(f"suite {path}: unknown key(s) {unknown}; known: {sorted(known)}")
        missing = sorted(
            k
            for k, f in cls.__dataclass_fields__.items()
            if k not in raw and f.default is MISSING and f.default_factory is MISSING
        )
        if missing:
            raise ValueError(f"suite {path}: missing key(s) {missing}")
        seeds = raw["test_seeds"]
        try:
            suite = cls(
                **{
                    **raw,
                    "test_seeds": tuple(seeds) if isinstance(seeds, list) else (),
                    "source": text,
                }
            )
        except ValueError as exc:
            raise ValueError(f"suite {path}: {exc}") from None
        for team in suite.teams:
            load_team(team)  # fail now, not an hour in
        offered = suite.build_scenario().tasks
        missing = [t for t in suite.tasks if t not in offered]
        if missing:
            raise ValueError(f"suite {path}: task(s) {missing} not offered by its map: {offered}")
        return suite

    def build_scenario(self) -> Scenario:
        return Scenario(load_scenario(self.scenario or None))

    @property
    def seeds_arg(self) -> str:
        return f"{self.test_seeds[0]}:{self.test_seeds[1]}"

    @property
    def n_test(self) -> int:
        return (self.test_seeds[1] - self.test_seeds[0]) * len(self.tasks)


# ---------------------------------------------------------------------- running cells
def claim_scenario(out: Path, suite: Suite) -> str | None:
    """Resuming reuses every finished cell, checkpoint and model in ``out``: they must all
    be of this suite's scenario. Records it in ``out/scenario.json`` (a folder written before
    scenarios were recorded holds the default's). Returns what is wrong, or None."""
    record = out / "scenario.json"
    mine = suite.build_scenario().config.to_mapping()
    if record.exists():
        theirs = json.loads(record.read_text(encoding="utf-8"))
    elif (out / "cells").exists():
        theirs = ScenarioConfig().to_mapping()
    else:
        theirs = mine
    if theirs != mine:
        return f"{out} holds the results of another scenario ({record}); use another --out"
    record.write_text(json.dumps(mine, indent=1), encoding="utf-8")
    return None


def add_wall_time(out: Path, seconds: float) -> dict[str, float | int]:
    """The wall time of every invocation that ran in ``out``, this one included: a resumed
    suite reports what all its cells took, not only the last (often empty) invocation."""
    record = out / "wall_time.json"
    past = json.loads(record.read_text(encoding="utf-8")) if record.exists() else {}
    total = {
        "wall_s": past.get("wall_s", 0.0) + seconds,
        "invocations": past.get("invocations", 0) + 1,
    }
    record.write_text(json.dumps(total), encoding="utf-8")
    return total


def cell_complete(path: Path, expected: int) -> bool:
    if not path.exists():
        return False
    _, eps = read_results(path)
    return sum(e["outcome"] != "aborted" for e in eps) >= expected


def scenario_arguments(suite: Suite, out: Path) -> list[str]:
    """The ``--scenario`` arguments of every cell's programs: a built-in name as it is, a
    table written once to ``out/scenario.toml``; none for the paper's scenario."""
    if isinstance(suite.scenario, str):
        return ["--scenario", suite.scenario]
    if not suite.scenario:
        return []
    scenario_file = out / "scenario.toml"
    scenario_file.write_text(_toml(suite.scenario, {}), encoding="utf-8")
    return ["--scenario", str(scenario_file)]


def run_team(suite: Suite, team_name: str, out: Path, bar: tqdm, scenario_args: list[str]) -> None:
    team = load_team(team_name)  # a built-in name or a team file
    cells = out / "cells" / team.name
    cells.mkdir(parents=True, exist_ok=True)
    tasks = ",".join(suite.tasks)

    def cell(name: str, expected: int, **kw: Any) -> None:
        path = cells / f"{name}.jsonl"
        if cell_complete(path, expected):
            bar.update(expected)
            return
        path.unlink(missing_ok=True)
        bar.set_postfix_str(f"{team.name}: {name}")
        code = run_cell(
            team=team_name,
            tasks=tasks,
            results=path,
            on_progress=bar.update,
            quiet=True,
            extra_sim_args=scenario_args,
            **kw,
        )
        if code != 0 or not cell_complete(path, expected):
            raise RuntimeError(f"cell {team.name}/{name} failed (sim-server exit code {code})")

    if "solo" in suite.controls:
        for driver in team.driver_names:
            cell(f"solo-{driver}", suite.n_test, seeds=suite.seeds_arg, solo=driver)
    if "random" in suite.controls:
        cell("random", suite.n_test, seeds=suite.seeds_arg, manager="random", manager_seed=0)
    if "sac" in suite.controls:
        for k in suite.training_seeds:
            ckpt = cells / f"sac-s{k}.pt"
            n_train_seeds = -(-suite.train_episodes // len(suite.tasks))
            first = suite.train_seed0 + 10_000 * k
            if not ckpt.exists():
                cfg = cells / f"sac-s{k}.train.toml"
                cfg.write_text(
                    _toml(
                        {
                            "save_path": str(ckpt),
                            "log_path": str(cells / f"sac-s{k}.train.log.jsonl"),
                        },
                        suite.sac,
                    )
                )
                (cells / f"sac-s{k}.train.jsonl").unlink(missing_ok=True)
                cell(
                    f"sac-s{k}.train",
                    n_train_seeds * len(suite.tasks),
                    seeds=f"{first}:{first + n_train_seeds}",
                    manager="sac",
                    manager_config=cfg,
                    manager_seed=k,
                )
            else:
                bar.update(n_train_seeds * len(suite.tasks))
            cfg = cells / f"sac-s{k}.eval.toml"
            cfg.write_text(_toml({"checkpoint": str(ckpt), "greedy": True}, {}))
            cell(
                f"sac-s{k}",
                suite.n_test,
                seeds=suite.seeds_arg,
                manager="sac",
                manager_config=cfg,
                manager_seed=k,
            )
    if "sb3" in suite.controls:  # optional (needs the gym and sb3 extras)
        for k in suite.training_seeds:
            model = cells / f"sb3-s{k}.zip"
            if not model.exists():
                bar.set_postfix_str(f"{team.name}: sb3-s{k} training")
                subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "experiments.train_sb3",
                        "--team",
                        team_name,
                        *scenario_args,
                        "--tasks",
                        tasks,
                        "--algo",
                        suite.sb3_algo,
                        "--timesteps",
                        str(suite.sb3_timesteps),
                        "--seed",
                        str(k),
                        "--out",
                        str(model),
                        "--eval-per-task",
                        "0",
                        "--no-progress",
                    ],
                    check=True,
                    stdout=subprocess.DEVNULL,
                )
            cfg = cells / f"sb3-s{k}.eval.toml"
            cfg.write_text(_toml({"model": str(model)}, {}))
            cell(
                f"sb3-s{k}",
                suite.n_test,
                seeds=suite.seeds_arg,
                manager="manager_agent.managers.sb3:SB3Manager",
                manager_config=cfg,
            )
    if "oracle" in suite.controls:
        path = cells / "oracle.jsonl"
        if cell_complete(path, suite.n_test):
            bar.update(suite.n_test)
        else:
            bar.set_postfix_str(f"{team.name}: oracle")
            run_oracle(team_name, suite, path, bar)


def _toml(top: dict[str, Any], sac: dict[str, Any]) -> str:
    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, dict):  # an inline table
            return "{" + ", ".join(f"{json.dumps(k)} = {val(x)}" for k, x in v.items()) + "}"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return json.dumps(v)

    lines = [f"{k} = {val(v)}" for k, v in top.items()]
    if sac:
        lines += ["", "[sac]"] + [f"{k} = {val(v)}" for k, v in sac.items()]
    return "\n".join(lines) + "\n"


def run_oracle(team_name: str, suite: Suite, path: Path, bar: tqdm) -> None:
    """The oracle runs in-process: it branches the simulation itself (it is no manager)."""
    from sim_server.episodes import Episode
    from sim_server.references.oracle import oracle

    team, scenario = load_team(team_name), suite.build_scenario()
    path.unlink(missing_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(
            json.dumps(
                {
                    "type": "run",
                    "team": team.name,
                    "team_spec": team.spec,
                    "mode": "oracle",
                    "budget": suite.oracle_budget,
                    "scenario": scenario.config.to_mapping(),
                }
            )
            + "\n"
        )
        for seed in range(*suite.test_seeds):
            for task in suite.tasks:
                res = oracle(Episode(scenario, team, task, seed), suite.oracle_budget)
                f.write(
                    json.dumps(
                        {
                            "type": "episode",
                            "seed": seed,
                            "task": task,
                            "outcome": res.verdict,
                            "expansions": res.expansions,
                        }
                    )
                    + "\n"
                )
                bar.update(1)


# ---------------------------------------------------------------------- analysis
def _outcomes(path: Path, suite: Suite) -> dict[tuple[str, int], dict]:
    _, eps = read_results(path)
    return {(e["task"], e["seed"]): e for e in eps if e["outcome"] != "aborted"}


def analyse_team(suite: Suite, team_name: str, out: Path) -> dict[str, Any]:
    team = load_team(team_name)
    cells = out / "cells" / team.name
    keys = [(t, s) for s in range(*suite.test_seeds) for t in suite.tasks]
    controls: dict[str, dict] = {}
    for path in sorted(cells.glob("*.jsonl")):
        name = path.stem
        if name.endswith(".train") or name.endswith(".log") or name == "oracle":
            continue
        controls[name] = _outcomes(path, suite)
    by_task: dict[str, dict[str, Any]] = {}
    for name, recs in controls.items():
        by_task[name] = {}
        for task in [*suite.tasks, "all"]:
            ks = [k for k in keys if task in ("all", k[0])]
            goals = [recs[k]["outcome"] == "goal" for k in ks]
            n, g = len(goals), sum(goals)
            lo, hi = wilson(g, n)
            on = {
                c: sum(recs[k]["onset_counts"].get(c, 0) for k in ks) / n
                for c in ("proximity", "collision", "speed")
            }
            by_task[name][task] = {
                "n": n,
                "n_g": g / n,
                "ci95": [lo, hi],
                "decisions": sum(len(recs[k]["decisions"]) for k in ks) / n,
                "onsets": on,
            }
    oracle_path = cells / "oracle.jsonl"
    oracle: dict[str, Any] = {}
    if oracle_path.exists():
        _, eps = read_results(oracle_path)
        recs = {(e["task"], e["seed"]): e["outcome"] for e in eps}
        for task in [*suite.tasks, "all"]:
            ks = [k for k in keys if task in ("all", k[0])]
            known = sum(recs[k] == "success" for k in ks)
            unknown = sum(recs[k] == "unknown" for k in ks)
            oracle[task] = {
                "n": len(ks),
                "lower": known / len(ks),
                "upper": (known + unknown) / len(ks),
                "unknown": unknown,
            }
    # Paired comparisons on the same seeds: every SAC run against each solo driver and random.
    paired: dict[str, Any] = {}
    solos = [f"solo-{d}" for d in team.driver_names if f"solo-{d}" in controls]
    for sac in [c for c in controls if c.startswith(("sac", "sb3"))]:
        for other in [*solos, "random"]:
            if other not in controls:
                continue
            for task in [*suite.tasks, "all"]:
                ks = [k for k in keys if task in ("all", k[0])]
                a = [controls[sac][k]["outcome"] == "goal" for k in ks]
                b = [controls[other][k]["outcome"] == "goal" for k in ks]
                paired[f"{sac} vs {other} / {task}"] = mcnemar(a, b)
    return {
        "team": team.name,
        "kind": team_kind(team),
        "drivers": list(team.driver_names),
        "controls": by_task,
        "oracle": oracle,
        "paired": paired,
        "targets": targets(team, by_task, paired, suite),
    }


def team_kind(team) -> str:
    """Biased: one driver is error-free; mixed: every driver has a degraded context."""
    return "biased" if any(d.context.kind == "none" for d in team.drivers) else "mixed"


def targets(team, by_task, paired, suite: Suite) -> dict[str, Any]:
    """The issue's targets, by paired tests on the same seeds."""
    sacs = [c for c in by_task if c.startswith("sac")]
    if not sacs:
        return {}
    out = {}
    for sac in sacs:
        if team_kind(team) == "biased":
            free = next(f"solo-{d.name}" for d in team.drivers if d.context.kind == "none")
            worst = min(paired[f"{sac} vs {free} / {t}"]["diff_ci95"][0] for t in suite.tasks)
            ok = all(
                paired[f"{sac} vs {free} / {t}"]["diff_ci95"][0] >= -NON_INFERIORITY
                for t in suite.tasks
            )
            out[sac] = {
                "rule": f"not worse than {free} by more than {NON_INFERIORITY:.0%} on any task "
                "(lower 95 % bound of the paired difference)",
                "met": ok,
                "worst_lower_bound": worst,
            }
        else:
            solos = [c for c in by_task if c.startswith("solo-")]
            best = max(solos, key=lambda c: by_task[c]["all"]["n_g"])
            beats = by_task[sac]["all"]["n_g"] > by_task[best]["all"]["n_g"]
            sig_worse = [
                t
                for t in suite.tasks
                if paired[f"{sac} vs {best} / {t}"]["p_value"] < 0.05
                and paired[f"{sac} vs {best} / {t}"]["diff"] < 0
            ]
            out[sac] = {
                "rule": f"beats the best solo ({best}) over all tasks and is not "
                "significantly worse (McNemar p < 0.05) on any task",
                "met": beats and not sig_worse,
                "best_solo": best,
                "significantly_worse_on": sig_worse,
            }
    return out


# ---------------------------------------------------------------------- reports
def markdown(report: dict[str, Any]) -> str:
    suite = report["suite"]
    lines = [
        f"# Suite `{suite['name']}`",
        "",
        f"Test seeds {suite['test_seeds'][0]}..{suite['test_seeds'][1] - 1} per task "
        f"(the same for every control case); n_g with 95 % Wilson intervals; decisions = "
        "the manager's decisions per episode (solo: the would-be interventions); onsets per "
        "episode. Oracle: bounds [known / N, (known + unknown) / N]; `/oracle` = n_g over the "
        f"oracle's upper and lower bound. Wall time {report['wall_s'] / 60:.1f} min"
        f" ({report.get('invocations', 1)} invocation(s) of the command).",
        "",
    ]
    scenario = suite.get("scenario")
    if scenario and scenario != ScenarioConfig().to_mapping():
        lines += [
            f"Scenario: map `{scenario['map']}` with options {scenario['map_options']}, the team "
            f"from arm {scenario['team_arm']} (every setting is in results.json).",
            "",
        ]
    for t in report["teams"]:
        lines += [f"## {t['team']} ({t['kind']}: {', '.join(t['drivers'])})", ""]
        tasks = suite["tasks"]
        lines.append(
            "| control | "
            + " | ".join(f"{x} n_g" for x in [*tasks, "all"])
            + " | decisions/ep | proximity/ep | collision/ep | /oracle (all) |"
        )
        lines.append("|---|" + "---|" * (len(tasks) + 5))
        orc = t["oracle"].get("all")
        for name, per in t["controls"].items():
            cells = [
                f"{per[x]['n_g']:.3f} [{per[x]['ci95'][0]:.2f}, {per[x]['ci95'][1]:.2f}]"
                for x in [*tasks, "all"]
            ]
            a = per["all"]
            frac = (
                f"{a['n_g'] / orc['upper']:.2f}–{a['n_g'] / orc['lower']:.2f}"
                if orc and orc["lower"] > 0
                else ""
            )
            lines.append(
                f"| {name} | " + " | ".join(cells) + f" | {a['decisions']:.2f} | "
                f"{a['onsets']['proximity']:.2f} | {a['onsets']['collision']:.2f} | {frac} |"
            )
        if t["oracle"]:
            cells = [
                f"[{t['oracle'][x]['lower']:.3f}, {t['oracle'][x]['upper']:.3f}]"
                for x in [*tasks, "all"]
            ]
            lines.append("| oracle | " + " | ".join(cells) + " | | | | |")
        lines += ["", "Paired (same seeds, exact McNemar): difference in n_g [95 % CI], p", ""]
        for key, r in t["paired"].items():
            lines.append(
                f"- {key}: {r['diff']:+.3f} [{r['diff_ci95'][0]:+.3f}, {r['diff_ci95'][1]:+.3f}], "
                f"p = {r['p_value']:.3g} ({r['a_only']} vs {r['b_only']} discordant)"
            )
        for sac, v in t["targets"].items():
            lines.append(
                f"- **target** ({sac}): {v['rule']}: **{'met' if v['met'] else 'NOT met'}**"
            )
        lines.append("")
        lines.append(f"![n_g]({'figures/' + t['team'] + '.png'})")
        lines.append("")
    return "\n".join(lines)


def figures(report: dict[str, Any], out: Path) -> None:
    """Grouped bars of n_g per task with Wilson error bars, and decisions per episode."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("hybrid-suite: matplotlib is not installed; no figures (pip install '.[plots]')")
        return
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    tasks = report["suite"]["tasks"]
    for t in report["teams"]:
        names = list(t["controls"])
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
        width = 0.8 / (len(names) + (1 if t["oracle"] else 0))
        for i, name in enumerate(names):
            per = t["controls"][name]
            xs = [k + i * width for k in range(len(tasks))]
            ys = [per[x]["n_g"] for x in tasks]
            err = [
                [max(0.0, y - per[x]["ci95"][0]) for x, y in zip(tasks, ys, strict=True)],
                [max(0.0, per[x]["ci95"][1] - y) for x, y in zip(tasks, ys, strict=True)],
            ]
            ax1.bar(xs, ys, width, yerr=err, capsize=2, label=name)
            ax2.bar(xs, [per[x]["decisions"] for x in tasks], width, label=name)
        if t["oracle"]:
            i = len(names)
            xs = [k + i * width for k in range(len(tasks))]
            lo = [t["oracle"][x]["lower"] for x in tasks]
            hi = [t["oracle"][x]["upper"] for x in tasks]
            ax1.bar(xs, lo, width, color="lightgrey", edgecolor="black", label="oracle (lower)")
            ax1.bar(
                xs,
                [h - lo_ for h, lo_ in zip(hi, lo, strict=True)],
                width,
                bottom=lo,
                color="white",
                edgecolor="black",
                hatch="//",
            )
        for ax, title in ((ax1, "n_g (95 % Wilson)"), (ax2, "decisions per episode")):
            ax.set_xticks([k + 0.4 - width / 2 for k in range(len(tasks))], tasks)
            ax.set_title(f"{t['team']}: {title}")
        ax1.set_ylim(0, 1.05)
        ax1.legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(figdir / f"{t['team']}.png", dpi=90)
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hybrid-suite",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("suite", nargs="?", default=None, help="suite TOML (default: the paper's)")
    ap.add_argument("--quick", action="store_true", help="the smoke suite (suites/quick.toml)")
    ap.add_argument("--out", default=None, help="output folder (default: results/<suite name>)")
    args = ap.parse_args(argv)
    path = QUICK if args.quick else Path(args.suite or HERE / "suites" / "paper.toml")
    try:
        suite = Suite.load(path)
    except (OSError, ValueError) as exc:
        print(f"hybrid-suite: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or f"results/{suite.name}")
    out.mkdir(parents=True, exist_ok=True)
    problem = claim_scenario(out, suite)
    if problem:
        print(f"hybrid-suite: {problem}", file=sys.stderr)
        return 2

    def episodes_of(team: str) -> int:  # for the progress bar
        n_cells = (
            len(load_team(team).drivers) * ("solo" in suite.controls)
            + ("random" in suite.controls)
            + ("oracle" in suite.controls)
            + len(suite.training_seeds) * (("sac" in suite.controls) + ("sb3" in suite.controls))
        )
        n_train = -(-suite.train_episodes // len(suite.tasks)) * len(suite.tasks)
        return (
            suite.n_test * n_cells + ("sac" in suite.controls) * len(suite.training_seeds) * n_train
        )

    t0 = time.perf_counter()
    with tqdm(
        total=sum(map(episodes_of, suite.teams)), desc=f"suite {suite.name}", unit="ep"
    ) as bar:
        scenario_args = scenario_arguments(suite, out)
        for team in suite.teams:
            run_team(suite, team, out, bar, scenario_args)
    report = {
        "suite": {
            "name": suite.name,
            "file": str(path),
            "sha256": hashlib.sha256(suite.source.encode()).hexdigest(),
            "tasks": suite.tasks,
            "test_seeds": list(suite.test_seeds),
            "train_seed0": suite.train_seed0,
            "train_episodes": suite.train_episodes,
            "training_seeds": suite.training_seeds,
            "oracle_budget": suite.oracle_budget,
            "sac": suite.sac,
            "scenario": suite.build_scenario().config.to_mapping(),
        },
        "provenance": provenance(),
        **add_wall_time(out, time.perf_counter() - t0),
        "teams": [analyse_team(suite, team, out) for team in suite.teams],
    }
    (out / "results.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    figures(report, out)
    (out / "results.md").write_text(markdown(report), encoding="utf-8")
    print(f"hybrid-suite: {out / 'results.md'} ({report['wall_s'] / 60:.1f} min)")
    for t in report["teams"]:
        for sac, v in t["targets"].items():
            print(f"  {t['team']} {sac}: target {'met' if v['met'] else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`sim-server render`: replay a recorded episode from its results file as a GIF, MP4 or PNG."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim_server.episodes import Scenario, load_scenario


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="sim-server render", description="Render a recorded episode.")
    ap.add_argument("results")
    ap.add_argument("--index", type=int, default=0, help="which episode line (0-based)")
    ap.add_argument("--out", required=True, help=".gif, .mp4 or .png (last frame)")
    ap.add_argument("--fps", type=int, default=10)
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.suffix not in (".gif", ".mp4", ".png"):
        eprint(f"sim-server render: --out {args.out}: the name must end in .gif, .mp4 or .png")
        return 2
    if not out.parent.is_dir():
        eprint(f"sim-server render: --out {args.out}: no folder {out.parent}")
        return 2
    from sim_server.render import render_episode
    from sim_server.results import read_episodes_with_runs
    from sim_server.teams import build_team

    try:
        episodes = read_episodes_with_runs(args.results)
    except OSError as exc:
        eprint(f"sim-server render: {args.results}: {exc.strerror}")
        return 2
    if not 0 <= args.index < len(episodes):
        eprint(
            f"sim-server render: {args.results} has {len(episodes)} episodes; no index {args.index}"
        )
        return 2
    run, rec = episodes[args.index]  # the episode and the header of the run it belongs to
    if "team_spec" not in run:
        eprint(f"sim-server render: {args.results}: no run header before episode {args.index}")
        return 2
    try:
        team = build_team(run["team_spec"])
        scenario = Scenario(load_scenario(run.get("scenario")))  # None in older files: the default
    except ValueError as exc:
        eprint(f"sim-server render: {args.results}: {exc}")
        return 2
    decisions = rec["decisions"] or [rec.get("solo_driver") or team.driver_names[0]]
    n = render_episode(
        scenario,
        team,
        rec["task"],
        rec["seed"],
        decisions,
        args.out,
        fps=args.fps,
        asking_rule=run.get("asking_rule", "every_step"),
    )
    eprint(f"sim-server render: wrote {n} frames to {args.out}")
    return 0

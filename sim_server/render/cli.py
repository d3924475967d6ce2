"""`sim-server render`: replay a recorded episode from its results file as a GIF, MP4 or PNG.

    sim-server render out.jsonl --index 3 --out ep3.gif            # every step, with a legend
    sim-server render out.jsonl --index 3 --out ep3.mp4 --fps 20
    sim-server render out.jsonl --index 3 --out ep3.png            # the last frame (the outcome)
    sim-server render out.jsonl --index 3 --frame 40 --out s40.png  # the frame of step 40

The episode is run again from its seed, team, scenario and recorded decisions; it must end as
recorded (outcome and step count), or nothing is written. Aborted attempts are refused: their
decisions stop where the simulator lost its manager, so no replay of them is the episode.
Bad input is one line on stderr and exit code 2, with nothing written.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from protocol.program import ProgramParser

#: The formats a replay writes (by the suffix of --out).
KINDS = (".gif", ".mp4", ".png")


class RenderError(Exception):
    """Bad input: the one line printed after ``sim-server render:``."""


def parser() -> ProgramParser:
    ap = ProgramParser(prog="sim-server render", description=__doc__)
    ap.add_argument("results", help="a results file written by sim-server or hybrid-run")
    ap.add_argument("--index", type=int, default=0, help="which episode of the file, from 0")
    ap.add_argument(
        "--outcome",
        choices=("goal", "collision", "timeout"),
        default=None,
        help="the first episode (from --index on) that ended so, e.g. a collision to see why",
    )
    ap.add_argument("--out", required=True, help=".gif or .mp4 (every step) or .png (one frame)")
    ap.add_argument(
        "--frame", type=int, default=None, help="with a .png: this step's frame (default: the last)"
    )
    ap.add_argument("--fps", type=int, default=10, help="frames per second of a .gif or .mp4")
    ap.add_argument(
        "--size", type=int, default=800, help="the map's side in pixels (a panel is added)"
    )
    return ap


def check_args(args: Any) -> Path:
    """The output path, once the arguments that need no replay are known to be good."""
    out = Path(args.out)
    if out.suffix not in KINDS:
        raise RenderError(f"--out {args.out}: the name must end in .gif, .mp4 or .png")
    if not out.parent.is_dir():
        raise RenderError(f"--out {args.out}: no folder {out.parent}")
    if args.frame is not None and out.suffix != ".png":
        raise RenderError(f"--frame writes one image: --out must end in .png, not {out.suffix}")
    if args.fps < 1:
        raise RenderError(f"--fps {args.fps}: must be at least 1")
    if not 200 <= args.size <= 4000:
        raise RenderError(f"--size {args.size}: must be within 200..4000 pixels")
    return out


def check_libraries(out: Path) -> None:
    """Pillow for every image, imageio with its ffmpeg for an MP4: one line if missing."""
    try:
        import PIL  # noqa: F401
    except ImportError:
        raise RenderError(
            "needs Pillow (the 'render' extra): pip install 'hybrid-delegation[render]'"
        ) from None
    if out.suffix == ".mp4":
        try:
            import imageio  # noqa: F401
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError):
            raise RenderError(
                "an .mp4 needs imageio and imageio-ffmpeg (the 'render' extra): "
                "pip install 'hybrid-delegation[render]', or write a .gif"
            ) from None


def load_record(path: str, index: int, outcome: str | None = None) -> tuple[int, dict, dict]:
    """(index, run header, episode record) of episode ``index`` of the results file, checked;
    with ``outcome``, of the first episode from ``index`` on that ended so."""
    from sim_server.results import read_episodes_with_runs

    try:
        episodes = read_episodes_with_runs(path)
    except OSError as exc:
        raise RenderError(f"{path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise RenderError(f"{path}: not a results file (not text)") from None
    episodes = [(run, rec) for run, rec in episodes if isinstance(rec, dict)]
    if not episodes:
        raise RenderError(f"{path}: no episodes (not a results file?)")
    if outcome is not None:
        found = next(
            (
                i
                for i in range(max(index, 0), len(episodes))
                if episodes[i][1].get("outcome") == outcome
            ),
            None,
        )
        if found is None:
            raise RenderError(f"{path}: no episode from index {index} on ended in {outcome}")
        index = found
    if not 0 <= index < len(episodes):
        raise RenderError(f"{path} has {len(episodes)} episodes; no index {index}")
    run, rec = episodes[index]
    if "team_spec" not in run:
        raise RenderError(f"{path}: no run header before episode {index}")
    if rec.get("outcome") == "aborted":
        raise RenderError(
            f"{path}: episode {index} is an aborted attempt (the simulator lost its manager "
            f"after {rec.get('steps')} steps): it has no full episode to replay"
        )
    missing = [k for k in ("seed", "task", "outcome", "steps") if k not in rec]
    if missing:
        raise RenderError(f"{path}: episode {index} has no {', '.join(missing)}")
    return index, run, rec


def replay(run: dict, rec: dict, path: str, index: int):
    """Run the recorded episode again into frames; it must end as the record says."""
    from sim_server.episodes import Scenario, load_scenario
    from sim_server.render.replay import mismatch, record
    from sim_server.teams import build_team

    try:
        team = build_team(run["team_spec"])
        scenario = Scenario(load_scenario(run.get("scenario")))  # None in older files: the default
        decisions = rec.get("decisions") or [rec.get("solo_driver") or team.driver_names[0]]
        ep, frames = record(
            scenario,
            team,
            rec["task"],
            rec["seed"],
            decisions,
            asking_rule=run.get("asking_rule", "every_step"),
        )
    except (ValueError, TypeError, KeyError, ImportError) as exc:
        raise RenderError(f"{path}: episode {index}: {exc}") from None
    wrong = mismatch(ep, rec)
    if wrong is not None:
        raise RenderError(f"{path}: episode {index}: {wrong}; nothing written")
    return scenario, team, ep, frames


def render(args: Any) -> str:
    """Do the work; returns the message saying what was written."""
    out = check_args(args)
    check_libraries(out)
    from sim_server.render.frames import draw_frame, write_images
    from sim_server.render.replay import pick_frame

    index, run, rec = load_record(args.results, args.index, args.outcome)
    scenario, team, ep, frames = replay(run, rec, args.results, index)
    last = len(frames) - 1
    ending = f"episode {index}: {rec['outcome']} at step {rec['steps']}, as recorded"
    if out.suffix == ".png":
        if args.frame is None:
            n, what = pick_frame(frames)
        elif 0 <= args.frame <= last:
            n, what = args.frame, f"step {args.frame}"
        else:
            raise RenderError(f"--frame {args.frame}: episode {index} has frames 0..{last}")
        write_images([draw_frame(scenario, team, ep, frames[n], args.size, frames)], out, args.fps)
        return f"wrote frame {n} of 0..{last} ({what}; the episode ends in {ending}) to {out}"
    images = [draw_frame(scenario, team, ep, f, args.size, frames) for f in frames]
    write_images(images, out, args.fps)
    return f"wrote {len(images)} frames (steps 0..{last}, {args.fps} fps; {ending}) to {out}"


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    try:
        message = render(args)
    except RenderError as exc:
        print(f"sim-server render: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:  # writing: a full disk, a read-only folder, ffmpeg
        print(f"sim-server render: cannot write {args.out}: {getattr(exc, 'strerror', None) or exc}",
              file=sys.stderr)  # fmt: skip
        return 2
    print(f"sim-server render: {message}", file=sys.stderr)
    return 0

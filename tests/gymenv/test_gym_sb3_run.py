"""experiments.train_sb3's run folder and flags: SB3's conventions (is_success, Monitor,
EvalCallback on validation seeds, checkpoints, TensorBoard), and one-line usage errors."""

from __future__ import annotations

import csv
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.logger import Logger  # noqa: E402

from experiments import train_sb3  # noqa: E402
from experiments.sb3.callbacks import EVAL_COLUMNS, ValidationEval, eval_row  # noqa: E402
from experiments.sb3.evaluation import validation_episodes  # noqa: E402
from experiments.sb3.training import _eval_env  # noqa: E402
from experiments.seeds import VALIDATION_SEEDS  # noqa: E402
from gym_env.inprocess import ManagerEnv  # noqa: E402
from manager_agent.managers.sb3 import SB3Manager  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TEAM = "distracted_none"

pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum).*")


def test_the_last_step_says_is_success_as_sb3_expects():
    env = ManagerEnv(team="night1_colorblind1", seed=100)
    outcomes = set()
    for k in range(12):
        _, info = env.reset(seed=k if k == 0 else None)
        assert "is_success" not in info
        while True:
            _, _, terminated, truncated, info = env.step(k % 2)
            if terminated or truncated:
                break
            assert "is_success" not in info
        assert info["is_success"] is (info["outcome"] == "goal")
        outcomes.add(info["outcome"])
    assert "goal" in outcomes and len(outcomes) > 1, "both kinds of ending were checked"


def test_a_tiny_run_writes_monitor_tensorboard_evaluations_and_checkpoints(tmp_path, capsys):
    out, tb = tmp_path / "m.zip", tmp_path / "tb"
    argv = ["--team", TEAM, "--timesteps", "300", "--out", str(out), "--no-progress"]
    argv += ["--eval-every", "100", "--eval-episodes", "4", "--checkpoint-every", "150"]
    argv += ["--tensorboard-log", str(tb), "--eval-per-task", "1", "--hp", "learning_starts=50"]
    assert train_sb3.main(argv) == 0
    printed = capsys.readouterr().out
    run = tmp_path / "m"  # the default run folder: the model path without .zip

    with (run / "monitor.csv").open(encoding="utf-8") as fh:
        assert fh.readline().startswith("#{")  # Monitor's JSON header line
        rows = list(csv.DictReader(fh))
    assert rows and set(rows[0]) >= {"r", "l", "t", "is_success"}
    assert sum(int(r["l"]) for r in rows) <= 300 and {r["is_success"] for r in rows} <= {
        "True",
        "False",
    }

    with (run / "eval" / "evaluations.csv").open(encoding="utf-8") as fh:
        evals = list(csv.DictReader(fh))
    assert [int(e["timesteps"]) for e in evals] == [100, 200, 300]
    assert all(int(e["episodes"]) == 4 for e in evals) and list(evals[0]) == list(EVAL_COLUMNS)
    npz = np.load(run / "eval" / "evaluations.npz")
    assert list(npz["timesteps"]) == [100, 200, 300] and npz["successes"].shape == (3, 4)
    assert (run / "eval" / "best_model.zip").is_file()

    checkpoints = sorted(p.name for p in (run / "checkpoints").glob("*.zip"))
    assert checkpoints == ["dqn_150_steps.zip", "dqn_300_steps.zip"]
    # a checkpoint is a model like the final one: the SB3 manager loads it with its layout
    assert SB3Manager(run / "checkpoints" / "dqn_150_steps.zip").meta["team"] == TEAM

    (events,) = tb.glob("*/events.out.tfevents.*")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags = set(EventAccumulator(str(events.parent)).Reload().Tags()["scalars"])
    assert {"eval/success_rate", "eval/mean_reward", "rollout/success_rate"} <= tags

    assert out.is_file() and "[95 % Wilson" in printed and "(paired)" in printed


def test_evaluations_play_the_same_validation_episodes_every_time(tmp_path):
    seen: list[tuple[int, str]] = []

    class Seen(gym.Wrapper):
        def reset(self, **kw):
            obs, info = self.env.reset(**kw)
            seen.append((info["seed"], info["task"]))
            return obs, info

    kwargs = {"team": TEAM, "tasks": "left,right"}
    callback = ValidationEval(
        Seen(_eval_env(kwargs, 3, seed=0)), tmp_path, eval_every=20, episodes=3
    )
    model = sb3.DQN("MlpPolicy", ManagerEnv(**kwargs, seed=0), learning_starts=10, seed=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<time> folder in /tmp
    model.learn(60, callback=callback)
    expected = [(s, t) for t, s in validation_episodes(3, ("left", "right"))]
    assert expected == [(1_000_000, "left"), (1_000_000, "right"), (1_000_001, "left")]
    # each evaluation: its three episodes, then the reset after the last (autoreset)
    runs = [seen[i : i + 3] for i in range(0, len(seen), 4)]
    assert len(runs) == 3 and all(r == expected for r in runs)
    assert all(s in VALIDATION_SEEDS for s, _ in seen)


def test_an_eval_row_carries_the_wilson_interval():
    row = eval_row(500, [True, False, True, True], [1.0, -0.2, 1.0, 0.8])
    assert row[:3] == [500, 4, 3] and row[3] == "0.7500"
    assert 0.0 < float(row[4]) < 0.75 < float(row[5]) < 1.0 and row[6] == "0.6500"


@pytest.mark.parametrize(
    ("args", "cause"),
    [
        (["--verbose", "3"], "--verbose"),
        (["--hp", "verbose=1"], "set it with --verbose"),
        (["--hp", "seed=1"], "--seed"),
        (["--hp", "no_such_keyword=1"], "no_such_keyword"),
        (["--hp", "learning_rate=fast"], "learning rate"),
        (["--hp", "novalue"], "key=value"),
        (["--eval-every", "-1"], "--eval-every"),
        (["--eval-episodes", "0"], "--eval-episodes"),
        (["--checkpoint-every", "x"], "--checkpoint-every"),
        (["--timesteps", "0"], "--timesteps"),
        (["--team", "no_such_team"], "no_such_team"),
        (["--tasks", "uturn"], "uturn"),
    ],
)
def test_a_bad_flag_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, cause):
    out = tmp_path / "run" / "m.zip"
    try:
        code = train_sb3.main(["--out", str(out), "--timesteps", "20", "--no-progress", *args])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("train_sb3: ") and cause in lines[0], lines
    assert not (tmp_path / "run").exists()


def test_the_program_itself_says_one_line_without_a_traceback(tmp_path):
    # a value only the algorithm's own checks (asserts, in SB3) refuse, once the model is built
    cmd = [sys.executable, "-m", "experiments.train_sb3", "--out", str(tmp_path / "m.zip")]
    done = subprocess.run(
        [*cmd, "--no-progress", "--hp", "learning_rate=fast"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr and not list(tmp_path.iterdir())


def test_every_flag_has_help_and_shows_its_default():
    text = train_sb3.parser().format_help()
    for flag in ("--verbose", "--tensorboard-log", "--eval-every", "--eval-episodes"):
        assert flag in text
    assert "(default: 5000)" in text and "(default: 30)" in text
    for action in train_sb3.parser()._actions:
        assert action.help, action.option_strings


def test_the_same_seed_trains_the_same_run(tmp_path, monkeypatch):
    """Training episodes, exploration and networks all follow --seed: two runs write the same
    monitor.csv (but for wall-clock times) and the same evaluations; and nothing outside the
    run folder: SB3's default logger left an empty SB3-<time> folder in the temp dir."""
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))

    def run(name: str, seed: int) -> tuple[list[tuple[str, ...]], list[dict[str, str]]]:
        folder = tmp_path / name
        settings = train_sb3.Settings(folder, eval_every=75, eval_episodes=3)
        hp = {"learning_starts": 50, "target_update_interval": 50}
        train_sb3.train("dqn", {"team": TEAM}, 150, folder / "m.zip", seed=seed,
                        hyperparameters=hp, settings=settings)  # fmt: skip
        with (folder / "monitor.csv").open(encoding="utf-8") as fh:
            fh.readline()
            rows = [(r["r"], r["l"], r["is_success"]) for r in csv.DictReader(fh)]
        with (folder / "eval" / "evaluations.csv").open(encoding="utf-8") as fh:
            return rows, list(csv.DictReader(fh))

    first = run("a", 3)
    assert len(first[0]) > 5 and len(first[1]) == 2
    assert run("b", 3) == first
    assert list(temp.glob("SB3-*")) == []  # (torch may put its own caches there)

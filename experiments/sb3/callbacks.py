"""Stable-Baselines3 callbacks of ``experiments.train_sb3``: validation evaluations that play the
same episodes every time, and a progress bar. Imported only when training (SB3 and torch are
the ``sb3`` extra)."""

from __future__ import annotations

import csv
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from experiments.stats import wilson

#: Columns of ``eval/evaluations.csv``: one row per evaluation.
EVAL_COLUMNS: Final = (
    "timesteps",
    "episodes",
    "goals",
    "n_g",
    "n_g_lo95",
    "n_g_hi95",
    "mean_reward",
)


def eval_row(timesteps: int, successes: Sequence[bool], rewards: Sequence[float]) -> list[Any]:
    """One evaluation as a CSV row: n_g with its 95 % Wilson interval, the mean reward R."""
    n, k = len(successes), int(sum(successes))
    lo, hi = wilson(k, n)
    mean = sum(rewards) / len(rewards) if rewards else float("nan")
    return [timesteps, n, k, f"{k / n:.4f}" if n else "", f"{lo:.4f}", f"{hi:.4f}", f"{mean:.4f}"]


class ValidationEval(EvalCallback):
    """SB3's ``EvalCallback`` (greedy, ``eval/success_rate`` and ``eval/mean_reward`` in the
    logs, ``evaluations.npz``, ``best_model.zip``) on an env that cycles through validation
    episodes, reseeded before each evaluation so that every evaluation plays the *same*
    episodes: the points of the curve differ by the model only. Also writes
    ``evaluations.csv`` with n_g and its Wilson interval."""

    def __init__(
        self, eval_env: Any, folder: Path, *, eval_every: int, episodes: int, verbose: int = 0
    ) -> None:
        super().__init__(
            eval_env,
            n_eval_episodes=episodes,
            eval_freq=eval_every,
            log_path=str(folder),
            best_model_save_path=str(folder),
            deterministic=True,
            verbose=verbose,
        )
        self.csv_path = Path(folder) / "evaluations.csv"

    def _init_callback(self) -> None:
        super()._init_callback()
        with self.csv_path.open("w", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(EVAL_COLUMNS)

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.eval_env.seed(0)  # the cycle restarts: the same validation episodes again
        keep_going = super()._on_step()
        if due:
            row = eval_row(
                self.num_timesteps, self._is_success_buffer, self.evaluations_results[-1]
            )
            with self.csv_path.open("a", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow(row)
        return keep_going


class ProgressBar(BaseCallback):
    """A tqdm bar on stderr (SB3's own bar needs ``rich``, not a dependency)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, desc="sb3", unit="decision", file=sys.stderr)

    def _on_step(self) -> bool:
        self.bar.update(1)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()

"""The Intervening MDP as a Gymnasium environment, with the simulator in the same process.

One ``step`` is one delegation: the action (an index into the team's drivers) drives from the
current decision point until the simulator next asks (β = 1). Between points the agent sees
nothing, as in the paper. So the agent's "time" is decision points, not simulator steps.

    env = ManagerEnv(team="night1_colorblind1")
    obs, info = env.reset(seed=0)                 # an episode: seed and task drawn from seed 0
    obs, r, terminated, truncated, info = env.step(1)   # driver 1 ("ai") until the next point

Episodes. Each ``reset`` starts one simulator episode, identified by (episode seed, task):

* ``order="random"`` (default): both drawn from the env's ``np_random``, the episode seed
  uniformly from ``episode_seeds`` (default :data:`experiments.seeds.TRAIN_SEEDS`, disjoint from
  every test, calibration and validation seed; the env refuses reserved seeds unless
  ``allow_reserved_seeds=True``), the task uniformly from ``tasks``. ``reset(seed=s)`` makes the sequence
  of episodes reproducible, as Gymnasium expects.
* ``order="cycle"``: every seed of ``episode_seeds`` with every task, in ``sim-server``'s order
  (``for seed in seeds: for task in tasks``), then again; ``reset(seed=...)`` restarts the
  cycle. This is how a run here replays what a ``sim-server --seeds ... --tasks ...`` run does.
* ``reset(options={"seed": 7, "task": "left"})`` plays that episode (either key alone keeps
  the other from the order above); it does not advance the cycle.

Reward (``reward_mode``): see :data:`gym_env.common.REWARD_MODES`. ``terminated`` is a goal or
a collision, ``truncated`` the simulator's time limit. ``info`` carries the event's cues,
onsets (since the previous point), the driver that was in control, the outcome, the episode
seed and task; the last step adds the episode's reward R, onset counts, decision count and
``is_success`` (Stable-Baselines3's key: ``Monitor`` and ``EvalCallback`` log its rate).

Rendering (:mod:`gym_env.render`): ``render_mode="rgb_array"`` returns the current world as an
HxWx3 uint8 array; ``"human"`` plays each step's simulator steps in a pygame window.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Final, SupportsFloat

import gymnasium as gym
import numpy as np

from experiments.seeds import TRAIN_SEEDS, check_training_seeds
from gym_env import render as rendering
from gym_env.common import (
    RewardTracker,
    action_index,
    action_space,
    episode_flags,
    event_info,
    observation_space,
    reset_seed,
    reward_config,
    terminal_info,
    to_obs,
)
from manager_agent.learning.reward import RewardConfig
from protocol import ASKING_RULES
from sim_server.episodes import TASKS, DecisionPoint, Episode, EpisodeResult, Scenario
from sim_server.episodes.observation import ObservationBuilder
from sim_server.episodes.scenario_config import ScenarioConfig, load_scenario
from sim_server.teams import Team, load_team

ORDERS: Final = ("random", "cycle")
#: How many draws ``reset`` tries when an episode would end at its very start (a layout that
#: collides at step 0: never seen in practice, but Gymnasium's reset cannot return a terminal).
_MAX_REDRAWS: Final = 100


def parse_tasks(tasks: str | Iterable[str], offered: Sequence[str] = TASKS) -> tuple[str, ...]:
    """``"left"``, ``"left,right"`` or a sequence; every name must be a task of the scenario."""
    names = tuple(t.strip() for t in tasks.split(",")) if isinstance(tasks, str) else tuple(tasks)
    names = tuple(t for t in names if t)
    bad = [t for t in names if t not in offered]
    if bad or not names:
        raise ValueError(
            f"tasks must be a non-empty subset of the scenario's {list(offered)}, got {tasks!r}"
        )
    return names


class ManagerEnv(gym.Env[np.ndarray, np.int64]):
    """The manager's decision problem on ``sim_server.episodes``: one step, one delegation."""

    metadata: Mapping[str, Any] = {
        "render_modes": list(rendering.RENDER_MODES),
        "render_fps": rendering.RENDER_FPS,
    }

    def __init__(
        self,
        team: str | Team = "night1_colorblind1",
        tasks: str | Iterable[str] | None = None,
        seed: int | None = None,
        asking_rule: str = "every_step",
        observe_contexts: bool = True,
        reward_mode: str = "terminal",
        episode_seeds: Sequence[int] | None = None,
        order: str = "random",
        scenario: ScenarioConfig | Mapping[str, Any] | str | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        allow_reserved_seeds: bool = False,
    ) -> None:
        """``team``: a built-in team name, a team TOML path, or a Team. ``seed``: used by the
        first ``reset()`` that is given none, so ``gymnasium.make(..., seed=3)`` alone is
        reproducible. ``scenario``: ScenarioConfig fields or a scenario file (defaults: the
        experiments'). ``tasks``: default, every task the scenario's map offers.
        ``episode_seeds`` touching a test, calibration or validation seed raise ValueError
        unless ``allow_reserved_seeds`` (an evaluation env). ``render_mode``: None,
        ``"rgb_array"`` or ``"human"`` (raises here when it cannot work)."""
        self.team = team if isinstance(team, Team) else load_team(team)
        if not isinstance(scenario, ScenarioConfig):
            scenario = load_scenario(scenario)
        self.scenario = Scenario(scenario)
        self.tasks = parse_tasks(
            self.scenario.tasks if tasks is None else tasks, self.scenario.tasks
        )
        if asking_rule not in ASKING_RULES:
            raise ValueError(
                f"asking_rule must be one of {list(ASKING_RULES)}, got {asking_rule!r}"
            )
        if order not in ORDERS:
            raise ValueError(f"order must be one of {list(ORDERS)}, got {order!r}")
        rendering.check_render_mode(render_mode)
        self.asking_rule, self.observe_contexts, self.order = asking_rule, observe_contexts, order
        self.episode_seeds: Sequence[int] = TRAIN_SEEDS if episode_seeds is None else episode_seeds
        if len(self.episode_seeds) == 0:
            raise ValueError("episode_seeds is empty")
        check_training_seeds(self.episode_seeds, allow_reserved_seeds)
        self.allow_reserved_seeds = bool(allow_reserved_seeds)
        self._tracker = RewardTracker(reward_mode, reward_config(reward))
        self.reward_mode = reward_mode
        self.render_mode = render_mode
        self._init_seed = seed
        self._cycle = 0
        self.driver_names: tuple[str, ...] = self.team.driver_names
        layout = ObservationBuilder(self.scenario, self.team, observe_contexts)
        self.obs_names: tuple[str, ...] = layout.names
        self.obs_units: tuple[str, ...] = layout.units
        self.action_space = action_space(self.driver_names)
        self.observation_space = observation_space(len(self.obs_names))
        #: The running episode (researchers may inspect it; stepping it directly breaks the env).
        self.episode: Episode | None = None
        self._point: DecisionPoint | None = None
        #: Human mode: the window, and the simulator step it shows.
        self._window = rendering.Window(f"{self.team.name}") if render_mode == "human" else None
        self._shown_step: int | None = None

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = reset_seed(seed, self._init_seed, self._np_random is not None)
        super().reset(seed=seed)
        if seed is not None:
            self._cycle = 0
        options = dict(options or {})
        unknown = sorted(set(options) - {"seed", "task"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: ['seed', 'task']")
        for _ in range(_MAX_REDRAWS):
            ep_seed, task = self._next_episode(options)
            if task not in self.scenario.tasks:
                raise ValueError(f"unknown task {task!r}; tasks: {list(self.scenario.tasks)}")
            self._shown_step = None
            episode = Episode(
                self.scenario,
                self.team,
                task,
                ep_seed,
                self.asking_rule,
                self.observe_contexts,
                on_step=self._show_step if self._window is not None else None,
            )
            point = episode.next_point()
            if not point.terminal:
                break
            if options:
                raise RuntimeError(
                    f"episode (seed {ep_seed}, {task}) ends at its start ({point.outcome}); "
                    "a Gymnasium reset cannot return it"
                )
        else:  # pragma: no cover - would need a scenario that collides at every start
            raise RuntimeError(f"{_MAX_REDRAWS} episodes in a row ended at their start")
        self.episode, self._point = episode, point
        self._tracker.start(point.onsets)
        if self._window is not None:
            self.render()
        return to_obs(point.obs), self._info(point)

    def step(
        self, action: int | np.integer
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        ep, point = self.episode, self._point
        if ep is None or point is None or point.terminal:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        ep.delegate(action_index(self.action_space, action))
        point = self._point = ep.next_point()
        reward = self._tracker.step(point.onsets, point.outcome)
        terminated, truncated = episode_flags(point.outcome)
        info = self._info(point)
        if point.terminal:
            terminal_info(info, self._tracker, point.outcome or "")
        if self._window is not None:
            self.render()
        return to_obs(point.obs), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the world at the current decision point, HxWx3 uint8. ``human``:
        the window already showed every simulator step as it ran (reset and step call this
        themselves, as is Gymnasium's convention); shows the current one if not, returns None."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called with render_mode=None; pass render_mode='rgb_array' or 'human'"
            )
            return None
        ep = self.episode
        if ep is None:
            raise RuntimeError("call reset() before render()")
        cues = self._point.cues if self._point is not None else ()
        if self._window is None:
            return rendering.frame_array(self.team, ep, cues)
        if self._shown_step != ep.step_count:
            self._show_step(ep, cues)
        return None

    def close(self) -> None:
        """Close the human window, if any (idempotent)."""
        if self._window is not None:
            self._window.close()
        super().close()

    # ------------------------------------------------------------------ extras
    def result(self) -> EpisodeResult:
        """The finished episode's record (as ``sim-server`` writes it to its results file)."""
        if self.episode is None:
            raise RuntimeError("no episode yet")
        return self.episode.result()

    # ------------------------------------------------------------------ internals
    def _show_step(self, ep: Episode, cues: tuple[str, ...]) -> None:
        """Human mode: show this simulator step in the window (the episode's step hook)."""
        assert self._window is not None
        frame = rendering.frame_array(self.team, ep, cues)
        self._window.show([frame], self.metadata["render_fps"])  # an instance may change it
        self._shown_step = ep.step_count

    def _next_episode(self, options: Mapping[str, Any]) -> tuple[int, str]:
        seeds, tasks = self.episode_seeds, self.tasks
        if self.order == "cycle":
            k = self._cycle % (len(seeds) * len(tasks))
            ep_seed, task = int(seeds[k // len(tasks)]), tasks[k % len(tasks)]
            if not options:
                self._cycle += 1
        else:
            rng = self.np_random
            ep_seed = int(seeds[int(rng.integers(len(seeds)))])
            task = tasks[int(rng.integers(len(tasks)))]
        return int(options.get("seed", ep_seed)), str(options.get("task", task))

    def _info(self, point: DecisionPoint) -> dict[str, Any]:
        ep = self.episode
        assert ep is not None
        return event_info(
            seed=ep.seed,
            task=ep.task,
            seq=point.seq,
            step=point.step,
            t=point.t,
            cues=point.cues,
            onsets=point.onsets,
            driver=point.driver,
            outcome=point.outcome,
        )

"""Episodes: the scenario's layout, the episode stepped from one β = 1 point to the next, and
the manager's observation at those points."""

from sim_server.episodes.episode import DecisionPoint, Episode, EpisodeResult, Snapshot
from sim_server.episodes.scenario import TASKS, Scenario
from sim_server.episodes.scenario_config import ScenarioConfig, load_scenario

__all__ = [
    "TASKS",
    "DecisionPoint",
    "Episode",
    "EpisodeResult",
    "Scenario",
    "ScenarioConfig",
    "Snapshot",
    "load_scenario",
]

"""Experience replay for the learning managers."""

from manager_agent.replay.prioritized import PrioritizedReplay, SumTree

__all__ = ["PrioritizedReplay", "SumTree"]

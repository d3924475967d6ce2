"""Managers: who decides which driver drives at a critical point.

A manager implements :class:`Manager`. Built-ins: ``random`` (seeded) and ``always-<driver>``;
``sac`` is the learning manager. Others load by import path (``package.module:Class``) or by
the entry point group ``hybrid_delegation.managers``. See ``manager_agent/examples/my_manager.py``.
"""

from manager_agent.managers.base import Decision, Manager
from manager_agent.managers.builtin import AlwaysManager, RandomManager
from manager_agent.managers.loading import load_manager, register_manager

__all__ = [
    "AlwaysManager",
    "Decision",
    "Manager",
    "RandomManager",
    "load_manager",
    "register_manager",
]

"""Managers: who decides which driver drives at a critical point.

A manager implements :class:`Manager`. Built-ins: ``random`` (seeded), ``event-random`` (each draw a function of the
event) and ``always-<driver>``;
``sac`` is the learning manager. Others load by import path (``package.module:Class``) or by
the entry point group ``hybrid_delegation.managers``. See ``manager_agent/examples/my_manager.py``.
"""

from manager_agent.managers.base import Decision, Manager
from manager_agent.managers.builtin import AlwaysManager, EventRandomManager, RandomManager
from manager_agent.managers.loading import load_manager, register_manager

__all__ = [
    "AlwaysManager",
    "Decision",
    "EventRandomManager",
    "Manager",
    "RandomManager",
    "load_manager",
    "register_manager",
]

"""Drivers: a perception context (what the driver sees) plus a policy (what it does with it).

Policies are registered by name (`@register_policy("name")`), so a researcher adds one in a file
of their own and names it in a team config.
"""

from sim_server.drivers.driver import Driver, Neighbour
from sim_server.drivers.registry import make_policy, policy_names, register_policy
from sim_server.drivers.rule_based import RuleBasedPolicy

__all__ = [
    "Driver",
    "Neighbour",
    "RuleBasedPolicy",
    "make_policy",
    "policy_names",
    "register_policy",
]

"""Example managers written the way a user would write one: each in a file of its own, loaded by
import path (``--manager manager_agent.examples.my_manager:CautiousManager``) or by its entry
point name (``--manager cautious``). Nothing in the agent imports this package."""

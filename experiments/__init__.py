"""Experiments: running simulators and managers together as processes, and summarising results."""

"""Benchmarks: commands, not timed tests. Each measures a ratio against a baseline run in the same process."""

"""Built-in scenario files, loadable by name (``--scenario t_junction``); the examples to copy.

A scenario file is TOML with the keys of ``sim_server.episodes.ScenarioConfig`` (docs/simulator.md,
"Other maps"). ``load_scenario`` takes a name from here or a path to a file of your own.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).parent


def builtin_scenario_files() -> dict[str, Path]:
    return {p.stem: p for p in sorted(_HERE.glob("*.toml"))}

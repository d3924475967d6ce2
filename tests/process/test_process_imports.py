"""``manager_agent`` never imports ``sim_server`` (docs/manager.md), checked two ways:

* at run time: a fresh interpreter imports every module of ``manager_agent`` (and builds the
  managers that load code lazily) and reports ``sys.modules``; this catches an import hidden
  behind a third package, which no source scan sees;
* statically: an AST scan of every source file, which also catches imports in functions that
  the run-time check never calls (``import``, ``from ... import``, ``importlib.import_module``
  and ``__import__`` with a literal name).

The manager written with the ``protocol`` package alone is checked the same way: it must not
pull in ``manager_agent`` or ``sim_server`` at all.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = "sim_server"

_PROBE = r"""
import importlib, json, pkgutil, sys
roots = sys.argv[1].split(",")
imported = []
for root in roots:
    pkg = importlib.import_module(root)
    imported.append(root)
    for info in pkgutil.walk_packages(getattr(pkg, "__path__", []), root + "."):
        importlib.import_module(info.name)
        imported.append(info.name)
extra = sys.argv[2] if len(sys.argv) > 2 else ""
if extra:
    # Code that runs only when a manager is built: the loaders import lazily.
    from manager_agent.managers import load_manager
    for spec in extra.split(","):
        load_manager(spec, seed=0)
print(json.dumps({"imported": imported, "modules": sorted(sys.modules)}))
"""


def _probe(roots: str, build: str = "") -> dict[str, list[str]]:
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, roots, build],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _offenders(modules: list[str], *tops: str) -> list[str]:
    return [m for m in modules if m.split(".")[0] in tops]


def test_importing_all_of_manager_agent_loads_no_sim_server_module():
    report = _probe("manager_agent", "random,always-ai,cautious,sac")
    # The probe really covered the program, its managers and the example.
    for module in (
        "manager_agent.cli",
        "manager_agent.agent",
        "manager_agent.managers.loading",
        "manager_agent.examples.my_manager",
    ):
        assert module in report["imported"]
    assert _offenders(report["modules"], FORBIDDEN) == []


def test_the_protocol_only_manager_imports_neither_manager_agent_nor_sim_server():
    report = _probe("protocol")
    assert "protocol.examples.minimal_manager" in report["imported"]
    assert _offenders(report["modules"], FORBIDDEN, "manager_agent") == []


def _imports_of(source: str, filename: str = "<source>") -> list[tuple[int, str]]:
    """(line, module) of every absolute import in ``source``, static or by literal name."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            value = getattr(node.args[0], "value", None)  # an ast.Constant's
            if name in ("import_module", "__import__") and isinstance(value, str):
                found.append((node.lineno, value))
    return found


def _violations(source: str, filename: str = "<source>") -> list[tuple[int, str]]:
    return [(n, m) for n, m in _imports_of(source, filename) if m.split(".")[0] == FORBIDDEN]


def test_the_scanner_finds_every_form_of_import():
    # Without this the static test below could pass by never finding anything.
    planted = {
        "import sim_server": 1,
        "import os, sim_server.episodes as e": 1,
        "from sim_server.teams import load_team": 1,
        "def f():\n    from sim_server import server": 1,
        "import importlib\nimportlib.import_module('sim_server.cli')": 1,
        "from importlib import import_module\nimport_module('sim_server')": 1,
        "__import__('sim_server.results')": 1,
        "import sim_serverless\nfrom . import sim_server\nimport protocol": 0,
    }
    for source, expected in planted.items():
        assert len(_violations(source)) == expected, source


def test_no_manager_agent_source_file_imports_sim_server():
    files = sorted((ROOT / "manager_agent").rglob("*.py"))
    assert len(files) >= 8 and any(p.name == "my_manager.py" for p in files)
    bad = {
        str(path.relative_to(ROOT)): hits
        for path in files
        if (hits := _violations(path.read_text(encoding="utf-8"), str(path)))
    }
    assert bad == {}

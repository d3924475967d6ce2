"""The repository's promises: the README's two commands, CI calling the README's test command,
and the manager side never importing the simulator (checked statically here; the process tests
check it at run time)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_opens_with_the_two_commands_and_ci_runs_the_test_one():
    head = (ROOT / "README.md").read_text().splitlines()[:6]
    assert any(line.startswith("./dev.sh run") for line in head)
    assert any(line.startswith("./dev.sh test") for line in head)
    assert "./dev.sh test" in (ROOT / ".ci" / "run").read_text()


def test_manager_agent_never_imports_sim_server():
    for path in (ROOT / "manager_agent").rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n == "sim_server" or n.startswith("sim_server.") for n in names), path


def test_protocol_imports_neither_the_simulator_nor_torch():
    for path in (ROOT / "protocol").rglob("*.py"):
        src = path.read_text()
        tree = ast.parse(src, str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = (
                    [a.name for a in node.names]
                    if isinstance(node, ast.Import)
                    else [node.module or ""]
                )
                for m in mods:
                    assert m.split(".")[0] not in {"sim_server", "manager_agent", "torch"}, path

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


SHARED_FIXTURE_TESTS = """
import os
from pathlib import Path

import pytest

LOG = Path(os.environ["XDIST_PROBE_LOG"])


def note(what):
    with LOG.open("a") as f:
        f.write(f"{what} {os.environ.get('PYTEST_XDIST_WORKER', 'serial')}\\n")


@pytest.fixture(scope="module")
def shared():
    note("built")


@pytest.mark.parametrize("k", range(4))
def test_uses_it(shared, k):
    note("shared")


@pytest.mark.parametrize("k", range(4))
def test_alone(k):
    note("alone")
"""


def test_the_readme_test_command_runs_on_every_core_and_builds_a_shared_fixture_once(tmp_path):
    """./dev.sh test's pytest flags, on a tree with this suite's conftest: the tests run on two
    workers, and the four tests of one module fixture on one of them, which builds it once."""
    import re
    import subprocess
    import sys

    flags = re.search(r'pytest (.*) "\$@"', (ROOT / "dev.sh").read_text())
    assert flags, "dev.sh's test command"
    argv = flags.group(1).replace("auto", "2").split()  # two workers on any machine
    (tmp_path / "conftest.py").write_text((ROOT / "tests" / "conftest.py").read_text())
    (tmp_path / "test_probe.py").write_text(SHARED_FIXTURE_TESTS)
    log = tmp_path / "log.txt"
    done = subprocess.run(
        [sys.executable, "-m", "pytest", *argv, "-p", "no:cacheprovider", "-q", str(tmp_path)],
        cwd=tmp_path,
        env={**__import__("os").environ, "XDIST_PROBE_LOG": str(log)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    rows = [line.split() for line in log.read_text().splitlines()]
    workers = {what: [w for kind, w in rows if kind == what] for what in ("built", "shared")}
    assert len(workers["built"]) == 1 and set(workers["shared"]) == set(workers["built"])
    assert {w for _, w in rows} == {"gw0", "gw1"}

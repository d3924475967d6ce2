"""The repository's promises: the README's two commands, CI calling the README's test command,
and the manager side never importing the simulator (checked statically here; the process tests
check it at run time)."""

import ast
import re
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


# --- what the documents name -------------------------------------------------------------------

DOCUMENTS = sorted(
    [ROOT / "README.md", ROOT / "protocol" / "README.md", ROOT / "deploy" / "README.md"]
    + [p for p in (ROOT / "docs").glob("*.md") if not p.name.startswith("results")]
)
PACKAGES = ("sim_server", "manager_agent", "protocol", "gym_env", "experiments", "benchmarks")
#: A file path in backticks: chunks joined by "/", ending in a file type the repository holds.
TICKED_PATH = re.compile(r"`([A-Za-z0-9_.\-]+(?:/[A-Za-z0-9_.\-]+)*\.(?:py|md|toml|json5|sh))\b")


def _named_paths(doc: Path) -> list[str]:
    return TICKED_PATH.findall(doc.read_text(encoding="utf-8"))


def test_every_file_a_document_names_exists():
    """A module renamed or taken out must not live on in the documents. A path is read from the
    repository's root, the document's folder, or a package (``replay/prioritized.py`` in the
    manager's document); a bare file name must exist somewhere in the tree. A path under a
    folder the repository does not have (``my-deploy/router.json5``) is an example to create."""
    tree = {p.name for p in ROOT.rglob("*") if ".venv" not in p.parts}
    stale = []
    for doc in DOCUMENTS:
        bases = [ROOT, doc.parent, *(ROOT / pkg for pkg in PACKAGES)]
        for path in _named_paths(doc):
            if "/" not in path:
                found = path in tree
            elif any((base / path.split("/")[0]).is_dir() for base in bases):
                found = any((base / path).exists() for base in bases)
            else:
                continue
            if not found:
                stale.append(f"{doc.relative_to(ROOT)}: {path}")
    assert stale == []


def _layout() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return text.split("## Layout", 1)[1].split("```")[1]


def test_the_readme_layout_names_every_subpackage():
    """The layout is where a reader looks for a concept's folder: each one is there."""
    layout = _layout()
    missing = [
        f"{pkg}/{d.name}/"
        for pkg in ("sim_server", "manager_agent")
        for d in sorted((ROOT / pkg).iterdir())
        if (d / "__init__.py").exists() and not re.search(rf"^\s+{d.name}/", layout, re.M)
    ]
    assert missing == []


def test_the_protocol_readme_names_every_module_of_the_package():
    """protocol/README.md's "Python API" lists the package's modules: a new one is listed."""
    api = (ROOT / "protocol" / "README.md").read_text(encoding="utf-8").split("## Python API")[1]
    api = api.split("```")[0]
    modules = sorted(p.name for p in (ROOT / "protocol").glob("*.py") if p.name != "__init__.py")
    assert [m for m in modules if f"`{m}`" not in api and f"`protocol/{m}`" not in api] == []


def test_the_readme_names_every_benchmark():
    """The programs table lists what ``hybrid-bench NAME`` runs: each benchmark, no other."""
    from benchmarks.cli import available

    row = next(
        line
        for line in (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
        if line.startswith("| `hybrid-bench NAME` |")
    )
    listed = re.findall(r"`([a-z_]+)`", row.split("|")[3].split(";")[0])
    assert sorted(listed) == sorted(available())


def test_every_module_a_document_runs_exists():
    """``python -m MODULE`` in a document names a module of the tree (or pytest)."""
    stale = []
    for doc in DOCUMENTS:
        for module in re.findall(r"python -m ([A-Za-z_][\w.]*\w)", doc.read_text(encoding="utf-8")):
            path = ROOT / module.replace(".", "/")
            if module != "pytest" and not (
                path.with_suffix(".py").exists() or (path / "__main__.py").exists()
            ):
                stale.append(f"{doc.relative_to(ROOT)}: {module}")
    assert stale == []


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

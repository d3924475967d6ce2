"""What every test directory shares: whether the test body failed, for fixtures that print
their children's logs only then; and, when the suite runs on several pytest-xdist workers, the
groups of tests that share a fixture wider than one test."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

_FAILED = pytest.StashKey[bool]()


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    """Remember whether the test body failed (read back by ``test_failed``)."""
    report = yield
    if report.when == "call":
        item.stash[_FAILED] = report.failed
    return report


@pytest.fixture
def test_failed(request: pytest.FixtureRequest) -> Callable[[], bool]:
    """Call it in a fixture's teardown: True when the test body failed (or never ran)."""
    return lambda: request.node.stash.get(_FAILED, True)


def _shared_fixtures(item: pytest.Item) -> list[str]:
    """The instances of this tree's fixtures wider than one test that ``item`` uses, each named
    by the fixture and the node it lives on (a module fixture has one instance per module)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return []
    module_id = item.nodeid.split("::")[0]
    scope_node = {"session": "", "package": module_id.rsplit("/", 1)[0], "module": module_id}
    out = []
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name)
        if not defs or not defs[-1].baseid:  # pytest's and plugins' own fixtures: no baseid
            continue
        scope = defs[-1].scope
        if scope != "function":
            where = scope_node.get(scope, item.nodeid.rsplit("::", 1)[0])  # else: the class
            out.append(f"{where}::{name}" if where else name)
    return out


@pytest.hookimpl(tryfirst=True)  # before any hook that reads the marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under ``--dist loadgroup`` (``./dev.sh test``), the tests that share a module or session
    fixture of this tree, directly or through a chain of them, get one ``xdist_group``, so that
    one worker runs them all: each such fixture (a trained model, a suite run, a Ray cluster) is
    built once per run, as in a serial run, instead of once on every worker. Other tests go to
    whichever worker is free."""
    if not getattr(config.option, "loadgroup", False):
        return
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    uses = {item.nodeid: _shared_fixtures(item) for item in items}
    for keys in uses.values():
        for key in keys[1:]:
            parent[root(key)] = root(keys[0])
    members: dict[str, int] = {}
    for keys in uses.values():
        if keys:
            members[root(keys[0])] = members.get(root(keys[0]), 0) + 1
    for item in items:
        keys = uses[item.nodeid]
        if keys and members[root(keys[0])] > 1:
            item.add_marker(pytest.mark.xdist_group(root(keys[0])))

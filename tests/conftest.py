"""What every test directory shares: whether the test body failed, for fixtures that print
their children's logs only then."""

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

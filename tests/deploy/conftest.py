"""Fixtures of the deployment tests: a :class:`experiments.topology.Stack` per test (own key
prefix, free port, every child killed at teardown, their stderr printed when the test fails)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from experiments.topology import Stack


class Stacks:
    """Makes stacks for one test and closes them all at teardown."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.made: list[Stack] = []

    def __call__(self, **kwargs: Any) -> Stack:
        stack = Stack(self.tmp / f"stack{len(self.made)}", **kwargs)
        self.made.append(stack)
        return stack

    def close(self, failed: bool) -> None:
        for stack in self.made:
            stack.close()
            if failed:
                print(stack.tails())


@pytest.fixture
def stacks(tmp_path: Path, test_failed: Callable[[], bool]) -> Iterator[Stacks]:
    made = Stacks(tmp_path)
    try:
        yield made
    finally:
        made.close(test_failed())

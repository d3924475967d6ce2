"""What every program of the project shares at its command line: the version, ``-q``/``-v``
through :mod:`logging`, help that shows each flag's default, usage errors in one line, listing
options, and a quiet end when stdout is a pipe closed early (``sim-server describe | head -1``).

It lives in ``protocol`` because that is the one package every program imports (``sim_server``
and ``manager_agent`` must not import each other); it imports nothing beyond the standard
library.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import os
import sys
from collections.abc import Callable, Iterable
from importlib import metadata
from typing import Any, NoReturn

DISTRIBUTION = "hybrid-delegation"
#: The exit status of a program whose stdout reader went away: a shell's 128 + SIGPIPE.
BROKEN_PIPE_EXIT = 141


def version() -> str:
    """The installed distribution's version (one definition for every program's ``--version``)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's examples as written and appends ``(default: ...)`` to every
    option's help, unless the help already says its default or there is none to say (a flag,
    an option that is unset unless given)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            not action.option_strings
            or action.nargs == 0  # a flag (on/off, or counted): nothing to say
            or "default" in text
            or default is None
            or default is False
            or default == []
            or default is argparse.SUPPRESS
        ):
            return text
        return f"{text} (default: %(default)s)"


class ProgramParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line on stderr and exit code 2: the
    project's rule for bad input (no usage block to scroll past, nothing else printed)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {' '.join(message.split())}\n")


def positive(kind: type[int] | type[float]) -> Callable[[str], int | float]:
    """An argparse type: a finite number > 0 of ``kind``."""

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not math.isfinite(value) or value <= 0:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"must be {what} > 0, got {text!r}")
        return value

    return parse


def count(text: str) -> int:
    """An argparse type: an integer >= 0."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return int(text)


def int_list(minimum: int) -> Callable[[str], list[int]]:
    """An argparse type: a comma list of integers >= ``minimum``."""

    def parse(text: str) -> list[int]:
        try:
            values = [int(x) for x in text.split(",")]
        except ValueError:
            values = []
        if not values or min(values) < minimum:
            raise argparse.ArgumentTypeError(
                f"must be a comma list of integers >= {minimum}, got {text!r}"
            )
        return values

    return parse


def add_common_options(parser: argparse.ArgumentParser) -> None:
    """``--version``, ``-q/--quiet`` and ``-v/--verbose`` (both repeatable)."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="more diagnostics on stderr (-v: debug messages of every module)",
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="count",
        default=0,
        help="fewer diagnostics on stderr (-q: warnings and errors only; -qq: errors only)",
    )


def log_level(verbose: int, quiet: int) -> int:
    """INFO by default; each ``-v`` one level down, each ``-q`` one level up."""
    return min(max(logging.INFO - 10 * verbose + 10 * quiet, logging.DEBUG), logging.CRITICAL)


class StderrHandler(logging.StreamHandler):
    """A handler on whatever ``sys.stderr`` is when a message is written (not when the handler
    was made), so that a program's ``main`` called in-process (tests) writes where it is told."""

    @property  # type: ignore[override]
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, _value: Any) -> None:
        pass


def setup_logging(args: argparse.Namespace, handler: logging.Handler | None = None) -> None:
    """Diagnostics go to stderr (or ``handler``) as bare messages, at the level ``-q``/``-v``
    choose; stdout stays for machine-readable output. Messages name their program themselves."""
    handler = handler or StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    logging.basicConfig(
        level=log_level(getattr(args, "verbose", 0), getattr(args, "quiet", 0)),
        handlers=[handler],
        force=True,
    )


class _ListAction(argparse.Action):
    """Print the lines ``lines()`` returns on stdout and exit 0, as ``--version`` does: at once,
    whatever else is on the command line."""

    def __init__(self, lines: Callable[[], Iterable[str]], **kwargs: Any) -> None:
        super().__init__(nargs=0, default=argparse.SUPPRESS, **kwargs)
        self._lines = lines

    def __call__(self, parser: argparse.ArgumentParser, *_args: Any) -> None:
        try:
            text = "".join(f"{line}\n" for line in self._lines())
        except ValueError as exc:  # e.g. an entry point that does not load
            parser.exit(2, f"{parser.prog}: {exc}\n")
        sys.stdout.write(text)
        sys.stdout.flush()  # a reader that went away shows here, inside quiet_broken_pipe
        parser.exit(0)


def add_list_option(
    parser: argparse.ArgumentParser, flag: str, lines: Callable[[], Iterable[str]], help: str
) -> None:
    """A ``--list-...`` flag printing ``lines()`` (one definition of each list, shared)."""
    parser.add_argument(flag, action=_ListAction, lines=lines, help=help)


def quiet_broken_pipe(main: Callable[..., int]) -> Callable[..., int]:
    """Wrap a program's ``main``: when its stdout reader goes away (``| head -1``), end quietly
    with :data:`BROKEN_PIPE_EXIT` instead of a traceback. stdout is pointed at /dev/null first,
    so that the interpreter's final flush cannot fail again."""

    @functools.wraps(main)
    def wrapped(*args: Any, **kwargs: Any) -> int:
        try:
            code = main(*args, **kwargs)
            sys.stdout.flush()
            return code
        except BrokenPipeError:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
            return BROKEN_PIPE_EXIT

    return wrapped

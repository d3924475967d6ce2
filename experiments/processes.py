"""Running one cell of an experiment as real processes: a `sim-server` (and, when managed, a
`manager-agent`) on a private loopback port and key prefix, stopped cleanly afterwards.

The children's output either goes where this process's goes, nowhere (``quiet``), or, line by
line, to a callback (``on_output``), so that a runner with a progress bar prints it beside the
bar (:class:`TqdmLogHandler`) instead of through it.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO

from tqdm import tqdm

from protocol import transport
from protocol.process import PARENT_ENV

#: How many of a child's last output lines are kept for the message when it fails.
TAIL_LINES = 20


class ManagerExited(RuntimeError):
    """The manager process ended before the simulator did: the run cannot go on. ``line`` is
    the manager's last line of output (why, in its own words), when its output was read."""

    def __init__(self, code: int, line: str | None) -> None:
        self.code = code
        self.line = line
        why = f": {line}" if line else ""
        super().__init__(f"the manager process exited with code {code}{why}")


class TqdmLogHandler(logging.Handler):
    """A logging handler that writes above the progress bars (``tqdm.write``), so that a
    message never breaks a bar in the middle of a line."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:
            self.handleError(record)


class _Relay:
    """Reads a child's output (stdout and stderr merged) line by line on a daemon thread and
    hands each line to ``on_line``, keeping the last :data:`TAIL_LINES`. Reading at once means
    a chatty child never blocks on a full pipe. The last line is held back until ``join``
    decides: a child that failed says why in it, and that is said once, by whoever reports
    the failure."""

    def __init__(self, stream: IO[bytes], on_line: Callable[[str], None]) -> None:
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self.muted = False  # read on, relay nothing more (a child being stopped for cause)
        self._held: str | None = None
        self._stream = stream
        self._on_line = on_line
        self._thread = threading.Thread(target=self._run, name="child-output", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        with self._stream:
            for raw in self._stream:
                line = raw.decode("utf-8", "replace").rstrip("\n")
                self.tail.append(line)
                if self._held is not None and not self.muted:
                    self._on_line(self._held)
                self._held = line

    def join(self, relay_last: bool = True, timeout_s: float = 5.0) -> None:
        """Wait until the child's output is read to its end (the child has exited), then relay
        its last line unless told not to."""
        self._thread.join(timeout_s)
        if relay_last and not self.muted and self._held is not None:
            self._on_line(self._held)
        self._held = None

    @property
    def last_line(self) -> str | None:
        return next((line for line in reversed(self.tail) if line.strip()), None)


@contextlib.contextmanager
def _signals_unblocked() -> Iterator[None]:
    """SIGINT and SIGTERM unblocked in this thread while it starts children: a blocked signal
    is inherited across exec, and a host that blocks SIGINT (a Ray worker does) would give
    children that ignore the SIGINT that stops them cleanly (a SAC manager saves on it)."""
    wanted = {signal.SIGINT, signal.SIGTERM}
    before = signal.pthread_sigmask(signal.SIG_UNBLOCK, wanted)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def free_port() -> int:
    """A loopback TCP port for a child to listen on, held from the OS's other choices until
    it binds it (:func:`protocol.transport.free_port`)."""
    port = transport.free_port("127.0.0.1", "tcp")
    if port is None:  # loopback always binds; a machine where it does not cannot run a cell
        raise OSError("cannot bind a TCP port on 127.0.0.1")
    return port


def program(name: str) -> str:
    """A console script of this environment (beside the running interpreter)."""
    return str(Path(sys.executable).with_name(name))


def count_episodes(path: Path) -> int:
    """Finished episodes so far; aborted attempts are re-run, so they are not progress."""
    if not path.is_file():  # absent, or a device (/dev/null): nothing to count
        return 0
    with open(path, encoding="utf-8") as f:
        return sum(
            1
            for line in f
            if line.startswith('{"type":"episode"') and '"outcome":"aborted"' not in line
        )


def stop(proc: subprocess.Popen, sig: int | None, timeout_s: float = 15.0) -> int:
    """Send ``sig`` (if any), wait up to ``timeout_s``, then kill: never wait for ever."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def run_cell(
    *,
    team: str,
    seeds: str,
    tasks: str,
    results: Path,
    manager: str | None = None,
    manager_config: Path | None = None,
    manager_seed: int = 0,
    solo: str | None = None,
    on_progress: Callable[[int], None] | None = None,
    extra_sim_args: Sequence[str] = (),
    quiet: bool = False,
    on_output: Callable[[str], None] | None = None,
    fail_fast: bool = False,
    cwd: Path | None = None,
    stop_event: threading.Event | None = None,
    env: Mapping[str, str] | None = None,
) -> int:
    """Run ``sim-server`` over ``seeds`` x ``tasks`` into ``results`` (appended): solo when
    ``solo`` names a driver, else managed by a ``manager-agent`` started for the purpose.
    Returns the simulator's exit code; the manager is always stopped (SIGINT, then kill).

    ``on_output`` receives every line the children print (instead of this process's stderr).
    ``fail_fast``: a manager that exits before the simulator is done stops the simulator at
    once and raises :class:`ManagerExited`, instead of letting it wait ``--manager-wait`` for
    a manager that will not come back.

    ``cwd``: the children's working directory (relative paths in the arguments and in a
    manager config are relative to it, so that a cell reads the same wherever it runs).
    ``env``: variables added to both children's environment.
    ``stop_event``: set from another thread, it stops the simulator (SIGINT) as a Ctrl-C
    would; the call then returns its exit code (the cell is unfinished).
    Both processes carry fixed ids (``cell-sim``, ``cell-manager``), so that the same cell
    writes the same results header wherever and whenever it runs."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"cell{os.getpid()}p{port}"
    out: int | None = subprocess.DEVNULL if quiet else None
    piped = on_output is not None and not quiet
    if piped:
        out = subprocess.PIPE
    err = subprocess.STDOUT if piped else out
    relays: list[_Relay] = []
    # both programs stop themselves, cleanly, if this process dies (even by SIGKILL)
    child_env = {**os.environ, **(env or {}), PARENT_ENV: str(os.getpid())}
    sim_cmd = [
        program("sim-server"),
        "--team",
        team,
        "--seeds",
        seeds,
        "--tasks",
        tasks,
        "--results",
        str(results),
        "--sim-id",
        "cell-sim",
        *extra_sim_args,  # after: a caller's own --sim-id wins
    ]
    mgr = None
    if solo:
        sim_cmd += ["--solo", solo]
    else:
        mgr_cmd = [
            program("manager-agent"),
            "--manager",
            manager or "random",
            "--seed",
            str(manager_seed),
            "--prefix",
            prefix,
            "--listen",
            endpoint,
            "--manager-id",
            "cell-manager",
        ]
        if manager_config:
            mgr_cmd += ["--manager-config", str(manager_config)]
        with _signals_unblocked():
            mgr = subprocess.Popen(mgr_cmd, stdout=out, stderr=err, env=child_env, cwd=cwd)
        if piped:
            relays.append(_Relay(mgr.stdout, on_output))
        sim_cmd += ["--prefix", prefix, "--connect", endpoint]
    with _signals_unblocked():
        sim = subprocess.Popen(sim_cmd, stdout=out, stderr=err, cwd=cwd, env=child_env)
    if piped:
        relays.append(_Relay(sim.stdout, on_output))
    manager_gone: int | None = None
    try:
        counted = results if cwd is None else Path(cwd) / results
        done = count_episodes(counted)
        while sim.poll() is None:
            time.sleep(0.1 if fail_fast else 0.2)
            if on_progress is not None:
                n = count_episodes(counted)
                on_progress(n - done)
                done = n
            if stop_event is not None and stop_event.is_set():
                sim.send_signal(signal.SIGINT)
                break
            if fail_fast and mgr is not None and sim.poll() is None and mgr.poll() is not None:
                manager_gone = mgr.returncode
                if piped:  # its way out (maybe a traceback, if still importing) is not news
                    relays[-1].muted = True
                sim.send_signal(signal.SIGINT)  # no manager will answer it: stop now
                break
        if on_progress is not None:
            on_progress(count_episodes(counted) - done)
    except KeyboardInterrupt:
        if sim.poll() is None:  # a Ctrl-C at the terminal has reached it too: harmless
            sim.send_signal(signal.SIGINT)
        raise
    finally:
        code = stop(sim, None)  # it ends by itself, or on the SIGINT above
        if mgr is not None:
            stop(mgr, signal.SIGINT)
        for relay in relays:  # every line is relayed before this returns, but a failed
            relay.join(relay_last=manager_gone is None)  # manager's reason: the error says it
    if manager_gone is not None:
        raise ManagerExited(manager_gone, relays[0].last_line if piped else None)
    return code

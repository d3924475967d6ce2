"""What a process that holds a Zenoh session needs to stop cleanly (sim-server, manager-agent,
the experiment runners): an unclosed session hangs the process at exit, so a signal must end
the main loop *and* let the cleanup run to its end."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Final

#: Set by a parent that starts this process for a job (``experiments.processes.run_cell``):
#: its pid. The child stops itself, cleanly, when that parent is gone (even killed -9).
PARENT_ENV: Final = "HYBRID_PARENT_PID"


class _Holds:
    """Acquisitions in progress in the main thread (``hold_stops``), and whether a stop came
    during one."""

    depth = 0
    pending = False


_HOLDS = _Holds()


def hold_stops() -> bool:
    """From here to :func:`release_stops`, a stop that :class:`StopSignals` catches waits.

    For acquiring what must be given back (a Zenoh session, a results file and its header): a
    KeyboardInterrupt raised as the native call returns, before its result is assigned, would
    lose it. Blocking the signals would not do: the kernel then delivers them to another
    thread, and Python still runs the handler in the main thread at once. Returns whether the
    hold applies (only the main thread is interrupted by a signal); give it to
    ``release_stops``, *inside* the ``try`` that frees what was acquired."""
    if threading.current_thread() is not threading.main_thread():
        return False
    _HOLDS.depth += 1
    return True


def release_stops(held: bool) -> None:
    """End a :func:`hold_stops`; a stop that came meanwhile is raised now."""
    if not held:
        return
    _HOLDS.depth -= 1
    if _HOLDS.depth == 0 and _HOLDS.pending:
        _HOLDS.pending = False
        raise KeyboardInterrupt


class StopSignals:
    """Clean shutdown of a process that holds a Zenoh session.

    ``arm()``: SIGINT and SIGTERM raise KeyboardInterrupt in the main thread, once (during
    a :func:`hold_stops`, when it ends). Installed explicitly, so a SIGINT inherited as
    ignored (a background job of a script) still stops the process; one-shot, because a
    terminal and a parent runner often send one each.
    ``disarm()``: from the start of the cleanup on, both are ignored at the OS level (Python
    restores the default SIGINT action while it finalizes, and a late signal would kill the
    exit): an unclosed session hangs the process, so the cleanup must run to its end.
    """

    def __init__(self) -> None:
        self.stopping = False

    def arm(self) -> StopSignals:
        _HOLDS.pending = False

        def on_stop(_signum: int, _frame: object) -> None:
            if not self.stopping:
                self.stopping = True
                if _HOLDS.depth:  # raised by release_stops, once the thing is held
                    _HOLDS.pending = True
                    return
                raise KeyboardInterrupt

        signal.signal(signal.SIGINT, on_stop)
        signal.signal(signal.SIGTERM, on_stop)
        return self

    def disarm(self) -> None:
        self.stopping = True
        _HOLDS.pending = False  # the cleanup has begun: a stop held until now is moot
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def watch_parent(parent: int, on_gone: Callable[[], None], poll_s: float = 0.5) -> None:
    """Call ``on_gone`` from a daemon thread once process ``parent`` is no longer this
    process's parent (it died, even by SIGKILL, and this process was adopted)."""

    def watch() -> None:
        while os.getppid() == parent:
            threading.Event().wait(poll_s)
        on_gone()

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def exit_when_orphaned(parent: int) -> None:
    """A pool worker's initializer: exit at once (no cleanup: a worker holds no session) as
    soon as ``parent``, the process that started the pool, is gone. A pool worker outlives a
    parent killed by a signal (no shutdown runs) and would go on burning a core."""
    watch_parent(parent, lambda: os._exit(1))


def exit_with_parent() -> bool:
    """When ``$HYBRID_PARENT_PID`` names the process that started this one, stop this one
    cleanly (SIGTERM, see :class:`StopSignals`) once that parent has gone, so a job's helper
    never outlives the job. Also when the parent died while this one was starting. A variable
    inherited from further up (the named process alive, but not the parent) is ignored.
    Returns whether it watches."""
    want = os.environ.get(PARENT_ENV, "")
    if not want.isdigit():
        return False
    if os.getppid() != int(want) and pid_alive(int(want)):
        return False  # inherited: not this process's job

    watch_parent(int(want), lambda: os.kill(os.getpid(), signal.SIGTERM))
    return True


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs (one of another user counts; a zombie, dead but not yet
    reaped by its parent, does not: a helper whose job was killed a moment ago must not take
    the job's zombie for a living ancestor and stay)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):  # no /proc (not Linux), or it went meanwhile
        return True
    return state != "Z"

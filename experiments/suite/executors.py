"""Running a suite's plan: a scheduler that starts every cell whose dependencies are done, as
many at once as the executor has cores, and the local executor (this machine).

The scheduler is the same for every executor: it reads from the suite folder whether a cell
is done (when the cells it needs are), starts the ready cells in the plan's order of priority
(SAC and SB3 trainings first, as the longest chains; an in-process reference last, on the
cores then free, up to its pool's size: its episodes do not depend on it), writes each finished cell's
``<cell>.time.json`` and stops the others at the first failure (their cells stay unfinished:
run again to resume). ``experiments.suite.ray_executor`` runs the same cells on a Ray cluster.

Locally a cell that runs programs (a sim-server and a manager-agent, as ever) or a reference
(its own pool of spawned processes) is driven from a thread of this process; the per-task
choice and a learning curve, pure Python, run in a spawned process of their own, so that two
of them never share one interpreter.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from tqdm import tqdm

from experiments.references import default_workers
from experiments.suite.plan import Cell, is_done, time_record
from experiments.suite.records import write_atomically
from experiments.suite.work import CellFailed, execute, prepare
from protocol.process import exit_when_orphaned

IN_PROCESS = ("choice", "curve")  # run Python, not programs: a process of their own locally
PRIORITY = {"sac-train": 0, "sb3-train": 0}  # the rest 1; wide cells 2


class Executor(Protocol):
    """Where cells run. ``slots``: the cores it schedules over."""

    name: str
    slots: int
    streams_progress: bool

    def cores(self, cell: Cell) -> int: ...

    def submit(
        self, cell: Cell, folder: Path, on_progress: Callable[[int], None], cores: int
    ) -> cf.Future[dict[str, Any]]: ...

    def finish(self, cell: Cell, folder: Path, info: dict[str, Any]) -> None: ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


class LocalExecutor:
    """Up to ``workers`` cores of this machine (0: every core)."""

    name = "local"
    streams_progress = True  # its cells report their episodes as they go

    def __init__(self, workers: int = 0) -> None:
        self.slots = workers or default_workers()
        self._stop = threading.Event()
        self._pool: cf.ProcessPoolExecutor | None = None

    def cores(self, cell: Cell) -> int:
        return min(cell.job["processes"] or default_workers(), self.slots) if cell.wide else 1

    def submit(
        self, cell: Cell, folder: Path, on_progress: Callable[[int], None], cores: int
    ) -> cf.Future[dict[str, Any]]:
        if cell.kind in IN_PROCESS:
            if self._pool is None:
                self._pool = cf.ProcessPoolExecutor(
                    self.slots,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=exit_when_orphaned,
                    initargs=(os.getpid(),),
                )
            return self._pool.submit(execute, cell, folder)  # no episodes on the bar
        return _in_thread(execute, cell, folder, on_progress, self._stop, cores)

    def finish(self, cell: Cell, folder: Path, info: dict[str, Any]) -> None:
        """Nothing to bring back: the cell ran in its folder."""

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        if self._pool is not None:  # stopped: no wait for a running curve or choice (its
            # process exits with this one, exit_when_orphaned)
            self._pool.shutdown(wait=not self._stop.is_set(), cancel_futures=True)


def _in_thread(fn: Callable[..., Any], *args: Any) -> cf.Future[Any]:
    """``fn(*args)`` on a daemon thread: an interrupted suite never waits for a reference's
    minutes (its pool exits with this process)."""
    future: cf.Future[Any] = cf.Future()

    def run() -> None:
        try:
            future.set_result(fn(*args))
        except BaseException as exc:  # handed to the scheduler
            future.set_exception(exc)

    threading.Thread(target=run, name="suite-cell", daemon=True).start()
    return future


def ordered(cells: list[Cell]) -> list[Cell]:
    """The plan in order of priority, the plan's own order within each."""
    return sorted(cells, key=lambda c: 2 if c.wide else PRIORITY.get(c.kind, 1))


def run_cells(cells: list[Cell], out: Path, executor: Executor, bar: tqdm) -> None:
    """Run every cell of ``cells`` that ``out`` does not hold yet. Raises :class:`CellFailed`
    (one line) when a cell fails, after stopping the others."""
    lock = threading.Lock()

    def progress(n: int) -> None:
        with lock:
            bar.update(n)

    for team in {c.team for c in cells}:
        (out / "cells" / team).mkdir(parents=True, exist_ok=True)
    pending = ordered(cells)
    done: set[str] = set()
    running: dict[cf.Future[dict[str, Any]], tuple[Cell, int]] = {}
    failure: BaseException | None = None
    try:
        while True:
            free = executor.slots - sum(c for _, c in running.values())
            for cell in list(pending):
                folder = out / "cells" / cell.team
                if failure is not None or not {f"{cell.team}/{n}" for n in cell.needs} <= done:
                    continue
                if is_done(cell, folder):
                    pending.remove(cell)
                    done.add(cell.key)
                    progress(cell.episodes)
                    continue
                # a reference takes the cores that are free, up to its pool's size (its
                # episodes are the same on any number of processes)
                most = min(executor.cores(cell), executor.slots)
                need = max(1, min(most, free)) if cell.wide else most
                if need > free:
                    continue
                pending.remove(cell)
                prepare(cell, folder)
                bar.set_postfix_str(cell.key)
                running[executor.submit(cell, folder, progress, need)] = (cell, need)
                free -= need
            if not running:
                break
            finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for future in finished:
                cell, need = running.pop(future)
                try:
                    _finish(cell, out, executor, future.result(), need)
                except Exception as exc:  # the first failure ends the suite
                    if failure is None:
                        failure = exc if isinstance(exc, CellFailed) else _failed(cell, exc)
                        executor.stop()
                    continue
                done.add(cell.key)
                if not executor.streams_progress:
                    progress(cell.episodes)
    except BaseException:  # Ctrl-C, SIGTERM: stop the running cells, then go
        executor.stop()
        cf.wait(running, timeout=30)
        raise
    finally:
        executor.close()
    if failure is not None:
        raise failure
    if pending:  # nothing runs, nothing can start: a dependency not in the plan
        raise CellFailed(f"cells {[c.key for c in pending]} wait for cells that never ran")


def _failed(cell: Cell, exc: BaseException) -> CellFailed:
    """A cell's failure in one line that names it."""
    why = str(exc).strip().splitlines()
    return CellFailed(f"cell {cell.key} failed: {why[0] if why else type(exc).__name__}")


def _finish(cell: Cell, out: Path, executor: Executor, info: dict[str, Any], cores: int) -> None:
    folder = out / "cells" / cell.team
    executor.finish(cell, folder, info)
    if not is_done(cell, folder):
        raise CellFailed(f"cell {cell.key} failed (its results are incomplete)")
    record = time_record(cell, info, executor.name, cores)
    write_atomically(folder / f"{cell.name}.time.json", [record])

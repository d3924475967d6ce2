"""The suite's cells as tasks on a Ray cluster (``hybrid-suite --ray ADDRESS``; the ray extra).

Each cell is one Ray task: the node that takes it writes the cell's inputs (read here from the
suite folder and sent with the task) into a fresh folder, runs the cell there exactly as a
local run does (``experiments.suite.work.execute``: its sim-server and manager-agent together
on that node, Zenoh on the node's loopback with a free port and key prefix of their own), and
returns the contents of the files the cell writes. The driver writes them into the suite
folder, each file aside then renamed, the one that marks the cell done last: no shared file
system is assumed, and a cell is either whole in the folder or not there, so a suite resumes
on Ray what ran locally and the other way round.

A cell takes one CPU of the cluster; an in-process reference takes as many as its pool may
use on one node (the suite's ``workers``, at most the largest node's CPUs). Ray is imported
here only: the local executor needs none.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from experiments.suite.plan import Cell
from experiments.suite.work import CellFailed, execute

MISSING_RAY = "--ray needs the ray package: pip install 'hybrid-delegation[ray]' (the ray extra)"


class RayExecutor:
    name = "ray"
    streams_progress = False  # a task's episodes reach the bar when it returns

    def __init__(self, address: str) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError(MISSING_RAY) from None
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            try:
                ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ValueError(f"--ray {address}: {str(exc).strip().splitlines()[0]}") from None
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        self.node_cpus = max((int(n["Resources"].get("CPU", 0)) for n in nodes), default=0)
        self.slots = int(ray.cluster_resources().get("CPU", 0))
        if self.slots < 1:
            self.close()
            raise ValueError(f"--ray {address}: the cluster has no CPU to run a cell on")
        self._task = ray.remote(max_retries=0)(remote_cell)
        self._refs: list[Any] = []

    def cores(self, cell: Cell) -> int:
        if not cell.wide:
            return 1
        return min(cell.job["processes"] or self.node_cpus, self.node_cpus)

    def submit(
        self, cell: Cell, folder: Path, on_progress: Any, cores: int
    ) -> cf.Future[dict[str, Any]]:
        ref = self._task.options(num_cpus=cores).remote(cell, pack(folder, cell.inputs), cores)
        self._refs.append(ref)
        out: cf.Future[dict[str, Any]] = cf.Future()

        def done(f: cf.Future[dict[str, Any]]) -> None:
            try:
                out.set_result(f.result())
            except BaseException as exc:  # a task's error in one line that names its cell
                out.set_exception(self._one_line(cell, exc))

        ref.future().add_done_callback(done)
        return out

    def _one_line(self, cell: Cell, exc: BaseException) -> CellFailed:
        cause = getattr(exc, "cause", None) or exc
        if isinstance(cause, CellFailed):
            return CellFailed(str(cause.args[0]) if cause.args else str(cause))
        why = str(cause).strip().splitlines()
        return CellFailed(f"cell {cell.key} failed on Ray: {why[-1] if why else type(cause)}")

    def finish(self, cell: Cell, folder: Path, info: dict[str, Any]) -> None:
        unpack(info.pop("files"), folder, cell.outputs)

    def stop(self) -> None:
        for ref in self._refs:  # a running task gets a KeyboardInterrupt: its sim stops
            self._ray.cancel(ref)

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()


def remote_cell(cell: Cell, inputs: dict[str, bytes], workers: int) -> dict[str, Any]:
    """On the node: the cell in a fresh folder; what it wrote, as file contents."""
    with tempfile.TemporaryDirectory(prefix="hybrid-suite-cell-") as tmp:
        folder = Path(tmp)
        unpack(inputs, folder, ())
        info = execute(cell, folder, workers=workers)
        return {**info, "files": pack(folder, cell.outputs)}


def pack(folder: Path, names: tuple[str, ...]) -> dict[str, bytes]:
    """The files ``names`` name in ``folder`` (a folder: each file in it, and itself as
    ``name/``), by path relative to ``folder``; a missing one is left out."""
    files: dict[str, bytes] = {}
    for name in names:
        path = folder / name
        if path.is_dir():
            files[f"{name}/"] = b""
            for f in sorted(p for p in path.rglob("*") if p.is_file()):
                files[f.relative_to(folder).as_posix()] = f.read_bytes()
        elif path.is_file():
            files[name] = path.read_bytes()
    return files


def unpack(files: dict[str, bytes], folder: Path, order: tuple[str, ...]) -> None:
    """Write ``files`` into ``folder``: each top-level file or folder aside, then renamed
    over the old one, in the order of ``order`` (the cell's marker last), then the rest."""
    tops: dict[str, dict[str, bytes]] = {}
    for rel, data in files.items():
        top = rel.split("/", 1)[0]
        tops.setdefault(top, {})[rel] = data
    names = [n for n in order if n in tops] + [n for n in tops if n not in order]
    for name in names:
        target = folder / name
        part = folder / f"{name}.part"
        if f"{name}/" in tops[name]:  # a folder
            shutil.rmtree(part, ignore_errors=True)
            part.mkdir(parents=True)
            for rel, data in tops[name].items():
                if not rel.endswith("/"):
                    dest = part / rel.split("/", 1)[1]
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
            shutil.rmtree(target, ignore_errors=True)
            os.replace(part, target)
        else:
            part.write_bytes(tops[name][name])
            os.replace(part, target)

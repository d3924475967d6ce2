"""Cells per minute of a suite on a local Ray cluster of 1 and of 2 worker nodes
(docs/benchmarks.md, "The suite on Ray"): a real ``ray.cluster_utils.Cluster`` on this
machine, a head that takes no cell, worker nodes of ``--cpus`` CPUs each; the same suite into a
fresh folder for each size, its results files checked equal between sizes (up to the headers'
provenance). The rate is over the suite's own wall time (its cells, not its report).

    python -m experiments.suite.ray_rate experiments/suites/quick.toml --nodes 1 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from experiments.suite import main as suite_main
from experiments.suite.plan import plan
from experiments.suite.spec import Suite


def rate(suite_file: Path, nodes: int, cpus: int, out: Path) -> dict[str, float]:
    import ray
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    for _ in range(nodes):
        cluster.add_node(num_cpus=cpus)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, log_to_driver=False)
    try:
        code = suite_main([str(suite_file), "--out", str(out), "--ray", cluster.address, "-q"])
    finally:
        ray.shutdown()
        cluster.shutdown()
    if code != 0:
        raise SystemExit(f"ray_rate: the suite failed on {nodes} node(s) (exit {code})")
    cells = len(plan(Suite.load(suite_file)))
    wall = json.loads((out / "results.json").read_text(encoding="utf-8"))["wall_s"]
    return {"nodes": nodes, "cells": cells, "wall_s": wall, "cells_per_min": 60 * cells / wall}


def results_files(out: Path) -> dict[str, list[Any]]:
    """Every results file of the suite folder, its headers without their provenance."""

    def line(text: str) -> Any:
        rec = json.loads(text)
        rec.pop("provenance", None)
        return rec

    return {
        p.relative_to(out).as_posix(): [line(x) for x in p.read_text().splitlines()]
        for p in sorted((out / "cells").rglob("*.jsonl"))
    }


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.suite.ray_rate")
    ap.add_argument("suite", type=Path)
    ap.add_argument("--nodes", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--cpus", type=int, default=1, help="CPUs of each worker node")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="ray-rate-") as tmp:
        for n in args.nodes:
            rows.append(rate(args.suite, n, args.cpus, Path(tmp) / f"n{n}"))
            print(json.dumps(rows[-1]), flush=True)
        first = results_files(Path(tmp) / f"n{args.nodes[0]}")
        for n in args.nodes[1:]:
            same = results_files(Path(tmp) / f"n{n}") == first
            print(f"{n} node(s): the same results files as {args.nodes[0]}: {same}")
    base = rows[0]["cells_per_min"]
    for r in rows:
        print(
            f"{r['nodes']} node(s): {r['cells_per_min']:.2f} cells/min ({r['cells_per_min'] / base:.2f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

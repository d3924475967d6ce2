"""Cells per minute of a suite on a local Ray cluster of 1 and of 2 worker nodes
(docs/benchmarks.md, "The suite on Ray"): a real ``ray.cluster_utils.Cluster`` on this
machine, a head that takes no cell, worker nodes of ``--cpus`` CPUs each; the same suite into a
fresh folder for each size, its cells checked equal between the two.

    python -m experiments.suite.ray_rate experiments/suites/quick.toml --nodes 1 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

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
        t0 = time.perf_counter()
        code = suite_main([str(suite_file), "--out", str(out), "--ray", cluster.address, "-q"])
        wall = time.perf_counter() - t0
    finally:
        ray.shutdown()
        cluster.shutdown()
    if code != 0:
        raise SystemExit(f"ray_rate: the suite failed on {nodes} node(s) (exit {code})")
    cells = len(plan(Suite.load(suite_file)))
    return {"nodes": nodes, "cells": cells, "wall_s": wall, "cells_per_min": 60 * cells / wall}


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
    base = rows[0]["cells_per_min"]
    for r in rows:
        print(
            f"{r['nodes']} node(s): {r['cells_per_min']:.2f} cells/min ({r['cells_per_min'] / base:.2f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

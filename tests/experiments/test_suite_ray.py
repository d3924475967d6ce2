"""The suite on a real Ray cluster on this machine (``ray.cluster_utils.Cluster``: a head that
takes no cell and two worker nodes of one CPU each): the same cells as a local run, brought
back into the suite folder, and a suite resumed across executors either way."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from suite_testlib import cell_files

from experiments.suite import main

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

TEAM = "night1_colorblind1"  # the small suite's one team (tests/experiments/conftest.py)


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 0, "object_store_memory": 100 * 2**20},
    )
    for _ in range(2):
        c.add_node(num_cpus=1, object_store_memory=100 * 2**20)
    c.wait_for_nodes()
    ray.init(address=c.address, log_to_driver=False)
    try:
        yield c.address
    finally:
        ray.shutdown()
        c.shutdown()


@pytest.fixture(scope="module")
def runs(cluster: str, local_runs: dict[str, Path]) -> dict[str, Path]:
    """The small suite (every control case, one team, 3 seeds per task) on Ray, beside its
    local run with two workers."""
    on_ray = local_runs["suite"].parent / "ray"
    assert main([str(local_runs["suite"]), "--out", str(on_ray), "--ray", cluster, "-q"]) == 0
    return {"suite": local_runs["suite"], "local": local_runs["two"], "ray": on_ray}


def test_a_suite_on_ray_gives_the_cells_of_a_local_run(runs: dict[str, Path]) -> None:
    local, on_ray = cell_files(runs["local"]), cell_files(runs["ray"])
    assert sorted(local) == sorted(on_ray)
    assert f"{TEAM}/sac-s0.checkpoints/episode-000012.pt" in local
    assert f"{TEAM}/lookahead.jsonl" in local and f"{TEAM}/task-best.jsonl" in local
    for name in local:
        assert on_ray[name] == local[name], name
    times = sorted((runs["ray"] / "cells" / TEAM).glob("*.time.json"))
    assert {p.name.split(".time")[0] for p in times} >= {"solo-ai", "sac-s0.train", "oracle"}
    assert '"executor": "ray"' in times[0].read_text()


def test_a_suite_resumes_across_executors(runs: dict[str, Path], cluster: str) -> None:
    suite, want = runs["suite"], cell_files(runs["local"])
    for first, then in (("local", ["--ray", cluster]), ("ray", [])):
        out = runs["suite"].parent / f"resumed-{first}"
        shutil.copytree(runs[first], out)
        cells = out / "cells" / TEAM
        for gone in ("random.jsonl", "solo-human.jsonl"):
            (cells / gone).unlink()
        kept = (cells / "solo-ai.jsonl").stat().st_mtime_ns
        assert main([str(suite), "--out", str(out), "-q", *then]) == 0
        assert cell_files(out) == want
        assert (cells / "solo-ai.jsonl").stat().st_mtime_ns == kept  # not run again

"""A CI-sized soak: 300 episodes, two simulators, one random manager, all
through the ACL router; the counts reconcile exactly on both sides and RSS stays flat.
The 10,000-episode run is ``python -m experiments.soak`` (figures in docs/deployment.md)."""

from __future__ import annotations

from experiments.soak import run_soak

#: RSS growth allowed between the end of the warm-up and the end of a short run, per process.
#: A leak of one Zenoh sample or one episode record per decision would be ~ several MiB here.
RSS_SLACK_KIB = 3 * 1024


def test_soak_300_episodes_reconcile_exactly_and_memory_stays_flat(tmp_path) -> None:
    report = run_soak(300, 2, tmp_path, warmup=0.2)
    assert report.ok, report.mismatches
    assert report.counts["episodes (results files)"] == 300
    assert report.counts["replies (manager)"] == report.counts["accepted (sims)"] > 300
    assert set(report.rss_kib) == {"router", "manager", "sim-0", "sim-1"}, report.rss_kib
    growth = report.rss_growth_kib()
    assert all(g < RSS_SLACK_KIB for g in growth.values()), growth

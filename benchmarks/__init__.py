"""Benchmarks: commands, not timed tests. Each measures a ratio against a baseline measured in
the same run (in this process or in processes it starts side by side)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def quantile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0..1) of a benchmark's samples, numpy's linear interpolation: one
    definition for every benchmark's p50 / p99."""
    return float(np.quantile(np.asarray(values, dtype=np.float64), q))

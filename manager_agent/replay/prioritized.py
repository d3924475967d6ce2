"""Prioritized experience replay (Schaul et al. 2016, proportional variant), hand-written.

Why hand-written: the whole thing is a sum tree and a few lines of bookkeeping (about a hundred
lines); the maintained packages that offer it (torchrl, cpprb, ...) are heavy or pin their own
torch, and this one is readable next to the SAC update it feeds.

* A transition i is sampled with probability P(i) = p_i^alpha / sum_k p_k^alpha.
* Its importance weight is w_i = (N * P(i))^-beta / max_j w_j, with beta annealed linearly
  from ``beta0`` to 1 over ``beta_steps`` calls to :meth:`PrioritizedReplay.sample`, so the bias
  that prioritisation introduces vanishes as training converges.
* A new transition enters at the current maximum priority, so it is replayed at least once soon.
* The tree stores p^alpha directly (alpha is fixed per buffer), so sampling is one descent.
"""

from __future__ import annotations

import numpy as np


class SumTree:
    """A complete binary tree over ``capacity`` leaves whose internal nodes hold the sum of their
    children: prefix-sum sampling and updates in O(log n) instead of O(n).

    Every internal node is recomputed as the sum of its two children (never by adding a
    difference), so the tree is a function of its leaves alone: no rounding drift over a long
    run, and updating a batch of leaves at once (:meth:`set_many`, one numpy step per level)
    gives exactly the tree that setting them one by one would. A SAC update sets and finds a
    whole batch, so the batch forms are its hot path; the scalar ones define them."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.capacity = int(capacity)
        size, depth = 1, 0
        while size < self.capacity:
            size *= 2
            depth += 1
        self._leaves = size  # leaf j lives at node size + j; node 1 is the root
        self._depth = depth
        self.nodes = np.zeros(2 * size, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.nodes[1])

    def get(self, index: int) -> float:
        return float(self.nodes[self._leaves + index])

    def set(self, index: int, value: float) -> None:
        if not 0 <= index < self.capacity:
            raise IndexError(index)
        if value < 0 or not np.isfinite(value):
            raise ValueError(f"priority must be finite and >= 0, got {value}")
        nodes = self.nodes
        node = self._leaves + index
        nodes[node] = value
        node //= 2
        while node >= 1:
            nodes[node] = nodes[2 * node] + nodes[2 * node + 1]
            node //= 2

    def set_many(self, indices: np.ndarray, values: np.ndarray) -> None:
        """:meth:`set` for each (index, value) in turn (a repeated index keeps its last value),
        one level of the tree at a time."""
        indices = np.asarray(indices, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64)
        if indices.size == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            raise IndexError(indices[(indices < 0) | (indices >= self.capacity)][0])
        if (values < 0).any() or not np.isfinite(values).all():
            bad = values[(values < 0) | ~np.isfinite(values)][0]
            raise ValueError(f"priority must be finite and >= 0, got {bad}")
        # a repeated index keeps its last value (numpy leaves the order of repeated
        # assignments undefined, so keep only each index's last occurrence)
        last = len(indices) - 1 - np.unique(indices[::-1], return_index=True)[1]
        indices, values = indices[last], values[last]
        nodes = self.nodes
        nodes[self._leaves + indices] = values
        # level by level up to the root; a parent shared by several leaves is written several
        # times with the same sum of its (already final) children, so no de-duplication
        node = (self._leaves + indices) // 2
        for _ in range(self._depth):
            nodes[node] = nodes[2 * node] + nodes[2 * node + 1]
            node //= 2

    def find(self, mass: float) -> int:
        """The leaf whose cumulative interval [prefix, prefix + value) contains ``mass``."""
        node = 1
        while node < self._leaves:
            left = 2 * node
            if mass < self.nodes[left]:
                node = left
            else:
                mass -= self.nodes[left]
                node = left + 1
        return min(node - self._leaves, self.capacity - 1)

    def find_many(self, masses: np.ndarray) -> np.ndarray:
        """:meth:`find` of each mass (the same arithmetic, element by element)."""
        nodes = self.nodes
        mass = np.array(masses, dtype=np.float64)
        node = np.ones(mass.shape, dtype=np.int64)
        for _ in range(self._depth):
            left = 2 * node
            value = nodes[left]
            right = mass >= value
            mass = np.where(right, mass - value, mass)
            node = left + right
        return np.minimum(node - self._leaves, self.capacity - 1)


class PrioritizedReplay:
    """A ring buffer of (obs, action, reward, next_obs, done) with proportional priorities."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        *,
        alpha: float = 0.6,
        beta0: float = 0.4,
        beta_steps: int = 10_000,
        eps: float = 1e-3,
        seed: int = 0,
    ) -> None:
        self.capacity, self.alpha, self.beta0 = int(capacity), float(alpha), float(beta0)
        self.beta_steps, self.eps = max(1, int(beta_steps)), float(eps)
        self.tree = SumTree(self.capacity)
        self.obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros(self.capacity, dtype=np.int64)
        self.rewards = np.zeros(self.capacity, dtype=np.float32)
        self.dones = np.zeros(self.capacity, dtype=np.float32)
        self.size = 0
        self.cursor = 0
        self.samples = 0  # calls to sample(), which drive the beta schedule
        self.max_priority = 1.0  # raw priority (before ^alpha)
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    @property
    def beta(self) -> float:
        frac = min(1.0, self.samples / self.beta_steps)
        return self.beta0 + frac * (1.0 - self.beta0)

    def add(self, obs, action: int, reward: float, next_obs, done: bool) -> int:
        i = self.cursor
        self.obs[i], self.next_obs[i] = obs, next_obs
        self.actions[i], self.rewards[i], self.dones[i] = action, reward, float(done)
        self.tree.set(i, self.max_priority**self.alpha)
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """Stratified proportional sampling: one draw in each of ``batch_size`` equal slices of
        the total mass (lower variance than independent draws), plus the importance weights."""
        if self.size == 0:
            raise ValueError("the replay buffer is empty")
        total = self.tree.total
        bounds = np.linspace(0.0, total, batch_size + 1)
        masses = self.rng.uniform(bounds[:-1], bounds[1:])
        idx = np.minimum(self.tree.find_many(masses), self.size - 1)
        probs = self.tree.nodes[self.tree._leaves + idx] / total
        beta = self.beta
        weights = (self.size * probs) ** (-beta)
        weights /= weights.max()
        self.samples += 1
        return {
            "idx": idx,
            "obs": self.obs[idx],
            "actions": self.actions[idx],
            "rewards": self.rewards[idx],
            "next_obs": self.next_obs[idx],
            "dones": self.dones[idx],
            "weights": weights.astype(np.float32),
        }

    def update_priorities(self, idx: np.ndarray, td_errors: np.ndarray) -> None:
        """New raw priority |delta| + eps for each sampled transition (eps keeps every one
        reachable)."""
        prios = np.abs(np.asarray(td_errors, dtype=np.float64)) + self.eps
        if np.shape(idx) != prios.shape:
            raise ValueError(f"{np.size(idx)} indices for {prios.size} TD errors")
        self.tree.set_many(idx, prios**self.alpha)
        self.max_priority = max(self.max_priority, float(prios.max()))

    def config(self) -> dict[str, float | int]:
        """What a checkpoint records of the replay: its settings and schedule position."""
        return {
            "capacity": self.capacity,
            "alpha": self.alpha,
            "beta0": self.beta0,
            "beta_steps": self.beta_steps,
            "eps": self.eps,
            "samples": self.samples,
            "max_priority": self.max_priority,
        }

"""The same environment, but played from the manager's side against a running ``sim-server``.

The simulator runs in its own process (``sim-server`` in managed mode) and chooses the
episodes (its ``--team``, ``--seeds``, ``--tasks``); this env is its manager over Zenoh. It
imports only ``protocol`` and ``manager_agent`` (never ``sim_server``), so it works where the
simulator's code is not installed: the spaces come from the simulator's hello.

Lifecycle, and why it is shaped so:

1. ``RemoteManagerEnv(sim_id=..., connect=[...])`` opens a Zenoh session and *queries* the
   simulator's hello (retrying for ``hello_timeout_s``) to build the spaces, which Gymnasium
   needs before any reset. It does not announce itself as a manager yet, so the simulator,
   which starts its run when a manager appears, does not begin an episode nobody listens to.
2. The first ``reset()`` declares the manager: a :class:`protocol.ManagerLink` in pull mode
   on that session (its liveliness token tells the simulator to start; the link validates the
   events and fetches the hello as for any manager). ``reset`` then waits for the start event
   (seq 0) of the next episode and returns its observation.
3. ``step(action)`` replies to the pending event through the link and blocks until the next
   event of the episode arrives (the next decision point, or the terminal event).
4. ``close()`` withdraws the manager and closes the session (always call it, or use ``with``:
   an open Zenoh session keeps the process alive at exit; a ``weakref.finalize`` hook, run
   at exit too, is the backstop).

Timing. The simulator waits ``reply_timeout_s`` (its ``--reply-timeout``, in the hello) for each
delegation. Between a reset/step returning and the next ``step`` call the simulator is waiting,
so an agent that pauses longer (PPO's update phase, DQN's gradient steps, a debugger) makes the
simulator abort that attempt: the next ``step`` then returns ``truncated=True`` with
``info["outcome"] == "aborted"`` (reward 0: never learn from it) and the simulator runs the same
seed again from its start at the next ``reset``. Run the simulator with a generous
``--reply-timeout`` when training through this env. A ``reset()`` in the middle of an episode
abandons it the same way (the env does not answer; the simulator aborts and reruns the seed),
and so does an event of an episode the env joined midway.

``reset(seed=...)`` seeds ``np_random`` only: the simulator, not the env, decides the episode
seed and task, which ``info`` reports. When the simulator has finished its run and left,
``reset`` raises :class:`SimulatorUnavailable`.
"""

from __future__ import annotations

import contextlib
import time
import uuid
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import zenoh

from gym_env.common import (
    RewardTracker,
    action_index,
    action_space,
    episode_flags,
    event_info,
    observation_space,
    reset_seed,
    reward_config,
    terminal_info,
    to_obs,
)
from manager_agent.learning.reward import RewardConfig
from protocol import (
    Hello,
    Intervention,
    KeySpace,
    ManagerLink,
    TransportConfig,
    open_session,
    query_hellos,
)
from protocol.auth import Signer
from protocol.keys import check_id

#: Seconds between the env's checks of the simulator's liveliness while it waits.
_POLL_S = 0.05


class SimulatorUnavailable(RuntimeError):
    """No simulator to play against: none answered the hello query, or it left (its run ended,
    it crashed) and no start event came."""


def fetch_hello(
    session: zenoh.Session,
    keys: KeySpace,
    sim_id: str | None,
    timeout_s: float,
    signer: Signer | None = None,
) -> Hello:
    """The hello of ``sim_id`` (or of the only simulator under the prefix), retried until
    ``timeout_s``: the simulator may start after the env."""
    deadline = time.monotonic() + timeout_s
    while True:
        found, _bad = query_hellos(session, keys, sim_id, timeout_s=1.0, signer=signer)
        if len(found) == 1:
            return next(iter(found.values()))
        if len(found) > 1:
            raise ValueError(
                f"several simulators under prefix {keys.prefix!r}: {sorted(found)}; pass sim_id"
            )
        if time.monotonic() >= deadline:
            what = f"simulator {sim_id!r}" if sim_id else "any simulator"
            raise SimulatorUnavailable(
                f"no hello from {what} under prefix {keys.prefix!r} within {timeout_s:g} s"
            )
        time.sleep(0.1)


def no_rendering(render_mode: str | None) -> None:
    """The remote env cannot draw: the events carry the manager's observation vector (scaled
    features, a few nearby cars), not the world's geometry, so a frame drawn from them would
    be a guess. Refused before any Zenoh session opens."""
    if render_mode is not None:
        raise ValueError(
            f"render_mode={render_mode!r}: the remote env has no world to draw (its events "
            "carry only the manager's observation); render in-process with "
            "HybridDelegation-v0 on the same team and seeds, or replay the simulator's "
            "results file with 'sim-server render'"
        )


def _close_quietly(links: list[ManagerLink], session: zenoh.Session) -> None:
    """Withdraw the manager (its link), then close the session."""
    for link in links:
        with contextlib.suppress(Exception):
            link.close()
    links.clear()
    with contextlib.suppress(Exception):
        session.close()


class RemoteManagerEnv(gym.Env[np.ndarray, np.int64]):
    """The manager's decision problem against a ``sim-server`` process: one step, one delegation.

    Same spaces, rewards and info keys as :class:`gym_env.inprocess.ManagerEnv`.
    """

    metadata: Mapping[str, Any] = {"render_modes": []}

    def __init__(
        self,
        sim_id: str | None = None,
        prefix: str = "hdt",
        connect: Sequence[str] = (),
        listen: Sequence[str] = (),
        transport: TransportConfig | None = None,
        manager_id: str | None = None,
        reward_mode: str = "terminal",
        reward: RewardConfig | Mapping[str, Any] | None = None,
        hello_timeout_s: float = 10.0,
        event_timeout_s: float = 30.0,
        gone_timeout_s: float = 2.0,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        """``sim_id``: the simulator to serve (None: the only one under ``prefix``).
        ``connect``/``listen``: Zenoh endpoints, or a full ``transport``. ``event_timeout_s``:
        how long reset/step wait for an event; ``gone_timeout_s``: how long a simulator may
        be absent (liveliness) before reset or step gives up on it. ``render_mode`` must be
        None: see :func:`no_rendering`."""
        no_rendering(render_mode)
        self.render_mode = None
        self.keys = KeySpace(prefix)
        self.transport = transport or TransportConfig(listen=tuple(listen), connect=tuple(connect))
        self.manager_id = check_id(manager_id or f"gym-{uuid.uuid4().hex[:8]}", "manager_id")
        self.event_timeout_s, self.gone_timeout_s = event_timeout_s, gone_timeout_s
        self._tracker = RewardTracker(reward_mode, reward_config(reward))
        self.reward_mode = reward_mode
        self._init_seed = seed
        self._links: list[ManagerLink] = []  # the link, once declared
        self._signer = self.transport.signer()  # the fabric's secret, if it has one
        self._session = open_session(self.transport)
        # Closes the session at close(), at garbage collection, or at interpreter exit.
        self._finalizer = weakref.finalize(self, _close_quietly, self._links, self._session)
        try:
            self.hello = fetch_hello(
                self._session, self.keys, sim_id, hello_timeout_s, self._signer
            )
            at_once = self.hello.episodes_at_once
            if at_once > 1:  # a Gymnasium env steps one episode at a time
                raise ValueError(
                    f"simulator {self.hello.sim_id!r} runs {at_once} episodes at once "
                    f"(sim-server --concurrent {at_once}); the remote env plays one at a time: "
                    "start the simulator without --concurrent"
                )
        except BaseException:
            self._finalizer()
            raise
        self.sim_id = self.hello.sim_id
        self.driver_names: tuple[str, ...] = self.hello.drivers
        self.obs_names: tuple[str, ...] = self.hello.obs_names
        self.obs_units: tuple[str, ...] = self.hello.obs_units
        self.action_space = action_space(self.driver_names)
        self.observation_space = observation_space(len(self.obs_names))
        self._link: ManagerLink | None = None
        self._pending: Intervention | None = None  # the event awaiting this env's action
        self._held: deque[Intervention] = deque()  # events read ahead, for the next reset
        #: Episodes that ended without an outcome (aborted by the simulator, abandoned, lost).
        self.episodes_aborted = 0

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = reset_seed(seed, self._init_seed, self._np_random is not None)
        super().reset(seed=seed)
        if options:
            raise ValueError(
                "the remote env cannot choose episodes: the simulator's --seeds/--tasks do"
            )
        self._declare()
        if self._pending is not None:  # abandoned: the simulator aborts it and reruns the seed
            self.episodes_aborted += 1
            self._pending = None
        deadline = time.monotonic() + self.event_timeout_s
        watch = _Absence(self, self.gone_timeout_s)
        while True:
            event = self._next_event(_POLL_S)
            if event is None:
                if watch.gone():
                    raise SimulatorUnavailable(
                        f"simulator {self.sim_id!r} is gone (its run ended, or it died)"
                    )
                if time.monotonic() >= deadline:
                    raise SimulatorUnavailable(
                        f"no episode started by {self.sim_id!r} within {self.event_timeout_s:g} s"
                    )
                continue
            # Only a start event that nothing queued behind it has overtaken: a start whose
            # abort is already here (it timed out while this env was busy) is stale.
            if event.terminal or event.seq != 0 or self._overtaken(event):
                continue
            self._pending = event
            self._tracker.start(event.onsets)
            return to_obs(event.obs), self._info(event)

    def step(
        self, action: int | np.integer
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        pending = self._pending
        if pending is None:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        self._send(pending, self.driver_names[action_index(self.action_space, action)])
        deadline = time.monotonic() + self.event_timeout_s
        watch = _Absence(self, self.gone_timeout_s)
        while True:
            event = self._next_event(_POLL_S)
            if event is None:
                if watch.gone() or time.monotonic() >= deadline:
                    return self._aborted(pending, "the simulator is gone or silent")
                continue
            if event.episode != pending.episode:
                self._held.appendleft(event)  # our episode ended unseen; keep this for reset
                return self._aborted(pending, "the simulator moved on to another episode")
            if event.seq > pending.seq:
                break
        if event.terminal and event.outcome == "aborted":
            return self._aborted(event, "aborted by the simulator (no delegation in time?)")
        reward = self._tracker.step(event.onsets, event.outcome)
        terminated, truncated = episode_flags(event.outcome)
        info = self._info(event)
        if event.terminal:
            self._pending = None
            terminal_info(info, self._tracker, event.outcome or "")
        else:
            self._pending = event
        return to_obs(event.obs), reward, terminated, truncated, info

    def close(self) -> None:
        """Withdraw the manager and close the session (idempotent)."""
        self._pending = None
        self._link = None
        self._finalizer()

    # ------------------------------------------------------------------ internals
    def _declare(self) -> None:
        """Become a manager: the link's liveliness token starts the simulator's run."""
        if not self._finalizer.alive:
            raise RuntimeError("the env is closed")
        if self._link is None:
            self._link = ManagerLink(
                self._session, self.keys, self.manager_id, None, self.sim_id, signer=self._signer
            )
            self._links.append(self._link)

    def _send(self, event: Intervention, driver: str) -> None:
        assert self._link is not None
        self._link.reply(event, driver)

    def sim_alive(self) -> bool:
        """Whether the simulator's liveliness token is present now."""
        return self._link is not None and self.sim_id in self._link.sims_alive()

    def _next_event(self, timeout_s: float) -> Intervention | None:
        if self._held:
            return self._held.popleft()
        assert self._link is not None
        got = self._link.recv(timeout_s)
        return None if got is None else got.event

    def _overtaken(self, start: Intervention) -> bool:
        """Whether an event already received ends ``start``'s episode (its abort)."""
        assert self._link is not None
        self._held.extend(got.event for got in self._link.recv_all(0.0))
        return any(e.episode == start.episode and e.terminal for e in self._held)

    def _aborted(
        self, event: Intervention, why: str
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """End the episode as truncated: the simulator aborted it or it was lost."""
        self._pending = None
        self.episodes_aborted += 1
        self._tracker.step({}, "aborted")
        info = self._info(event)
        info["outcome"] = "aborted"
        info["abort_reason"] = why
        terminal_info(info, self._tracker, "aborted")
        return to_obs(event.obs), 0.0, False, True, info

    def _info(self, event: Intervention) -> dict[str, Any]:
        return event_info(
            seed=event.seed,
            task=event.task,
            seq=event.seq,
            step=event.step,
            t=event.t,
            cues=event.cues,
            onsets=event.onsets,
            driver=event.driver,
            outcome=event.outcome,
        )


class _Absence:
    """How long the simulator has been absent while the env waits for it."""

    def __init__(self, env: RemoteManagerEnv, limit_s: float) -> None:
        self.env, self.limit_s = env, limit_s
        self.since: float | None = None

    def gone(self) -> bool:
        if self.env.sim_alive():
            self.since = None
            return False
        now = time.monotonic()
        self.since = self.since or now
        return now - self.since >= self.limit_s

"""The SAC manager: discrete SAC with prioritized replay behind the Manager interface.

Schedule (``sac_schedule``; one manager per team, all tasks): solo episodes per driver, random
ones, then learning: the driver sampled from pi(.|s), and after each episode
``updates_per_episode`` gradient steps on batches from the prioritized replay, then a soft
target update.

Every finished episode, of every phase, goes into the replay. ``greedy=True`` is evaluation: the
argmax of pi, no schedule, no learning. ``first_choice=True`` (with ``greedy``) keeps the
policy's first decision of each episode for the whole episode: the same trained policy with
its switching removed, so that what a manager gains by delegating *within* the episode can be
told apart from what its choice at the start gives (the suite's ``sac-first`` control).

Credit of the episodic reward R, ``SACConfig.credit``: ``"every"`` (default, Monte Carlo on R)
or ``"last"`` (bootstrapped), defined in ``manager_agent.learning.credit``.

Episodes are keyed by (sim_id, episode), so several simulators can feed one manager; that makes
training order-dependent (not bit-reproducible); a single simulator is reproducible from
``seed``. The manager never imports the simulator: it reads only hellos and events.

Checkpoints (``SACCheckpoints``, files by ``manager_agent.learning.checkpoints``), every ``checkpoint_every`` episodes in
``checkpoint_dir``: ``latest.pt`` (all a resumed run needs to continue exactly) and a policy
snapshot ``episode-NNNNNN.pt``. With ``checkpoint``, SAC settings must be the checkpoint's (a
saved net cannot change; a silently other run is worse); the others apply.
"""

from __future__ import annotations

import random
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from manager_agent.features import Features, features_for
from manager_agent.learning import checkpoints as ckpt
from manager_agent.learning.credit import transitions
from manager_agent.learning.logs import TrainingLog, episode_row
from manager_agent.managers.base import Decision, Manager
from manager_agent.policies.sac import (
    SACConfig,
    SACNets,
    given_settings,
    resume_config,
    soft_update,
    update,
)
from manager_agent.policies.sac_checkpoints import READS_FORMATS, SACCheckpoints
from manager_agent.policies.sac_schedule import (
    UNCOUNTED,
    Trace,
    episode_rng,
    imposed_action,
    phase_at,
)
from manager_agent.replay.prioritized import PrioritizedReplay
from protocol import Hello, Intervention


class SACManager(SACCheckpoints, Manager):
    name = "sac"

    def __init__(
        self,
        seed: int | None = None,
        config: str | Path | Mapping[str, Any] | SACConfig | None = None,
        greedy: bool = False,
        first_choice: bool = False,
        checkpoint: str | Path | None = None,
        save_path: str | Path | None = None,
        log_path: str | Path | None = None,
        csv_path: str | Path | None = None,
        tensorboard_dir: str | Path | None = None,
        checkpoint_every: int = 0,
        checkpoint_dir: str | Path | None = None,
        sac: Mapping[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        """``config``: a SACConfig, a mapping or a TOML path; ``overrides`` (and the ``[sac]``
        table of ``--manager-config``, as ``sac``): SACConfig fields. ``checkpoint``: a file or
        a checkpoint folder (its latest.pt) to continue; ``save_path``: where close() saves;
        the logs: JSONL, CSV, a TensorBoard folder. ``seed`` (default 0); a resumed training
        run continues the checkpoint's random streams: another seed is an error there."""
        torch.set_num_threads(1)  # decide() latency: one thread beats a pool for tiny nets
        for name, flag in (("greedy", greedy), ("first_choice", first_choice)):
            if not isinstance(flag, bool):
                raise ValueError(f"{name} must be true or false, got {flag!r}")
        if first_choice and not greedy:
            raise ValueError("first_choice needs greedy")
        if save_path and Path(save_path).is_dir():  # found now, not when close() saves
            raise ValueError(f"save_path {str(save_path)!r} is a directory: name a file")
        ckpt.check_periodic(checkpoint_every, checkpoint_dir)
        if checkpoint_dir:
            ckpt.ready_folder(checkpoint_dir)
        self.first_choice, self.greedy = first_choice, greedy
        self.checkpoint_every = checkpoint_every
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir else None
        self.save_path = Path(save_path) if save_path else None
        given = given_settings(config, sac, overrides)
        self.nets: SACNets | None = None
        self.features: Features | None = None  # the network's input, from the first hello
        self.obs_dim = 0  # the obs' length (the network's input may add features to it)
        self.replay: PrioritizedReplay | None = None
        self.drivers: tuple[str, ...] = ()
        self.built: dict[str, Any] = {}  # the hello the nets fit (ckpt.BUILT_FOR's fields)
        self._fits: set[tuple] = set()  # hellos (and greedy) check_hello accepted
        self.episodes_done = 0
        self.updates = 0
        self._open: dict[tuple[str, int], Trace] = {}
        self._t0 = time.perf_counter()
        resume_after = None
        if checkpoint is None:
            self.cfg = given if isinstance(given, SACConfig) else SACConfig.from_dict(given)
            self.seed = 0 if seed is None else int(seed)
            self._rng = random.Random(self.seed)
            torch.manual_seed(self.seed)
        else:
            path = ckpt.resolve(checkpoint)
            st = ckpt.read_checkpoint(path, READS_FORMATS)
            self.cfg = resume_config(path, SACConfig.from_dict(st["config"]), given)
            if not greedy and seed is not None and int(seed) != st["seed"]:
                raise ValueError(
                    f"checkpoint {path} continues the random streams of seed {st['seed']}; "
                    f"seed {seed} would not be used: give seed {st['seed']} or none"
                )
            self.seed = int(st["seed"])
            self._rng = random.Random(self.seed)
            self._restore(path, st)
            resume_after = None if greedy else self.episodes_done
        self._log = TrainingLog(log_path, csv_path, tensorboard_dir, resume_after)
        if self.checkpoint_dir is not None and resume_after is not None:
            ckpt.clear_stale(self.checkpoint_dir)
            if resume_after % self.checkpoint_every == 0:
                self._snapshot()

    # ------------------------------------------------------------------ set-up
    def _build(self, obs_dim: int, drivers: tuple[str, ...], input_dim: int | None = None) -> None:
        """Nets and replay for ``obs_dim`` observations (``input_dim`` inputs, by default the
        same: no features); all or nothing: no half-built manager answers as if it learned."""
        input_dim = obs_dim if input_dim is None else input_dim
        nets = SACNets(input_dim, len(drivers), self.cfg)
        replay = PrioritizedReplay(
            self.cfg.buffer_size,
            input_dim,
            alpha=self.cfg.per_alpha,
            beta0=self.cfg.per_beta0,
            beta_steps=self.cfg.per_beta_steps,
            eps=self.cfg.per_eps,
            seed=self.seed,
        )
        self.drivers, self.obs_dim, self.nets, self.replay = tuple(drivers), obs_dim, nets, replay

    def _ensure(self, hello: Hello) -> None:
        if self.nets is None:
            self._log.check_drivers(list(hello.drivers))  # before any episode counts
            feats = self._features_for(hello)
            self._build(feats.obs_dim, hello.drivers, feats.input_dim)
        elif (
            fit := (hello.drivers, hello.obs_names, hello.obs_units, hello.asking_rule, self.greedy)
        ) not in self._fits:
            ckpt.check_hello(hello, self.drivers, self.obs_dim, self.built, not self.greedy)
            self._fits.add(fit)  # checked once per layout, not at every episode's start
        if self.features is None:  # a restored manager: its net's input must be these
            self._features_for(hello, self.nets.input_dim)
        if not self.built:  # the first hello taken (an older checkpoint kept none)
            self.built = ckpt.built_for(hello)

    def _features_for(self, hello: Hello, input_dim: int | None = None) -> Features:
        """The network's input for this hello's layout (``SACConfig.features``)."""
        self.features = features_for(self.cfg.features, hello, input_dim)
        return self.features

    def _input(self, obs: Sequence[float]) -> tuple[float, ...]:
        assert self.features is not None
        return self.features(obs)

    def _position(self) -> int:
        """The schedule position of the next episode to start: the episodes finished, plus
        those in flight that will count (a simulator may run several at once,
        protocol/README.md "Concurrent episodes"; with one at a time this is ``episodes_done``). An attempt the
        simulator drops is no longer open, so its rerun takes the same position again."""
        return self.episodes_done + sum(t.phase not in UNCOUNTED for t in self._open.values())

    def phase(self) -> str:
        """The schedule phase of the next episode to start."""
        if self.greedy:
            return "greedy"
        cfg = self.cfg
        return phase_at(self._position(), self.drivers, cfg.solo_episodes, cfg.random_episodes)

    # ------------------------------------------------------------------ Manager interface
    def episode_start(self, hello: Hello, event: Intervention) -> None:
        self._ensure(hello)
        self._open[(event.sim_id, event.episode)] = Trace(self.phase(), self._episode_rng(event))

    def _episode_rng(self, event: Intervention) -> random.Random:
        return episode_rng(self.seed, self._position(), event.task, event.seed)

    def decide(self, decision: Decision) -> str:
        return self.decide_batch([decision])[0]

    def decide_batch(self, decisions: list[Decision]) -> list[str]:
        """One actor forward pass for every decision that needs the policy. Every input is
        computed before any draw or write, so a decision that raises changes nothing (the
        agent then asks each alone, and the others draw as they would have)."""
        traces = [self._trace(d) for d in decisions]
        inputs = [
            None if self._kept(t) else self._input(d.event.obs)
            for d, t in zip(decisions, traces, strict=True)
        ]
        actions = [imposed_action(t, self.drivers, self.first_choice) for t in traces]
        need = [
            (i, inputs[i], t.phase == "greedy", t.rng)
            for i, (t, a) in enumerate(zip(traces, actions, strict=True))
            if a is None
        ]
        if need:
            _, obs, greedy, rngs = zip(*need, strict=True)
            for (i, *_), a in zip(need, self.act_batch(obs, greedy, rngs), strict=True):
                actions[i] = a
        out = []
        for x, trace, action in zip(inputs, traces, actions, strict=True):
            if trace.first is None:
                trace.first = action
            if trace.phase != "greedy":
                trace.obs.append(x)
                trace.actions.append(action)
            out.append(self.drivers[action])
        return out

    def _trace(self, decision: Decision) -> Trace:
        """The episode's trace (its schedule phase and random stream)."""
        event = decision.event
        key = (event.sim_id, event.episode)
        trace = self._open.get(key)
        if trace is None:  # joined mid-episode: act, but this episode is never learned from
            self._ensure(decision.hello)
            phase = "partial" if not self.greedy else "greedy"
            trace = self._open[key] = Trace(phase, self._episode_rng(event))
        return trace

    def _kept(self, trace: Trace) -> bool:
        """An evaluation's decision that keeps the first choice: it needs no input."""
        return trace.phase == "greedy" and self.first_choice and trace.first is not None

    def act(self, obs: tuple[float, ...] | list[float], greedy: bool = False) -> int:
        """The action index: argmax of pi when greedy, else a draw from pi (own RNG)."""
        return self.act_batch([obs], [greedy])[0]

    def act_batch(
        self, obs: Sequence, greedy: Sequence[bool], rngs: Sequence[random.Random] | None = None
    ) -> list[int]:
        """Action indices for a batch of observations, one forward pass; each draw from its
        ``rngs`` entry (default: the manager's own stream)."""
        assert self.nets is not None
        with torch.inference_mode():
            logits = self.nets.actor(torch.tensor(list(obs), dtype=torch.float32))
            best = logits.argmax(dim=-1).tolist()
            probs = torch.softmax(logits, dim=-1).tolist()
        out = []
        rngs = rngs or [self._rng] * len(best)
        for row_best, row, g, rng in zip(best, probs, greedy, rngs, strict=True):
            if g:
                out.append(int(row_best))
                continue
            u, acc, pick = rng.random(), 0.0, len(row) - 1
            for i, p in enumerate(row):
                acc += p
                if u < acc:
                    pick = i
                    break
            out.append(pick)
        return out

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        trace = self._open.pop((event.sim_id, event.episode), None)
        if trace is None or trace.phase in UNCOUNTED:
            return
        self._store(trace, self._input(event.obs), reward)
        self.episodes_done += 1
        stats: dict[str, float] = {}
        if trace.phase == "learn":
            stats = self.train(self.cfg.updates_per_episode)
        values = {
            "episode": self.episodes_done,
            "phase": trace.phase,
            "task": event.task,
            "seed": event.seed,
            "outcome": event.outcome,
            "return": reward,
            "decisions": len(trace.actions),
            "updates": self.updates,
            "wall_s": self._wall(),
            **stats,
        }
        self._log.episode(episode_row(values, self._shares(trace.actions)))
        if self.checkpoint_every and self.episodes_done % self.checkpoint_every == 0:
            self.checkpoint()

    def episode_dropped(self, sim_id: str, episode: int, reason: str) -> None:
        self._open.pop((sim_id, episode), None)

    def close(self) -> None:
        """Save (``save_path``, and ``checkpoint_dir/latest.pt`` so that the folder a resume
        reads is never behind the clean stop's save), then close the logs."""
        if self.nets is not None:
            for path in (self.save_path, self.checkpoint_dir and self.checkpoint_dir / ckpt.LATEST):
                if path is not None:
                    self.save(path)
        self._log.close()

    # ------------------------------------------------------------------ learning
    def _store(self, trace: Trace, terminal_obs: tuple[float, ...], reward: float) -> None:
        """The episode's transitions under the credit scheme (manager_agent.learning.credit)."""
        assert self.replay is not None
        cfg = self.cfg
        scheme = {"n_step": cfg.n_step, "gamma": cfg.gamma}
        for t in transitions(trace.obs, trace.actions, terminal_obs, reward, cfg.credit, **scheme):
            self.replay.add(*t)

    def train(self, steps: int) -> dict[str, float]:
        """``steps`` gradient steps, then one soft target update; the mean statistics."""
        assert self.nets is not None and self.replay is not None
        if len(self.replay) == 0 or steps <= 0:
            return {}
        acc: dict[str, float] = {}
        for _ in range(steps):
            batch = self.replay.sample(self.cfg.batch_size)
            out = update(self.nets, batch)
            self.replay.update_priorities(batch["idx"], out.pop("td"))
            for k, v in out.items():
                acc[k] = acc.get(k, 0.0) + v / steps
        self.updates += steps
        soft_update(self.nets, self.cfg.tau)
        acc["beta"] = self.replay.beta
        return acc

    def _shares(self, actions: list[int]) -> dict[str, float]:
        n = max(1, len(actions))
        return {d: sum(a == i for a in actions) / n for i, d in enumerate(self.drivers)}

    def log(self, record: Mapping[str, Any]) -> None:
        """Append a record (e.g. a periodic greedy evaluation) to the training logs."""
        self._log.record({**record, "wall_s": record.get("wall_s", self._wall())})

    def _wall(self) -> float:
        return round(time.perf_counter() - self._t0, 3)

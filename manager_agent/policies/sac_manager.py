"""The SAC manager: discrete SAC with prioritized replay behind the Manager interface.

Schedule (docs/design.md, "Training"; counted in finished episodes; one manager per team, all tasks):

1. ``solo_episodes`` per driver, in hello order: always that driver (the manager only observes);
2. ``random_episodes``: a uniformly random driver at each decision;
3. learning: the driver is sampled from pi(.|s); after each episode, ``updates_per_episode``
   gradient steps on batches from the prioritized replay, then a soft target update.

Every finished episode, of every phase, goes into the replay. ``greedy=True`` is evaluation: the
argmax of pi, no schedule, no learning. ``first_choice=True`` (with ``greedy``) keeps the
policy's first decision of each episode for the whole episode: the same trained policy with
its switching removed, so that what a manager gains by delegating *within* the episode can be
told apart from what its choice at the start gives (the suite's ``sac-first`` control).

Credit of the episodic reward R (docs/design.md, "The manager's reward"), ``SACConfig.credit``:

* ``"every"`` (default): each decision d_k of the episode becomes (s_k, a_k, R, s_{k+1},
  done=True): Q(s, a) regresses on the episode's R with no bootstrapping (Monte Carlo). R is
  counted once per decision and never again through a bootstrap.
* ``"last"``: (s_k, a_k, 0, s_{k+1}, done=False) for k < K and (s_K, a_K, R, s_terminal, True)
  for the last decision, bootstrapped with ``gamma`` (near 1).

Never both, which would count R many times. s_{k+1} is the next decision's observation, or the
terminal event's.

Episodes are keyed by (sim_id, episode), so several simulators can feed one manager; that makes
training order-dependent (not bit-reproducible); a single simulator is reproducible from
``seed``. The manager never imports the simulator: it reads only hellos and events.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from manager_agent.managers.base import Decision, Manager
from manager_agent.policies.sac import SACConfig, SACNets, settings_table, soft_update, update
from manager_agent.replay.prioritized import PrioritizedReplay
from protocol import Hello, Intervention

CHECKPOINT_FORMAT = 1


@dataclass
class _Trace:
    """One open episode: its observations and chosen action indices, in order."""

    phase: str
    obs: list[tuple[float, ...]] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    first: int | None = None  # the episode's first action (kept throughout with first_choice)


class SACManager(Manager):
    name = "sac"

    def __init__(
        self,
        seed: int = 0,
        config: str | Path | Mapping[str, Any] | SACConfig | None = None,
        greedy: bool = False,
        first_choice: bool = False,
        checkpoint: str | Path | None = None,
        save_path: str | Path | None = None,
        log_path: str | Path | None = None,
        sac: Mapping[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        """``config``: a SACConfig, a mapping or a TOML path; ``overrides``: SACConfig fields
        (so ``--manager-config`` keys work directly, at its top level or in its ``[sac]`` table,
        which arrives here as ``sac``). ``checkpoint``: load it (and continue its
        schedule); ``save_path``: where close() saves; ``log_path``: the JSONL training log."""
        torch.set_num_threads(1)  # decide() latency: one thread beats a pool for tiny nets
        if isinstance(config, SACConfig):
            cfg = config
        elif isinstance(config, Mapping):
            cfg = SACConfig.from_dict(config)
        elif config is not None:
            cfg = SACConfig.from_toml(config)
        else:
            cfg = SACConfig()
        if not isinstance(greedy, bool):
            raise ValueError(f"greedy must be true or false, got {greedy!r}")
        if not isinstance(first_choice, bool) or (first_choice and not greedy):
            raise ValueError(
                f"first_choice must be true or false and needs greedy, got {first_choice!r}"
            )
        self.first_choice = first_choice
        overrides = {**settings_table(sac or {}, "[sac]"), **overrides}
        self.cfg = cfg.with_overrides(**overrides) if overrides else cfg
        self.seed, self.greedy = int(seed), greedy
        self.save_path = Path(save_path) if save_path else None
        self._rng = random.Random(self.seed)
        torch.manual_seed(self.seed)
        self.nets: SACNets | None = None
        self.replay: PrioritizedReplay | None = None
        self.drivers: tuple[str, ...] = ()
        self.episodes_done = 0
        self.updates = 0
        self._open: dict[tuple[str, int], _Trace] = {}
        self._log = open(log_path, "a", buffering=1) if log_path else None  # noqa: SIM115
        self._t0 = time.perf_counter()
        if checkpoint is not None:
            self.load(checkpoint)

    # ------------------------------------------------------------------ set-up
    def _build(self, obs_dim: int, drivers: tuple[str, ...]) -> None:
        self.drivers = tuple(drivers)
        self.nets = SACNets(obs_dim, len(drivers), self.cfg)
        self.replay = PrioritizedReplay(
            self.cfg.buffer_size,
            obs_dim,
            alpha=self.cfg.per_alpha,
            beta0=self.cfg.per_beta0,
            beta_steps=self.cfg.per_beta_steps,
            eps=self.cfg.per_eps,
            seed=self.seed,
        )

    def _ensure(self, hello: Hello) -> None:
        if self.nets is None:
            self._build(len(hello.obs_names), hello.drivers)
        elif tuple(hello.drivers) != self.drivers or len(hello.obs_names) != self.nets.obs_dim:
            raise ValueError(
                f"simulator {hello.sim_id} has drivers {list(hello.drivers)} and "
                f"{len(hello.obs_names)} observations; this manager was built for "
                f"{list(self.drivers)} and {self.nets.obs_dim}"
            )

    def phase(self) -> str:
        """The schedule phase of the next episode to start."""
        if self.greedy:
            return "greedy"
        if not self.drivers:  # no hello yet: the drivers (and so the solo phases) are unknown
            return "solo" if self.cfg.solo_episodes > 0 else "random"
        n_solo = self.cfg.solo_episodes * len(self.drivers)
        if self.episodes_done < n_solo:
            return f"solo:{self.drivers[self.episodes_done // self.cfg.solo_episodes]}"
        if self.episodes_done < n_solo + self.cfg.random_episodes:
            return "random"
        return "learn"

    # ------------------------------------------------------------------ Manager interface
    def episode_start(self, hello: Hello, event: Intervention) -> None:
        self._ensure(hello)
        self._open[(event.sim_id, event.episode)] = _Trace(self.phase())

    def decide(self, decision: Decision) -> str:
        return self.decide_batch([decision])[0]

    def decide_batch(self, decisions: list[Decision]) -> list[str]:
        """One actor forward pass for every decision that needs the policy."""
        actions: list[int | None] = []
        need: list[tuple[int, tuple[float, ...], bool]] = []
        traces = []
        for i, decision in enumerate(decisions):
            trace, action = self._schedule(decision)
            traces.append(trace)
            actions.append(action)
            if action is None:
                need.append((i, decision.event.obs, trace.phase == "greedy"))
        if need:
            for (i, _, _), a in zip(
                need, self.act_batch([o for _, o, _ in need], [g for _, _, g in need]), strict=True
            ):
                actions[i] = a
        out = []
        for decision, trace, action in zip(decisions, traces, actions, strict=True):
            if trace.first is None:
                trace.first = action
            if trace.phase != "greedy":
                trace.obs.append(decision.event.obs)
                trace.actions.append(action)
            out.append(self.drivers[action])
        return out

    def _schedule(self, decision: Decision) -> tuple[_Trace, int | None]:
        """The episode's trace, and the action its schedule phase imposes (None: the policy)."""
        event = decision.event
        key = (event.sim_id, event.episode)
        trace = self._open.get(key)
        if trace is None:  # joined mid-episode: act, but this episode is never learned from
            self._ensure(decision.hello)
            trace = self._open[key] = _Trace("partial" if not self.greedy else "greedy")
        phase = trace.phase
        if self.first_choice and trace.first is not None:
            return trace, trace.first
        if phase.startswith("solo:"):
            return trace, self.drivers.index(phase[5:])
        if phase == "random":
            return trace, self._rng.randrange(len(self.drivers))
        return trace, None

    def act(self, obs: tuple[float, ...] | list[float], greedy: bool = False) -> int:
        """The action index: argmax of pi when greedy, else a draw from pi (own RNG)."""
        return self.act_batch([obs], [greedy])[0]

    def act_batch(self, obs: list, greedy: list[bool]) -> list[int]:
        """Action indices for a batch of observations, one forward pass."""
        assert self.nets is not None
        with torch.inference_mode():
            logits = self.nets.actor(torch.tensor(obs, dtype=torch.float32))
            best = logits.argmax(dim=-1).tolist()
            probs = torch.softmax(logits, dim=-1).tolist()
        out = []
        for row_best, row, g in zip(best, probs, greedy, strict=True):
            if g:
                out.append(int(row_best))
                continue
            u, acc, pick = self._rng.random(), 0.0, len(row) - 1
            for i, p in enumerate(row):
                acc += p
                if u < acc:
                    pick = i
                    break
            out.append(pick)
        return out

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        trace = self._open.pop((event.sim_id, event.episode), None)
        if trace is None or trace.phase in ("greedy", "partial"):
            return
        self._store(trace, event.obs, reward)
        self.episodes_done += 1
        stats: dict[str, float] = {}
        if trace.phase == "learn":
            stats = self.train(self.cfg.updates_per_episode)
        self._write(
            {
                "episode": self.episodes_done,
                "phase": trace.phase,
                "task": event.task,
                "seed": event.seed,
                "outcome": event.outcome,
                "return": reward,
                "decisions": len(trace.actions),
                "shares": self._shares(trace.actions),
                **stats,
            }
        )

    def episode_dropped(self, sim_id: str, episode: int, reason: str) -> None:
        self._open.pop((sim_id, episode), None)

    def close(self) -> None:
        if self.save_path is not None and self.nets is not None:
            self.save(self.save_path)
        if self._log is not None:
            self._log.close()
            self._log = None

    # ------------------------------------------------------------------ learning
    def _store(self, trace: _Trace, terminal_obs: tuple[float, ...], reward: float) -> None:
        """The episode's transitions under the credit scheme (module docstring)."""
        assert self.replay is not None
        nxt = [*trace.obs[1:], terminal_obs]
        last = len(trace.actions) - 1
        for k, (s, a, s2) in enumerate(zip(trace.obs, trace.actions, nxt, strict=True)):
            if self.cfg.credit == "every":
                self.replay.add(s, a, reward, s2, True)
            else:
                self.replay.add(s, a, reward if k == last else 0.0, s2, k == last)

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
        acc["updates"] = self.updates
        return acc

    def _shares(self, actions: list[int]) -> dict[str, float]:
        n = max(1, len(actions))
        return {d: sum(a == i for a in actions) / n for i, d in enumerate(self.drivers)}

    def log(self, record: Mapping[str, Any]) -> None:
        """Append a record (e.g. a periodic greedy evaluation) to the training log."""
        self._write(dict(record))

    def _write(self, record: dict[str, Any]) -> None:
        if self._log is not None:
            record.setdefault("wall_s", round(time.perf_counter() - self._t0, 3))
            self._log.write(json.dumps(record) + "\n")

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        """Everything to resume: state dicts, config, schedule position, replay settings (not its
        contents: a resumed run refills it)."""
        assert self.nets is not None and self.replay is not None
        n = self.nets
        return {
            "format": CHECKPOINT_FORMAT,
            "config": self.cfg.to_dict(),
            "obs_dim": n.obs_dim,
            "drivers": list(self.drivers),
            "episodes_done": self.episodes_done,
            "updates": self.updates,
            "actor": n.actor.state_dict(),
            "q1": n.q1.state_dict(),
            "q2": n.q2.state_dict(),
            "q1_targ": n.q1_targ.state_dict(),
            "q2_targ": n.q2_targ.state_dict(),
            "log_alpha": n.log_alpha.detach().clone(),
            "actor_opt": n.actor_opt.state_dict(),
            "critic_opt": n.critic_opt.state_dict(),
            "alpha_opt": n.alpha_opt.state_dict(),
            "replay": self.replay.config(),
        }

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        torch.save(self.state(), tmp)
        tmp.replace(path)  # never a half-written checkpoint

    def load(self, path: str | Path) -> None:
        """Load a checkpoint (weights_only: a checkpoint cannot run code); its config wins."""
        try:
            st = torch.load(path, weights_only=True)
        except OSError as exc:
            raise ValueError(f"checkpoint {path}: {exc.strerror}") from None
        except Exception as exc:  # not a torch file, or one that is not plain data
            raise ValueError(f"checkpoint {path}: not a SAC checkpoint ({exc})") from None
        if not isinstance(st, dict) or st.get("format") != CHECKPOINT_FORMAT:
            found = st.get("format") if isinstance(st, dict) else type(st).__name__
            raise ValueError(f"checkpoint {path}: format {found!r} is not supported")
        self.cfg = SACConfig.from_dict(st["config"])
        self._build(int(st["obs_dim"]), tuple(st["drivers"]))
        n = self.nets
        assert n is not None and self.replay is not None
        for name in ("actor", "q1", "q2", "q1_targ", "q2_targ"):
            getattr(n, name).load_state_dict(st[name])
        with torch.no_grad():
            n.log_alpha.copy_(st["log_alpha"])
        for name in ("actor_opt", "critic_opt", "alpha_opt"):
            getattr(n, name).load_state_dict(st[name])
        self.episodes_done, self.updates = int(st["episodes_done"]), int(st["updates"])
        rp = st["replay"]
        self.replay.samples, self.replay.max_priority = int(rp["samples"]), rp["max_priority"]

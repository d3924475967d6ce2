"""Discrete-action Soft Actor-Critic (Christodoulou 2019), CleanRL style: read top to bottom.

Networks: a categorical actor pi(a|s) and twin critics Q1, Q2 (s -> one value per action), each
with a target copy updated softly. All hyperparameters are in :class:`SACConfig`.

The three losses on a batch (s, a, r, s', d) with importance weights w (prioritized replay):

* critic: y = r + gamma (1 - d) sum_a' pi(a'|s') [min_k Qk_targ(s', a') - alpha log pi(a'|s')]
  (gamma^n when s' is n decisions ahead: SACConfig.n_step);
  L_Q = mean_i w_i [ (Q1(s_i, a_i) - y_i)^2 + (Q2(s_i, a_i) - y_i)^2 ] / 2
  (the 1/2 makes each critic's loss a weighted mean squared error; the new priorities are the
  mean of the two absolute TD errors);
* actor: L_pi = mean_i sum_a pi(a|s_i) [alpha log pi(a|s_i) - min_k Qk(s_i, a)]
  (exact expectation over the actions: no reparameterisation is needed in the discrete case;
  unweighted, as in the PER paper, which corrects only the critic's regression);
* temperature: L_alpha = mean_i sum_a pi(a|s_i) [-log_alpha (log pi(a|s_i) + H_target)]
  with H_target = target_entropy_scale * log|A|. The common 0.98 log|A| makes a two-action policy
  nearly uniform, so the default scale is 0.3 (a policy of about 95/5 for two actions).

Everything reads batches as torch tensors; :func:`update` does one gradient step on all three.
"""

from __future__ import annotations

import functools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from manager_agent.features import FEATURE_KINDS
from manager_agent.learning.credit import CREDITS, bootstrap_discount
from manager_agent.learning.optim import gradient_step


@dataclass
class SACConfig:
    """Every hyperparameter of the SAC manager, with its default (override from a dict/TOML)."""

    # schedule (episodes): the paper's solo, then random, then learning phases
    solo_episodes: int = 20  # per driver; the manager observes, always that driver
    random_episodes: int = 20  # uniformly random driver at each decision
    # credit of the episodic reward R to the decisions of its episode:
    #   "every": every decision's transition has reward R and done=True (Monte Carlo, no
    #            bootstrapping: Q(s, a) regresses on the episode's R);
    #   "last":  only the last decision gets R, earlier ones get 0 and bootstrap with gamma
    #            (with n_step = n: the last n get R discounted, the others bootstrap n ahead).
    #   Defined in manager_agent.learning.credit; docs/design.md, "Credit of the reward".
    credit: str = "every"
    gamma: float = 0.99  # used only by bootstrapped transitions ("last")
    n_step: int = 1  # "last" only: bootstrap this many decisions ahead (discount gamma^n)
    # the network's input (manager_agent.features): "none", the obs as it is (the paper's);
    # "detection", the obs and each driver's expected detection of each car, computed here;
    # "forecast", those and each driver's chance of detecting the key car over the next 3 s
    features: str = "none"
    # networks and optimisation
    hidden: int = 64
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    batch_size: int = 64
    updates_per_episode: int = 16  # gradient steps after each episode of the learning phase
    tau: float = 0.05  # soft target update after each episode (per episode, so larger than usual)
    # temperature: learned towards target_entropy_scale * log|A|, or fixed at init_alpha
    autotune: bool = True
    init_alpha: float = 0.2
    target_entropy_scale: float = 0.3
    # prioritized replay
    buffer_size: int = 100_000
    per_alpha: float = 0.6
    per_beta0: float = 0.4
    per_beta_steps: int = 5_000  # sample() calls over which beta rises linearly to 1
    per_eps: float = 1e-3
    grad_clip: float = 10.0  # max gradient norm per network (0: no clipping)

    def __post_init__(self) -> None:
        """Every setting's type and range: a bad config is one clear error when it is read,
        not a torch error (or a silently wrong run) later."""

        for f in fields(self):  # TOML writes 1 for 1.0: an integer is that float, a bool never
            v = getattr(self, f.name)
            if f.type == "float" and isinstance(v, int) and not isinstance(v, bool):
                setattr(self, f.name, float(v))

        def need(ok: bool, name: str, want: str) -> None:
            if not ok:
                raise ValueError(f"SAC setting {name} must be {want}, got {getattr(self, name)!r}")

        def integer(x: object, lo: int) -> bool:
            return isinstance(x, int) and not isinstance(x, bool) and x >= lo

        def number(x: object) -> bool:
            return isinstance(x, float) and math.isfinite(x)

        for name in ("solo_episodes", "random_episodes", "updates_per_episode"):
            need(integer(getattr(self, name), 0), name, "an integer >= 0")
        for name in ("hidden", "batch_size", "buffer_size", "per_beta_steps", "n_step"):
            need(integer(getattr(self, name), 1), name, "an integer >= 1")
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha", "per_eps"):
            need(number(v := getattr(self, name)) and v > 0, name, "a number > 0")
        for name in ("gamma", "per_beta0", "target_entropy_scale"):
            need(number(v := getattr(self, name)) and 0 <= v <= 1, name, "a number in [0, 1]")
        for name in ("per_alpha", "grad_clip"):
            need(number(v := getattr(self, name)) and v >= 0, name, "a number >= 0")
        need(number(self.tau) and 0 < self.tau <= 1, "tau", "a number in (0, 1]")
        need(isinstance(self.autotune, bool), "autotune", "true or false")
        need(self.credit in CREDITS, "credit", " or ".join(map(repr, CREDITS)))
        need(self.n_step == 1 or self.credit == "last", "n_step", '1 unless credit = "last"')
        need(self.features in FEATURE_KINDS, "features", " or ".join(map(repr, FEATURE_KINDS)))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SACConfig:
        """A config from a mapping; an unknown key is an error that lists the known ones. An
        integer given for a float setting (``actor_lr = 1``) is taken as that float."""
        settings_table(values, "the SAC config")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown SAC setting(s) {unknown}; known: {sorted(known)}")
        return cls(**values)

    @classmethod
    def from_toml(cls, path: str | Path) -> SACConfig:
        """Reads a TOML file; its ``[sac]`` table if it has one, else the top level."""
        return cls.from_dict(read_settings(path))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_overrides(self, **values: Any) -> SACConfig:
        return SACConfig.from_dict({**self.to_dict(), **values})


def read_settings(path: str | Path) -> Mapping[str, Any]:
    """The settings a TOML file gives (its ``[sac]`` table if it has one, else the top level),
    as written: what it leaves out is not a setting it gives."""
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"SAC config {path}: {exc}") from None
    return settings_table(data.get("sac", data), "[sac]")


def settings_table(value: object, what: str) -> Mapping[str, Any]:
    """``value`` if it is a table (a mapping); else a one-line error naming ``what``."""
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must be a table of SAC settings, got {value!r}")
    return value


def given_settings(
    config: str | Path | Mapping[str, Any] | SACConfig | None,
    sac: Mapping[str, Any] | None,
    overrides: Mapping[str, Any],
) -> SACConfig | dict[str, Any]:
    """The SAC settings this manager was given (a whole SACConfig, or the keys given)."""
    extra = {**settings_table(sac or {}, "[sac]"), **overrides}
    if isinstance(config, SACConfig):
        return config.with_overrides(**extra) if extra else config
    if config is None:
        base: Mapping[str, Any] = {}
    elif isinstance(config, Mapping):
        base = settings_table(config, "the SAC config")
    else:
        base = read_settings(config)
    return {**base, **extra}


def resume_config(path: Path, saved: SACConfig, given: SACConfig | dict[str, Any]) -> SACConfig:
    """The checkpoint's config, if every given setting agrees with it; else one error naming
    the first that differs (a saved net cannot change, and a silently other run is worse)."""
    wanted = given if isinstance(given, SACConfig) else saved.with_overrides(**given)
    ours, theirs = wanted.to_dict(), saved.to_dict()
    differ = [k for k in ours if ours[k] != theirs[k]]
    if differ:
        shown = ", ".join(f"{k} = {theirs[k]!r} (given {ours[k]!r})" for k in differ)
        raise ValueError(
            f"checkpoint {path} was trained with {shown}: SAC settings cannot change on "
            "resume; drop them, or train a new manager"
        )
    return saved


class MLP(nn.Sequential):
    """Two hidden ReLU layers: small enough for ~20 us inference on one thread.

    A Sequential (its state dict is a Sequential's: checkpoints keep their keys) whose forward
    calls the three linear maps and the ReLUs itself: the very kernels the layer-by-layer
    calls run, so the same numbers bit for bit, without six module calls' Python overhead per
    forward (an update makes nine forwards of these small nets)."""

    def __init__(self, inputs: int, hidden: int, outputs: int) -> None:
        super().__init__(
            nn.Linear(inputs, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, outputs),
        )

        self._linears = (self[0], self[2], self[4])  # a plain tuple: not registered again

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        first, second, out = self._linears
        x = torch.relu(F.linear(x, first.weight, first.bias))
        x = torch.relu(F.linear(x, second.weight, second.bias))
        return F.linear(x, out.weight, out.bias)


def mlp(inputs: int, hidden: int, outputs: int) -> MLP:
    return MLP(inputs, hidden, outputs)


class Actor(nn.Module):
    """pi(.|s) as logits over the drivers."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, n_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)

    def dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(probabilities, log-probabilities), both [batch, actions]."""
        logits = self.net(obs)
        return F.softmax(logits, dim=-1), F.log_softmax(logits, dim=-1)


class SACNets(nn.Module):
    """The actor, the twin critics, their targets and log(alpha), with their optimizers."""

    def __init__(self, input_dim: int, n_actions: int, cfg: SACConfig) -> None:
        super().__init__()
        self.input_dim, self.n_actions, self.cfg = input_dim, n_actions, cfg
        self.actor = Actor(input_dim, n_actions, cfg.hidden)
        self.q1 = mlp(input_dim, cfg.hidden, n_actions)
        self.q2 = mlp(input_dim, cfg.hidden, n_actions)
        self.q1_targ = mlp(input_dim, cfg.hidden, n_actions)
        self.q2_targ = mlp(input_dim, cfg.hidden, n_actions)
        self.q1_targ.load_state_dict(self.q1.state_dict())
        self.q2_targ.load_state_dict(self.q2.state_dict())
        for p in [*self.q1_targ.parameters(), *self.q2_targ.parameters()]:
            p.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(cfg.init_alpha)))
        self.target_entropy = cfg.target_entropy_scale * math.log(n_actions)
        # fused: one kernel per step instead of a dozen small ops per parameter; with these
        # small networks the optimizer's per-op overhead was 40 % of an update's CPU time
        adam = functools.partial(torch.optim.Adam, fused=True)
        self.actor_opt = adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = adam([*self.q1.parameters(), *self.q2.parameters()], lr=cfg.critic_lr)
        self.alpha_opt = adam([self.log_alpha], lr=cfg.alpha_lr)
        # each optimizer's parameters, listed once (not rebuilt by every update)
        self.critic_params = [*self.q1.parameters(), *self.q2.parameters()]
        self.actor_params = list(self.actor.parameters())

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())


# --- the three losses ---------------------------------------------------------------------------


def critic_loss(
    nets: SACNets,
    obs: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    dones: torch.Tensor,
    weights: torch.Tensor,
    discount: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(L_Q, per-sample |TD error| for the new priorities); ``discount`` is a bootstrapped
    transition's: gamma^n with ``n_step`` (``manager_agent.learning.credit.bootstrap_discount``).

    A batch in which no transition bootstraps (every done is 1: always with the default
    credit "every") skips V(s'), the actor's and both target critics' forwards: its term,
    discount (1 - d) V(s') = +-0, leaves every reward as it is, so the target is the rewards bit
    for bit (if V(s') is finite: a NaN network is a failed run either way)."""
    with torch.no_grad():
        if bootstraps(rewards, dones):
            alpha = nets.log_alpha.detach().exp()
            next_probs, next_logp = nets.actor.dist(next_obs)
            next_q = torch.min(nets.q1_targ(next_obs), nets.q2_targ(next_obs))
            next_v = (next_probs * (next_q - alpha * next_logp)).sum(dim=-1)
            target = rewards + discount * (1.0 - dones) * next_v
        else:
            target = rewards
    a = actions.long().unsqueeze(-1)
    q1_a = nets.q1(obs).gather(-1, a).squeeze(-1)
    q2_a = nets.q2(obs).gather(-1, a).squeeze(-1)
    td1, td2 = q1_a - target, q2_a - target
    loss = 0.5 * (weights * (td1.pow(2) + td2.pow(2))).mean()
    td = 0.5 * (td1.abs() + td2.abs()).detach()
    return loss, td


def bootstraps(rewards: torch.Tensor, dones: torch.Tensor) -> bool:
    """Whether the critic's target needs V(s'): some transition is not terminal, or a reward
    is -0.0 (which adding the zero term gamma (1 - d) V(s') would make +0.0 when V(s') >= 0)."""
    return bool((dones != 1.0).any() or ((rewards == 0.0) & rewards.signbit()).any())


def actor_loss(nets: SACNets, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L_pi, probabilities, log-probabilities); the critics are not trained by this loss."""
    alpha = nets.log_alpha.detach().exp()
    probs, logp = nets.actor.dist(obs)
    with torch.no_grad():
        q = torch.min(nets.q1(obs), nets.q2(obs))
    loss = (probs * (alpha * logp - q)).sum(dim=-1).mean()
    return loss, probs, logp


def temperature_loss(
    log_alpha: torch.Tensor, probs: torch.Tensor, logp: torch.Tensor, target_entropy: float
) -> torch.Tensor:
    """L_alpha: raises alpha when the policy's entropy is below the target, lowers it above."""
    return (probs.detach() * (-log_alpha * (logp.detach() + target_entropy))).sum(dim=-1).mean()


# --- one update ---------------------------------------------------------------------------------


#: The statistics of one update, in the order update() returns them (besides the TD errors).
UPDATE_STATS = ("critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy")


def update(nets: SACNets, batch: Mapping[str, Any]) -> dict[str, Any]:
    """One gradient step on critics, actor and (if autotuned) temperature, in that order.

    ``batch`` holds numpy arrays or tensors: obs, actions, rewards, next_obs, dones, weights.
    Returns the losses, alpha, the mean policy entropy and the new |TD| errors (numpy)."""
    cfg = nets.cfg
    t = {k: torch.as_tensor(batch[k]) for k in ("obs", "actions", "rewards", "next_obs", "dones")}
    w = torch.as_tensor(batch["weights"]) if "weights" in batch else torch.ones_like(t["rewards"])
    discount = bootstrap_discount(cfg.gamma, cfg.n_step)
    q_loss, td = critic_loss(
        nets, t["obs"], t["actions"], t["rewards"], t["next_obs"], t["dones"], w, discount
    )
    gradient_step(nets.critic_opt, q_loss, nets.critic_params, cfg.grad_clip)
    pi_loss, probs, logp = actor_loss(nets, t["obs"])
    gradient_step(nets.actor_opt, pi_loss, nets.actor_params, cfg.grad_clip)
    a_loss = temperature_loss(nets.log_alpha, probs, logp, nets.target_entropy)
    if cfg.autotune:
        gradient_step(nets.alpha_opt, a_loss, [nets.log_alpha], 0.0)
    with torch.no_grad():  # one conversion to Python floats for all five statistics
        entropy = -(probs * logp).sum(dim=-1).mean()
        stats = torch.stack([q_loss, pi_loss, a_loss, nets.log_alpha.exp(), entropy]).tolist()
    return {
        **dict(zip(UPDATE_STATS, stats, strict=True)),
        "td": td.numpy(),
    }


@torch.no_grad()
def soft_update(nets: SACNets, tau: float) -> None:
    """theta_targ <- tau theta + (1 - tau) theta_targ, for both critics."""
    for net, targ in ((nets.q1, nets.q1_targ), (nets.q2, nets.q2_targ)):
        for p, pt in zip(net.parameters(), targ.parameters(), strict=True):
            pt.mul_(1.0 - tau).add_(p, alpha=tau)

"""The three discrete-SAC losses against values computed by hand (scalar math, no torch) on a
two-sample batch, with networks whose weights are fixed so each is an affine map of the input."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from manager_agent.learning.optim import adam_step, clip_grad_norm
from manager_agent.policies.sac import (
    SACConfig,
    SACNets,
    actor_loss,
    critic_loss,
    mlp,
    soft_update,
    temperature_loss,
    update,
)

# obs are non-negative, so with identity hidden layers ReLU(ReLU(x)) = x and net(x) = W x + b
OBS = [[1.0, 0.0], [0.0, 2.0]]
NEXT = [[0.0, 1.0], [1.0, 1.0]]
ACTIONS = [0, 1]
REWARDS = [1.0, -0.5]
DONES = [0.0, 1.0]
WEIGHTS = [1.0, 0.5]
GAMMA, ALPHA = 0.9, 0.5

PI = ([[1.0, -1.0], [0.5, 0.0]], [0.0, 0.2])
Q1 = ([[1.0, 0.0], [0.0, 1.0]], [0.0, 0.1])
Q2 = ([[0.5, 0.5], [1.0, -0.5]], [0.2, 0.0])
Q1T = ([[0.8, 0.1], [0.2, 0.9]], [0.0, 0.0])
Q2T = ([[0.6, 0.3], [0.4, 0.4]], [0.1, -0.1])


def affine(W, b, x):
    return [
        sum(w * xi for w, xi in zip(row, x, strict=True)) + bi for row, bi in zip(W, b, strict=True)
    ]


def softmax(z):
    m = max(z)
    e = [math.exp(v - m) for v in z]
    return [v / sum(e) for v in e]


def set_affine(net: torch.nn.Sequential, W, b) -> None:
    with torch.no_grad():
        for layer in (net[0], net[2]):
            layer.weight.copy_(torch.eye(2))
            layer.bias.zero_()
        net[4].weight.copy_(torch.tensor(W))
        net[4].bias.copy_(torch.tensor(b))


@pytest.fixture
def nets() -> SACNets:
    cfg = SACConfig(hidden=2, init_alpha=ALPHA, gamma=GAMMA, target_entropy_scale=0.3)
    n = SACNets(2, 2, cfg)
    set_affine(n.actor.net, *PI)
    for net, wb in ((n.q1, Q1), (n.q2, Q2), (n.q1_targ, Q1T), (n.q2_targ, Q2T)):
        set_affine(net, *wb)
    return n


def t(x, dtype=torch.float32):
    return torch.tensor(x, dtype=dtype)


def test_critic_loss_by_hand(nets: SACNets) -> None:
    expected, tds = 0.0, []
    for s, a, r, s2, d, w in zip(OBS, ACTIONS, REWARDS, NEXT, DONES, WEIGHTS, strict=True):
        p = softmax(affine(*PI, s2))
        qmin = [min(x, y) for x, y in zip(affine(*Q1T, s2), affine(*Q2T, s2), strict=True)]
        v = sum(pi * (q - ALPHA * math.log(pi)) for pi, q in zip(p, qmin, strict=True))
        y = r + GAMMA * (1 - d) * v
        e1, e2 = affine(*Q1, s)[a] - y, affine(*Q2, s)[a] - y
        expected += 0.5 * w * (e1**2 + e2**2) / len(OBS)
        tds.append(0.5 * (abs(e1) + abs(e2)))
    loss, td = critic_loss(
        nets, t(OBS), t(ACTIONS, torch.int64), t(REWARDS), t(NEXT), t(DONES), t(WEIGHTS), GAMMA
    )
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-5)
    assert td.tolist() == pytest.approx(tds, rel=1e-5)


def test_critic_target_with_done_is_the_reward_alone(nets: SACNets) -> None:
    """The "every" credit scheme: done=True, so Q regresses on R and nothing else."""
    loss, _ = critic_loss(
        nets,
        t(OBS),
        t(ACTIONS, torch.int64),
        t(REWARDS),
        t(NEXT),
        t([1.0, 1.0]),
        t([1.0, 1.0]),
        GAMMA,
    )
    q = [affine(*Q1, s)[a] for s, a in zip(OBS, ACTIONS, strict=True)]
    q2 = [affine(*Q2, s)[a] for s, a in zip(OBS, ACTIONS, strict=True)]
    want = (
        sum(0.5 * ((x - r) ** 2 + (y - r) ** 2) for x, y, r in zip(q, q2, REWARDS, strict=True)) / 2
    )
    assert float(loss.detach()) == pytest.approx(want, rel=1e-5)


def test_actor_loss_by_hand(nets: SACNets) -> None:
    expected = 0.0
    for s in OBS:
        p = softmax(affine(*PI, s))
        qmin = [min(x, y) for x, y in zip(affine(*Q1, s), affine(*Q2, s), strict=True)]
        expected += sum(pi * (ALPHA * math.log(pi) - q) for pi, q in zip(p, qmin, strict=True))
    expected /= len(OBS)
    loss, probs, _ = actor_loss(nets, t(OBS))
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-5)
    assert probs[0].tolist() == pytest.approx(softmax(affine(*PI, OBS[0])), rel=1e-6)
    loss.backward()
    assert all(p.grad is None for p in nets.q1.parameters())  # the actor does not move critics


def test_temperature_loss_by_hand(nets: SACNets) -> None:
    h_target = 0.3 * math.log(2)
    assert nets.target_entropy == pytest.approx(h_target)
    expected = 0.0
    for s in OBS:
        p = softmax(affine(*PI, s))
        expected += sum(pi * (-math.log(ALPHA) * (math.log(pi) + h_target)) for pi in p)
    expected /= len(OBS)
    _, probs, logp = actor_loss(nets, t(OBS))
    loss = temperature_loss(nets.log_alpha, probs, logp, nets.target_entropy)
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-5)
    loss.backward()
    # d/dlog_alpha = mean entropy - target: here the policy is above the target, so alpha falls
    entropy = sum(-sum(pi * math.log(pi) for pi in softmax(affine(*PI, s))) for s in OBS) / 2
    assert float(nets.log_alpha.grad) == pytest.approx(entropy - h_target, rel=1e-5)


def test_soft_update_moves_targets_by_tau(nets: SACNets) -> None:
    before = nets.q1_targ[4].weight.clone()
    soft_update(nets, 0.25)
    want = 0.75 * before + 0.25 * nets.q1[4].weight
    assert torch.allclose(nets.q1_targ[4].weight, want)


def random_batch(n: int, dones: list[float], seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    obs, next_obs = torch.randn(n, 2, generator=g), torch.randn(n, 2, generator=g)
    actions = torch.randint(0, 2, (n,), generator=g)
    rewards, weights = torch.randn(n, generator=g), torch.rand(n, generator=g)
    return obs, actions, rewards, next_obs, torch.tensor(dones), weights


def bootstrapped_target(nets: SACNets, rewards, next_obs, dones, gamma) -> torch.Tensor:
    """The target as the critic's loss computed it before it learned to skip V(s')."""
    alpha = nets.log_alpha.detach().exp()
    with torch.no_grad():
        next_probs, next_logp = nets.actor.dist(next_obs)
        next_q = torch.min(nets.q1_targ(next_obs), nets.q2_targ(next_obs))
        next_v = (next_probs * (next_q - alpha * next_logp)).sum(dim=-1)
        return rewards + gamma * (1.0 - dones) * next_v


def test_a_batch_that_never_bootstraps_gives_the_bootstrapped_numbers_bit_for_bit() -> None:
    torch.manual_seed(1)
    nets = SACNets(2, 2, SACConfig(hidden=8, gamma=GAMMA))
    obs, actions, rewards, next_obs, dones, weights = random_batch(64, [1.0] * 64)
    loss, td = critic_loss(nets, obs, actions, rewards, next_obs, dones, weights, GAMMA)
    y = bootstrapped_target(nets, rewards, next_obs, dones, GAMMA)
    a = actions.unsqueeze(-1)
    td1 = nets.q1(obs).gather(-1, a).squeeze(-1) - y
    td2 = nets.q2(obs).gather(-1, a).squeeze(-1) - y
    want = 0.5 * (weights * (td1.pow(2) + td2.pow(2))).mean()
    assert loss.detach().numpy().tobytes() == want.detach().numpy().tobytes()
    assert td.numpy().tobytes() == (0.5 * (td1.abs() + td2.abs())).detach().numpy().tobytes()


@pytest.mark.parametrize(
    ("dones", "reward0", "reads_next"),
    [([1.0, 1.0], 0.5, False), ([1.0, 0.0], 0.5, True), ([1.0, 1.0], -0.0, True)],
)
def test_only_a_batch_that_bootstraps_reads_the_target_critics(
    nets: SACNets, dones, reward0, reads_next
) -> None:
    """Target critics of NaN show whether V(s') was computed: skipped only when every done is 1
    and no reward is -0.0 (which the zero term would make +0.0)."""
    with torch.no_grad():
        for p in nets.q1_targ.parameters():
            p.fill_(float("nan"))
    rewards = t([reward0, -0.5])
    loss, _ = critic_loss(
        nets, t(OBS), t(ACTIONS, torch.int64), rewards, t(NEXT), t(dones), t(WEIGHTS), GAMMA
    )
    assert bool(loss.isnan()) is reads_next


def test_clip_grad_norm_is_torchs_bit_for_bit() -> None:
    g = torch.Generator().manual_seed(0)
    for scale in (1e-3, 1.0, 30.0, 1e4, float("nan")):
        params = [torch.nn.Parameter(torch.zeros(s)) for s in ((8, 3), (8,), (2, 8))]
        grads = [torch.randn(p.shape, generator=g) * scale for p in params]
        mine = [p.detach().clone().requires_grad_() for p in params]
        for p, q, gr in zip(params, mine, grads, strict=True):
            p.grad, q.grad = gr.clone(), gr.clone()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        clip_grad_norm(mine, 10.0)
        for p, q in zip(params, mine, strict=True):
            assert p.grad.numpy().tobytes() == q.grad.numpy().tobytes(), scale


def test_mlp_forward_is_the_layer_by_layer_one_bit_for_bit() -> None:
    net = mlp(5, 16, 3)
    x = torch.randn(64, 5, generator=torch.Generator().manual_seed(2))
    layered = torch.nn.Sequential.forward(net, x)
    assert net(x).detach().numpy().tobytes() == layered.detach().numpy().tobytes()
    assert list(net.state_dict()) == [f"{i}.{k}" for i in (0, 2, 4) for k in ("weight", "bias")]


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_adam_step_is_torchs_bit_for_bit(weight_decay: float) -> None:
    """Ten steps of adam_step and of Adam.step on the same gradients, the state reloaded
    halfway (as a resumed run does): the same parameters and state, byte for byte."""
    g = torch.Generator().manual_seed(3)
    mine, theirs = mlp(4, 8, 2), mlp(4, 8, 2)
    theirs.load_state_dict(mine.state_dict())

    def adam(net):
        return torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=weight_decay, fused=True)

    opt_mine, opt_theirs = adam(mine), adam(theirs)
    for k in range(10):
        grads = [torch.randn(p.shape, generator=g) for p in mine.parameters()]
        for net, gr in ((mine, grads), (theirs, grads)):
            for p, x in zip(net.parameters(), gr, strict=True):
                p.grad = x.clone()
        adam_step(opt_mine)
        opt_theirs.step()
        if k == 4:
            opt_mine = adam(mine)
            opt_mine.load_state_dict(copy.deepcopy(opt_theirs.state_dict()))  # as from a file
    for a, b in zip(mine.parameters(), theirs.parameters(), strict=True):
        assert a.detach().numpy().tobytes() == b.detach().numpy().tobytes()
    for a, b in zip(opt_mine.state.values(), opt_theirs.state.values(), strict=True):
        assert all(a[k].numpy().tobytes() == b[k].numpy().tobytes() for k in a)


def test_an_n_step_update_discounts_its_bootstrap_by_gamma_to_the_n() -> None:
    """update() with n_step = 2 and gamma = 0.9 is the one-step update with gamma = 0.81: the
    same networks after the step, to the last bit (a batch of bootstrapped transitions)."""
    batch = dict(
        zip(
            ("obs", "actions", "rewards", "next_obs", "dones", "weights"),
            random_batch(16, [0.0] * 8 + [1.0] * 8),
            strict=True,
        )
    )
    after = []
    for gamma, n in ((0.9, 2), (0.9**2, 1)):
        torch.manual_seed(4)
        nets = SACNets(2, 2, SACConfig(hidden=8, credit="last", gamma=gamma, n_step=n))
        update(nets, batch)
        after.append([p.detach().numpy().tobytes() for p in nets.parameters()])
    assert after[0] == after[1]
    torch.manual_seed(4)
    one = SACNets(2, 2, SACConfig(hidden=8, credit="last", gamma=0.9))
    update(one, batch)
    assert [p.detach().numpy().tobytes() for p in one.parameters()] != after[0]

"""The SAC manager through the Manager interface: schedule, credit scheme, greedy evaluation,
configuration and checkpoints (synthetic hellos and events: no simulator needed)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch
from sac_testlib import synthetic_event

from manager_agent.learning.credit import transitions
from manager_agent.managers.base import Decision
from manager_agent.managers.loading import load_manager
from manager_agent.policies.sac import SACConfig
from manager_agent.policies.sac_manager import SACManager
from protocol import Hello, Intervention, make_hello

OBS_DIM = 4
HELLO = make_hello(
    "sim0",
    team="t",
    drivers=("human", "ai"),
    tasks=("left", "right", "straight"),
    obs_names=tuple(f"o{i}" for i in range(OBS_DIM)),
    obs_units=("1",) * OBS_DIM,
)


def event(episode: int, seq: int, terminal: bool = False, value: float = 0.0) -> Intervention:
    return synthetic_event("sim0", episode, seq, (value, float(seq) / 10, 0.5, -0.5), terminal)


def play(
    m: SACManager, episode: int, decisions: int = 3, reward: float = 1.0, hello: Hello = HELLO
):
    """An episode of ``decisions`` decisions then the terminal event; the drivers chosen."""
    chosen = []
    m.episode_start(hello, event(episode, 0))
    for k in range(decisions):
        chosen.append(m.decide(Decision(hello, event(episode, k, value=0.1 * episode))))
    m.episode_end(hello, event(episode, decisions, terminal=True), reward)
    return chosen


def small(**kw) -> SACManager:
    base = {"solo_episodes": 2, "random_episodes": 2, "hidden": 8, "batch_size": 4}
    return SACManager(seed=3, **{**base, **kw})


def test_schedule_solo_then_random_then_learning(tmp_path: Path) -> None:
    log = tmp_path / "log.jsonl"
    m = small(log_path=log, updates_per_episode=2)
    assert m.phase() == "solo"  # before any hello the drivers are unknown
    for ep in range(8):
        chosen = play(m, ep)
        if ep < 2:
            assert chosen == ["human"] * 3
        elif ep < 4:
            assert chosen == ["ai"] * 3
    assert m.phase() == "learn" and m.updates == 4
    m.close()
    records = [json.loads(line) for line in log.read_text().splitlines()]
    phases = ["solo:human"] * 2 + ["solo:ai"] * 2 + ["random"] * 2 + ["learn"] * 2
    assert [r["phase"] for r in records] == phases
    learn = records[-1]
    for key in ("return", "critic_loss", "actor_loss", "alpha", "entropy", "shares"):
        assert key in learn
    assert sum(learn["shares"].values()) == pytest.approx(1.0)


def test_episodes_in_flight_take_their_places_in_the_schedule(tmp_path: Path) -> None:
    """A simulator with several episodes at once (sim-server --concurrent) starts them before
    any ends: each takes the next place of the schedule, a dropped attempt gives its place
    back, and an episode's own draws are those of its place (the same as one at a time)."""
    log = tmp_path / "log.jsonl"
    m = small(log_path=log)
    m.episode_start(HELLO, event(0, 0))  # the hello arrives with the first event
    for ep in range(1, 4):
        m.episode_start(HELLO, event(ep, 0))
    m.episode_dropped("sim0", 3, "aborted")  # its rerun takes the same place again
    for ep in (3, 4, 5, 6):
        m.episode_start(HELLO, event(ep, 0))
    for ep in range(7):
        m.decide(Decision(HELLO, event(ep, 0)))
        m.episode_end(HELLO, event(ep, 1, terminal=True), 1.0)
    m.close()
    phases = [json.loads(line)["phase"] for line in log.read_text().splitlines()]
    assert phases == ["solo:human"] * 2 + ["solo:ai"] * 2 + ["random"] * 2 + ["learn"]


@pytest.mark.parametrize("credit", ["every", "last"])
def test_credit_scheme_transitions(credit: str) -> None:
    m = small(credit=credit)
    play(m, 0, decisions=3, reward=0.75)
    rp = m.replay
    assert rp is not None and len(rp) == 3
    if credit == "every":
        assert rp.rewards[:3].tolist() == [0.75] * 3
        assert rp.dones[:3].tolist() == [1.0] * 3
    else:
        assert rp.rewards[:3].tolist() == [0.0, 0.0, 0.75]
        assert rp.dones[:3].tolist() == [0.0, 0.0, 1.0]
    # s_{k+1} is the next decision's observation, the last one the terminal event's
    assert np.allclose(rp.next_obs[0], rp.obs[1])
    assert rp.next_obs[2][1] == pytest.approx(0.3)


def test_n_step_credit_bootstraps_n_decisions_ahead() -> None:
    """With n_step = 2, a decision bootstraps on the observation two decisions on; the last
    two reach the terminal within their n decisions and get R discounted to them."""
    m = small(credit="last", n_step=2, gamma=0.9)
    play(m, 0, decisions=4, reward=0.5)
    rp = m.replay
    assert rp is not None and len(rp) == 4
    assert rp.rewards[:4].tolist() == pytest.approx([0.0, 0.0, 0.5 * 0.9, 0.5])
    assert rp.dones[:4].tolist() == [0.0, 0.0, 1.0, 1.0]
    assert np.array_equal(rp.next_obs[0], rp.obs[2]) and np.array_equal(rp.next_obs[1], rp.obs[3])
    assert np.array_equal(rp.next_obs[2], rp.next_obs[3])  # both the terminal event's


def test_n_step_needs_the_bootstrapped_credit_and_a_positive_count() -> None:
    """(n_step = 1, the default, is test_credit_scheme_transitions' "last" case.)"""
    with pytest.raises(ValueError, match="n_step"):
        SACConfig(n_step=3)  # credit "every" has nothing to bootstrap
    with pytest.raises(ValueError, match="n_step"):
        SACConfig(credit="last", n_step=0)
    with pytest.raises(ValueError, match="unknown credit 'Last'"):  # not taken for "last"
        transitions([(0.0,)], [0], (1.0,), 1.0, "Last", n_step=1, gamma=0.99)


def test_greedy_does_not_learn_or_store() -> None:
    m = small(greedy=True)
    play(m, 0)
    assert m.episodes_done == 0 and m.replay is not None and len(m.replay) == 0


def test_first_choice_keeps_the_policys_first_decision_all_episode() -> None:
    """The same nets: its first decision is the greedy one, every later one repeats it, where
    the plain greedy policy would switch on some of these observations."""
    torch.manual_seed(0)
    free, frozen = small(greedy=True), small(greedy=True, first_choice=True)
    play(free, 0)
    with torch.no_grad():  # an actor that is not ~uniform, as a trained one is not
        for p in free.nets.actor.parameters():
            p.normal_()
    frozen._build(OBS_DIM, HELLO.drivers)
    frozen.nets.load_state_dict(free.nets.state_dict())
    switching = None
    for ep in range(40):
        obs = [event(ep, k, value=(-1) ** k * 20.0 * (ep + 1)).obs for k in range(4)]
        greedy = [free.act(o, greedy=True) for o in obs]
        frozen.episode_start(HELLO, event(ep, 0))
        got = [
            frozen.decide(Decision(HELLO, event(ep, k, value=(-1) ** k * 20.0 * (ep + 1))))
            for k in range(4)
        ]
        frozen.episode_end(HELLO, event(ep, 4, terminal=True), 1.0)
        assert got == [HELLO.drivers[greedy[0]]] * 4
        switching = switching or len(set(greedy)) > 1
    assert switching, "no observation made the greedy policy switch: the test shows nothing"
    with pytest.raises(ValueError, match="needs greedy"):
        small(first_choice=True)


def test_dropped_and_partial_episodes_are_not_learned() -> None:
    m = small()
    m.episode_start(HELLO, event(0, 0))
    m.decide(Decision(HELLO, event(0, 0)))
    m.episode_dropped("sim0", 0, "gone")
    m.decide(Decision(HELLO, event(1, 2)))  # joined mid-episode
    m.episode_end(HELLO, event(1, 3, terminal=True), 1.0)
    assert m.episodes_done == 0 and len(m.replay) == 0


def test_config_from_toml_and_unknown_keys(tmp_path: Path) -> None:
    path = tmp_path / "sac.toml"
    path.write_text('[sac]\nhidden = 16\ncredit = "last"\ntau = 0.1\n')
    cfg = SACConfig.from_toml(path)
    assert (cfg.hidden, cfg.credit, cfg.tau) == (16, "last", 0.1)
    assert SACManager(config=path, tau=0.2).cfg.tau == 0.2
    with pytest.raises(ValueError, match="unknown SAC setting"):
        SACConfig.from_dict({"hiden": 3})
    with pytest.raises(ValueError, match="credit"):
        SACConfig(credit="both")


def test_load_manager_builds_it_from_a_manager_config(tmp_path: Path) -> None:
    """What ``manager-agent --manager sac --manager-config f.toml`` does: top-level keys (and
    the ``[sac]`` table) become keyword arguments."""
    m = load_manager("sac", seed=5, solo_episodes=1)
    assert isinstance(m, SACManager) and m.seed == 5 and m.cfg.solo_episodes == 1
    text = f'log_path = "{tmp_path / "log.jsonl"}"\ngreedy = true\n[sac]\nhidden = 12\n'
    m = load_manager("sac", seed=1, **tomllib.loads(text))
    assert isinstance(m, SACManager) and m.greedy and m.cfg.hidden == 12
    m.close()


def test_checkpoint_round_trip(tmp_path: Path) -> None:
    m = small(updates_per_episode=3)
    for ep in range(6):
        play(m, ep, reward=1.0 if ep % 2 else -0.5)
    path = tmp_path / "ckpt" / "sac.pt"
    m.save(path)
    m2 = SACManager(checkpoint=path)
    assert m2.cfg == m.cfg and m2.drivers == m.drivers
    assert (m2.episodes_done, m2.updates) == (m.episodes_done, m.updates)
    for name in ("actor", "q1", "q2", "q1_targ", "q2_targ"):
        a, b = getattr(m.nets, name).state_dict(), getattr(m2.nets, name).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    assert m2.nets.alpha == m.nets.alpha
    s1, s2 = m.nets.critic_opt.state_dict(), m2.nets.critic_opt.state_dict()
    assert all(
        torch.equal(s1["state"][k]["exp_avg"], s2["state"][k]["exp_avg"]) for k in s1["state"]
    )
    assert m2.replay.config() == m.replay.config()
    obs = (0.1, 0.2, 0.3, 0.4)
    assert m2.act(obs, greedy=True) == m.act(obs, greedy=True)
    # resuming continues the schedule and training
    play(m2, 100)
    assert m2.updates == m.updates + 3


def test_close_saves_when_asked(tmp_path: Path) -> None:
    path = tmp_path / "final.pt"
    m = small(save_path=path)
    play(m, 0)
    m.close()
    assert path.exists()
    torch.load(path, weights_only=True)


def test_mismatched_hello_is_refused() -> None:
    m = small()
    play(m, 0)
    other = make_hello(
        "sim1",
        team="t",
        drivers=("a", "b"),
        tasks=("left",),
        obs_names=("x",) * OBS_DIM,
        obs_units=("1",) * OBS_DIM,
    )
    with pytest.raises(ValueError, match=r"has drivers \['a', 'b'\]; this manager's are"):
        m.episode_start(other, event(1, 0))


def _like(**changes) -> Hello:
    """HELLO with some fields changed."""
    fields = {f: getattr(HELLO, f) for f in ("team", "drivers", "tasks", "obs_names", "obs_units")}
    return make_hello("sim0", **{**fields, **changes})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"obs_names": ("o0", "o1", "o2", "z")}, r"observation lacks 'o3' against"),
        ({"obs_names": ("o0", "o1", "o3", "o2")}, "the same entries in another order"),
        (
            {"obs_names": (*HELLO.obs_names, "detects.ai.car1"), "obs_units": ("1",) * 5},
            r"observation adds 'detects.ai.car1' against",
        ),
        ({"asking_rule": "periodic"}, r"asks under rule 'periodic'; this manager learns under"),
        (
            {"obs_units": ("1", "1", "0: always 0 here", "1")},
            r"entry 'o2' has unit '0: always 0 here'; this manager's network learned it as '1'",
        ),
    ],
)
def test_a_hello_unlike_the_one_the_nets_were_built_for_is_refused(
    tmp_path: Path, changes: dict, message: str
) -> None:
    """By names and rule, not only by length: also after a checkpoint round trip (format 4
    keeps the hello's obs_names and asking_rule); a greedy evaluation may use another rule."""
    m = small()
    play(m, 0)
    m.save(tmp_path / "m.pt")
    for manager in (m, SACManager(checkpoint=tmp_path / "m.pt")):
        with pytest.raises(ValueError, match=message):
            manager.episode_start(_like(**changes), event(1, 0))
    greedy = SACManager(checkpoint=tmp_path / "m.pt", greedy=True)
    play(greedy, 1, hello=_like(asking_rule="periodic"))  # evaluation under another rule


def test_an_older_checkpoint_adopts_the_first_hello(tmp_path: Path) -> None:
    """A format-3 file holds no obs_names: only the length is checked, then the first hello's
    layout is what later hellos must match (and what a new save keeps)."""
    m = small()
    play(m, 0)
    st = m.state()
    del st["obs_names"], st["obs_units"], st["asking_rule"]
    torch.save({**st, "format": 3}, tmp_path / "old.pt")
    old = SACManager(checkpoint=tmp_path / "old.pt")
    play(old, 1)
    assert old.state()["obs_names"] == list(HELLO.obs_names)
    with pytest.raises(ValueError, match="observation lacks 'o3'"):
        old.episode_start(_like(obs_names=("o0", "o1", "o2", "z")), event(2, 0))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sac": {"actor_lr": "fast"}}, "SAC setting actor_lr must be a number > 0, got 'fast'"),
        ({"sac": {"hidden": 2.5}}, "SAC setting hidden must be an integer >= 1, got 2.5"),
        ({"batch_size": 0}, "SAC setting batch_size must be an integer >= 1"),
        ({"tau": 1.5}, r"SAC setting tau must be a number in \(0, 1\]"),
        ({"autotune": "no"}, "SAC setting autotune must be true or false"),
        ({"sac": 5}, r"\[sac\] must be a table"),
        ({"greedy": "yes"}, "greedy must be true or false"),
    ],
)
def test_a_bad_setting_is_one_clear_error_naming_it(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SACManager(**kwargs)


def test_an_integer_for_a_float_setting_is_that_float():
    assert SACManager(sac={"actor_lr": 1}).cfg.actor_lr == 1.0


def test_a_missing_or_foreign_checkpoint_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"checkpoint .*missing\.pt: No such file"):
        SACManager(checkpoint=tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a SAC checkpoint"):
        SACManager(checkpoint=junk)


def test_a_setting_a_manager_does_not_take_is_an_error_not_ignored():
    spec = "manager_agent.examples.my_manager:CautiousManager"
    assert load_manager(spec, seed=3, careful="human").careful == "human"  # no seed: dropped
    with pytest.raises(ValueError, match=r"takes no setting\(s\) \['carefull'\]; it takes: \["):
        load_manager(spec, seed=3, carefull="human")
    with pytest.raises(ValueError, match=r"manager 'random' takes no setting\(s\) \['sede'\]"):
        load_manager("random", seed=0, sede=3)

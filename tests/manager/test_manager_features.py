"""The manager's own detection features against the simulator's perception.

The features are computed from the hello and the events alone (manager_agent never imports the
simulator); this test may import both, and holds them to the simulator's own detection
probability of every (driver, car) pair at every decision point, and their mean to the
frequency of the simulator's detections (the ``detects.*`` entries of observe_detections).
"""

from __future__ import annotations

import math

import pytest
import torch

from manager_agent.features import make_features
from manager_agent.features.detection import expected_detection
from manager_agent.features.layout import unit_scale
from sim_server import wire
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.perception import make_context
from sim_server.perception.carview import CarView
from sim_server.perception.features import context_features
from sim_server.teams import load_team

SEEDS = range(1_000_000, 1_000_006)  # validation seeds


def _points(team_name: str, tasks=("left", "right", "straight"), seeds=SEEDS):
    """(hello, obs, episode) at every decision point of solo-human episodes."""
    team = load_team(team_name)
    scenario = Scenario(load_scenario(None))
    hello = wire.hello_for("t", team, scenario, "periodic", observe_detections=True)
    for task in tasks:
        for seed in seeds:
            ep = Episode(scenario, team, task, seed, "periodic", observe_detections=True)
            while True:
                point = ep.next_point()
                yield hello, point.obs, ep
                if point.terminal:
                    break
                ep.delegate(team.drivers[0].name)


def test_unit_scales_are_read_from_the_units():
    assert unit_scale("m/50: distance") == 50.0
    assert unit_scale("(m/s)/9.5: speed") == 9.5
    assert unit_scale("1/764.8: colour distance") == 764.8
    assert unit_scale("bool: a flag") == 1.0
    assert unit_scale("deg/180: an angle") == 180.0


@pytest.mark.parametrize("team_name", ["night_colorblind_paper", "night1_fog1"])
def test_expected_detection_is_the_simulators_probability(team_name):
    """At every decision point, for every driver and car, the feature equals the context's
    own detection_probability (the team car's view of the car), to the precision of the units' scales."""
    checked = 0
    for hello, obs, ep in _points(team_name, seeds=SEEDS[:3]):
        feats = make_features("detection", hello.drivers, hello.obs_names, hello.obs_units)
        extra = feats(obs)[feats.obs_dim :]
        views = ep._views()
        for i, driver in enumerate(ep.team.drivers):
            for k, car in enumerate(ep.cars[1:], 1):
                got = extra[i * (len(ep.cars) - 1) + (k - 1)]
                if not ep.is_active(car.id):
                    assert got == 0.0
                    continue
                dx, dy = views[car.id].x - views[0].x, views[car.id].y - views[0].y
                if math.hypot(dx, dy) >= 50.0:  # clipped in the obs: only p = 0 is exact
                    continue
                want = driver.context.detection_probability(views[0], views[car.id])
                # 1e-4: the unit string rounds the colour scale (1/764.8 for REDMEAN_MAX = 764.83)
                assert got == pytest.approx(want, abs=1e-4), (driver.name, k, ep.step_count)
                checked += 1
    assert checked > 50


def test_expected_detection_matches_the_detection_frequency():
    """Mean expected detection over many points equals the share of points at which the
    simulator's driver detected the car (observe_detections), within a binomial interval."""
    sums: dict[str, list[float]] = {}
    for hello, obs, _ep in _points("night_colorblind_paper"):
        feats = make_features("detection", hello.drivers, hello.obs_names, hello.obs_units)
        lay = feats.layout
        extra = feats(obs)[feats.obs_dim :]
        for i, d in enumerate(hello.drivers):
            for k in range(1, len(lay.cars) + 1):
                if obs[lay.cars[k - 1]["present"].index] < 0.5:
                    continue
                p = extra[i * len(lay.cars) + (k - 1)]
                if not 0.02 < p < 0.98:
                    continue  # certain either way: nothing to check by frequency
                seen = lay.detects[(d, k)].read(obs)
                acc = sums.setdefault(d, [0.0, 0.0, 0.0])
                acc[0] += p
                acc[1] += seen
                acc[2] += 1
    for d, (p_sum, seen, n) in sums.items():
        assert n >= 30, d
        # glances hold the draw over steps, so points of one glance are not independent: the
        # binomial sd times sqrt(2) (measured: ai 104 seen vs 100.4 expected of 535 points,
        # human 123 vs 143.9 of 466)
        sd = math.sqrt(2 * p_sum * (1 - p_sum / n))
        assert abs(seen - p_sum) <= 3 * sd, (d, seen, p_sum, n)


@pytest.mark.parametrize(
    "spec",
    [
        {"kind": "none"},
        {"kind": "fog", "x_tau": 30.0, "y_tau": 0.4},
        {"kind": "night", "x_tau": 20.0, "y_tau": 0.1, "headlight_half_angle_deg": 6.0},
        {"kind": "color_blind", "blind_color": [200, 30, 30], "p0": 0.6},
        {"kind": "distracted", "full": True},
    ],
)
def test_expected_detection_from_context_features_alone(spec):
    """From the wire's context features (in their units) to the context's probability, on a
    grid of positions and colours; every built-in kind but partial distraction is exact."""
    from sim_server.perception.features import CONTEXT_FEATURE_NAMES, CONTEXT_FEATURE_UNITS

    ctx = make_context(spec)
    raw = dict(zip(CONTEXT_FEATURE_NAMES, context_features(ctx), strict=True))
    feats = {k: v * unit_scale(CONTEXT_FEATURE_UNITS[k]) for k, v in raw.items()}
    me = CarView(3.0, -2.0, 0.7, id=0)
    for ahead in (-30.0, 0.5, 8.0, 20.0, 29.0, 45.0):
        for left in (-20.0, 0.0, 0.4, 2.0, 15.0):
            for color in ((200, 30, 30), (185, 40, 25), (30, 30, 200)):
                x = me.x + ahead * math.cos(me.heading) - left * math.sin(me.heading)
                y = me.y + ahead * math.sin(me.heading) + left * math.cos(me.heading)
                other = CarView(x, y, 0.0, color=color, id=1)
                want = ctx.detection_probability(me, other)
                got = expected_detection(feats, ahead, left, color)
                assert got == pytest.approx(want, abs=1e-3), (ahead, left, color)


def test_a_hello_without_the_entries_is_one_error():
    with pytest.raises(ValueError, match=r"car1\.rel_x"):
        make_features("detection", ("a",), ("car1.present",), ("bool: x",))
    with pytest.raises(ValueError, match="unknown features"):
        make_features("what", ("a",), (), ())


def test_a_hello_with_some_detections_or_cars_out_of_order_is_one_error():
    """Detections come for every driver and car or for none; cars are numbered 1..K (the
    features index them by position); the contexts must be estimated, not zeroed: a hello
    otherwise fails at once, not at an event (nor computes zeros without a word)."""
    hello = next(_points("night1_colorblind1", seeds=SEEDS[:1]))[0]
    names, units = list(hello.obs_names), list(hello.obs_units)
    i = names.index("detects.ai.car1")
    with pytest.raises(ValueError, match=r"need obs entry 'detects.ai.car1'"):
        make_features("detection", hello.drivers, names[:i] + names[i + 1 :], units[:-1])
    ablated = wire.hello_for(
        "t", load_team("night1_colorblind1"), Scenario(load_scenario(None)), observe_contexts=False
    )
    with pytest.raises(ValueError, match=r"context.human.\* is zeroed \(the simulator runs"):
        make_features("detection", ablated.drivers, ablated.obs_names, ablated.obs_units)
    renamed = [n.replace("car2.", "car3.") for n in names]
    with pytest.raises(ValueError, match=r"cars numbered 1..2; the hello has \[1, 3\]"):
        make_features("detection", hello.drivers, renamed, units)


def _sac_run(tmp_path, **kw):
    """A tiny SAC manager trained in-process on the paper-calibrated team, detections observed."""
    from experiments.train_inprocess import Rules, train
    from manager_agent.policies.sac_manager import SACManager

    small = {"solo_episodes": 1, "random_episodes": 1, "hidden": 16, "batch_size": 8}
    m = SACManager(seed=3, updates_per_episode=2, **{**small, **kw})
    team = load_team("night_colorblind_paper")
    train(m, team, Scenario(), 5, rules=Rules("periodic", True))
    return m, team


def test_sac_with_detection_features_trains_saves_and_reloads(tmp_path):
    """The network takes the obs and the features; the checkpoint (format 4) records both
    lengths, and a greedy reload rebuilds the features from the hello and acts the same."""
    from experiments.train_inprocess import Rules, evaluate, hello_for
    from manager_agent.policies.sac_manager import SACManager

    m, team = _sac_run(tmp_path, features="detection")
    hello = hello_for(team, Scenario(), Rules("periodic", True))
    assert m.nets.input_dim == len(hello.obs_names) + len(m.features.extra_names)
    m.save(tmp_path / "m.pt")
    st = torch.load(tmp_path / "m.pt", weights_only=True)
    assert (st["format"], st["obs_dim"], st["input_dim"]) == (4, m.obs_dim, m.nets.input_dim)
    g = SACManager(checkpoint=tmp_path / "m.pt", greedy=True)
    seeds = [("left", 1_000_000), ("straight", 1_000_001)]
    rules = Rules("periodic", True)
    assert evaluate(g, team, Scenario(), seeds, rules) == evaluate(
        m, team, Scenario(), seeds, rules
    )
    # another features setting on resume is refused in one line
    with pytest.raises(ValueError, match="features = 'detection' \\(given 'none'\\)"):
        SACManager(checkpoint=tmp_path / "m.pt", features="none")


def test_an_older_checkpoint_takes_no_layout_from_a_hello_it_refuses(tmp_path):
    """A format-3 file keeps no hello: the first hello whose features fit is the layout, not
    a first one that its features refused (which would then lock out every right hello)."""
    from experiments.train_inprocess import Rules, hello_for
    from manager_agent.policies.sac_manager import SACManager
    from protocol import make_hello

    m, team = _sac_run(tmp_path, features="detection")
    st = m.state()
    for key in ("obs_names", "obs_units", "asking_rule"):
        del st[key]
    torch.save({**st, "format": 3}, tmp_path / "old.pt")
    old = SACManager(checkpoint=tmp_path / "old.pt", greedy=True)
    right = hello_for(team, Scenario(), Rules("periodic", True))
    names, units = list(right.obs_names), list(right.obs_units)
    i = names.index("detects.ai.car1")
    names[i] = "detects.ai.carX"  # same length, a detection entry the features cannot find
    wrong = make_hello(
        "t",
        team=team.name,
        drivers=right.drivers,
        tasks=right.tasks,
        obs_names=names,
        obs_units=units,
        asking_rule="periodic",
    )
    with pytest.raises(ValueError, match=r"need obs entry 'detects\.ai\.car1'"):
        old._ensure(wrong)
    assert old.built == {}
    old._ensure(right)
    assert old.built["obs_names"] == list(right.obs_names)


def test_a_format_2_checkpoint_still_loads(tmp_path):
    """Format 2 (before ``features``): its network's input is the obs; it loads and plays."""
    from experiments.train_inprocess import Rules, evaluate
    from manager_agent.policies.sac_manager import SACManager

    m, team = _sac_run(tmp_path)
    st = m.state()
    del st["input_dim"], st["config"]["features"]
    st["format"] = 2
    torch.save(st, tmp_path / "old.pt")
    g = SACManager(checkpoint=tmp_path / "old.pt", greedy=True)
    assert g.cfg.features == "none"
    seeds = [("right", 1_000_002)]
    rules = Rules("periodic", True)
    assert evaluate(g, team, Scenario(), seeds, rules) == evaluate(
        m, team, Scenario(), seeds, rules
    )


def test_train_inprocess_writes_the_held_out_outcomes(tmp_path):
    """--goals-out: the seeds, the manager's and each solo driver's outcomes, paired."""
    import json

    from experiments.train_inprocess import main, solo_goals

    out = tmp_path / "goals.json"
    args = ["--team", "night1_colorblind1", "--solo", "1", "--random", "1", "--learn", "1"]
    assert main([*args, "--test-per-task", "2", "--goals-out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["seeds"]) == len(data["manager"]) == 6
    assert set(data["solo"]) == {"human", "ai"}
    seeds = [tuple(s) for s in data["seeds"]]
    team = load_team("night1_colorblind1")
    assert data["solo"]["ai"] == solo_goals(team, Scenario(), "ai", seeds)
    assert data["config"]["features"] == "none" and data["training_episodes"] == 4


def test_forecast_is_the_simulators_probability_along_the_extrapolated_motion():
    """ "forecast": for the key car, 1 - prod over the horizon of (1 - p) at the positions both
    cars reach at constant velocity (the team car keeping its heading), p the context's own."""
    from manager_agent.features.detection import HORIZON_S

    checked = 0
    for hello, obs, ep in _points("night_colorblind_paper", seeds=SEEDS[:2]):
        feats = make_features("forecast", hello.drivers, hello.obs_names, hello.obs_units)
        x = dict(zip(feats.extra_names, feats(obs)[feats.obs_dim :], strict=True))
        if x["key.present"] < 0.5:
            continue
        lay = feats.layout
        dist = {k: obs[c["distance"].index] for k, c in enumerate(lay.cars, 1)}
        key = min(
            (k for k, c in enumerate(lay.cars, 1) if ep.is_active(ep.cars[k].id)),
            key=lambda k: dist[k] if dist[k] < 1.0 else 9.0,
        )
        views = ep._views()
        me, car = views[0], views[ep.cars[key].id]
        if math.hypot(car.x - me.x, car.y - me.y) >= 50.0:
            continue
        v0, vk = ep.cars[0].v, ep.cars[key].v
        for driver in ep.team.drivers:
            miss = 1.0
            for t in HORIZON_S:
                a = CarView(
                    me.x + v0 * t * math.cos(me.heading),
                    me.y + v0 * t * math.sin(me.heading),
                    me.heading,
                    id=0,
                )
                b = CarView(
                    car.x + vk * t * math.cos(car.heading),
                    car.y + vk * t * math.sin(car.heading),
                    car.heading,
                    color=car.color,
                    id=car.id,
                )
                miss *= 1.0 - driver.context.detection_probability(a, b)
            got = x[f"key.forecast.{driver.name}"]
            assert got == pytest.approx(1.0 - miss, abs=2e-3), (driver.name, ep.step_count)
            checked += 1
    assert checked > 20

"""The context registry, config round trips, and the manager's fixed-length features."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

import sim_server.perception
from sim_server.perception import (
    BUILTIN_KINDS,
    CONTEXT_FEATURE_NAMES,
    SEVERITY_FEATURE_NAMES,
    CarView,
    Context,
    NightContext,
    context_features,
    context_kinds,
    context_parameters,
    make_context,
    register_context,
)
from sim_server.perception import registry as registry_module

BUILTIN_SPECS = [
    {"kind": "none"},
    {"kind": "night", "x_tau": 20, "y_tau": 0.3},
    {"kind": "fog", "x_tau": 25, "y_tau": 0.4, "sensing_radius": 60},
    {"kind": "distracted", "full": True},
    {"kind": "distracted", "masks": [[30, 150], {"start_deg": 150, "end_deg": 210, "r_max": 20}]},
    {"kind": "color_blind", "blind_color": [200, 30, 30], "p0": 0.25},
]


@pytest.fixture
def scratch_registry(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Kinds registered in a test disappear after it."""
    monkeypatch.setattr(registry_module, "_REGISTRY", dict(registry_module._REGISTRY))
    yield


def register_rain() -> type[Context]:
    """The package docstring's example, run as written (a reader copies it: it must work)."""
    doc = sim_server.perception.__doc__ or ""
    block = doc.split("Adding a context", 1)[1].split("::\n", 1)[1]
    lines = []
    for line in block.splitlines():
        if line and not line.startswith("    "):
            break  # the end of the literal block
        lines.append(line)
    namespace: dict[str, object] = {}
    exec(textwrap.dedent("\n".join(lines)), namespace)  # registers "rain"
    rain = namespace["RainContext"]
    assert isinstance(rain, type) and issubclass(rain, Context)
    return rain


def test_builtin_kinds_registered() -> None:
    assert set(BUILTIN_KINDS) <= set(context_kinds())
    assert context_parameters("night") == (
        "sensing_radius",
        "x_tau",
        "y_tau",
        "headlight_range",
        "headlight_half_angle_deg",
    )


@pytest.mark.parametrize("spec", BUILTIN_SPECS, ids=lambda s: s["kind"])
def test_config_round_trip(spec: dict) -> None:
    ctx = make_context(spec)
    assert ctx.kind == spec["kind"]
    again = make_context(ctx.to_spec())
    assert again == ctx and type(again) is type(ctx)


def test_make_context_conveniences() -> None:
    assert make_context("fog") == make_context({"kind": "fog"})
    assert make_context("color-blind") == make_context({"kind": "color_blind"})
    ctx = NightContext()
    assert make_context(ctx) is ctx
    assert make_context({"kind": "night", "x_tau": 20, "y_tau": 0.3}).tau == pytest.approx(
        -20 / math.log(0.3)
    )


def test_unknown_kind_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match="unknown perception context kind 'rainy'") as info:
        make_context({"kind": "rainy"})
    for kind in BUILTIN_KINDS:
        assert kind in str(info.value)
    with pytest.raises(ValueError, match=r"has no 'kind'.*known kinds: color_blind"):
        make_context({"x_tau": 3})
    with pytest.raises(ValueError, match="must be a dict"):
        make_context(42)  # type: ignore[arg-type]


def test_unknown_parameter_names_the_accepted_ones() -> None:
    with pytest.raises(ValueError, match=r"night: unknown parameter.s. x_tua; accepted: ") as info:
        make_context({"kind": "night", "x_tua": 20})
    assert "y_tau" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ValueError, match="unknown parameter"):
        make_context({"kind": "fog", "tau": 10})  # derived, not a parameter


def test_register_errors(scratch_registry: None) -> None:
    register_rain()
    with pytest.raises(ValueError, match="already registered"):

        @register_context("night")
        @dataclass(frozen=True, kw_only=True)
        class OtherNight(Context):
            def detection_probability(self, observer: CarView, target: CarView) -> float:
                return 1.0

    with pytest.raises(TypeError, match="needs a Context subclass"):
        register_context("thing")(int)  # type: ignore[type-var]
    with pytest.raises(ValueError, match="identifier"):
        register_context("two words")


def test_user_registered_context(scratch_registry: None) -> None:
    rain_cls = register_rain()
    assert "rain" in context_kinds()
    ctx = make_context({"kind": "rain", "p_far": 0.4})
    assert isinstance(ctx, rain_cls) and ctx.kind == "rain"
    me, other = CarView(0, 0, 0), CarView(25, 0, 0, id=1)
    assert ctx.detection_probability(me, other) == pytest.approx(0.7)
    with pytest.raises(ValueError, match=r"rain: p_far must be in \[0.0, 1.0\]"):
        make_context({"kind": "rain", "p_far": 2})
    features = context_features(ctx)
    assert len(features) == len(CONTEXT_FEATURE_NAMES)
    named = dict(zip(CONTEXT_FEATURE_NAMES, features, strict=True))
    assert named["kind_other"] == 1.0 and named["decay_tau"] == 0.4
    assert make_context(ctx.to_spec()) == ctx
    # A second registration of the same class (a reloaded module) is allowed.
    register_context("rain")(rain_cls)


def test_user_context_with_required_parameter(scratch_registry: None) -> None:
    @register_context("tunnel")
    @dataclass(frozen=True, kw_only=True)
    class Tunnel(Context):
        length: float

        def detection_probability(self, observer: CarView, target: CarView) -> float:
            return 1.0

    with pytest.raises(ValueError, match=r"tunnel: .*length"):
        make_context({"kind": "tunnel"})
    assert make_context({"kind": "tunnel", "length": 3}).length == 3


def test_feature_names() -> None:
    assert len(set(CONTEXT_FEATURE_NAMES)) == len(CONTEXT_FEATURE_NAMES)
    assert CONTEXT_FEATURE_NAMES[: len(BUILTIN_KINDS) + 1] == (
        "kind_none",
        "kind_night",
        "kind_fog",
        "kind_distracted",
        "kind_color_blind",
        "kind_other",
    )
    assert CONTEXT_FEATURE_NAMES[len(BUILTIN_KINDS) + 1 :] == SEVERITY_FEATURE_NAMES


@pytest.mark.parametrize("spec", BUILTIN_SPECS, ids=lambda s: s["kind"])
def test_features_fixed_length_one_hot_and_scaled(spec: dict) -> None:
    features = context_features(make_context(spec))
    assert len(features) == len(CONTEXT_FEATURE_NAMES)
    named = dict(zip(CONTEXT_FEATURE_NAMES, features, strict=True))
    assert named[f"kind_{spec['kind']}"] == 1.0
    assert sum(features[: len(BUILTIN_KINDS) + 1]) == 1.0
    assert all(0.0 <= f <= 1.0 for f in features)


def test_features_carry_the_severity() -> None:
    def named(spec: dict) -> dict[str, float]:
        return dict(zip(CONTEXT_FEATURE_NAMES, context_features(make_context(spec)), strict=True))

    none = named({"kind": "none"})
    assert none["decay_tau"] == 1.0 and none["sensing_radius"] == 0.5
    dark = named({"kind": "night", "y_tau": 0.3})
    darker = named({"kind": "night", "y_tau": 0.3**1.05})
    assert darker["decay_tau"] < dark["decay_tau"] < 1.0
    assert dark["headlight_range"] == pytest.approx(30 / 50)
    assert dark["headlight_half_angle"] == pytest.approx(20 / 180)
    fog = named({"kind": "fog"})
    assert fog["headlight_range"] == 0.0
    left = named({"kind": "distracted", "masks": [[45, 135]]})
    assert left["masked_left"] == pytest.approx(1.0, abs=1e-3)
    assert left["masked_front"] == left["masked_rear"] == left["masked_right"] == 0.0
    full = named({"kind": "distracted", "full": True})
    assert [full[f"masked_{q}"] for q in ("front", "left", "rear", "right")] == [1.0] * 4
    blind = named({"kind": "color_blind", "blind_color": [255, 0, 51], "p0": 0.25})
    assert (blind["blind_r"], blind["blind_g"], blind["blind_b"]) == (1.0, 0.0, 0.2)
    assert blind["color_miss_p0"] == 0.25 and 0.0 < blind["color_d0"] < 1.0


def test_describe_with_unknown_feature_is_an_error(scratch_registry: None) -> None:
    @register_context("typo")
    @dataclass(frozen=True, kw_only=True)
    class Typo(Context):
        def detection_probability(self, observer: CarView, target: CarView) -> float:
            return 1.0

        def describe(self) -> dict[str, float]:
            return {"decay_tua": 0.3}

    with pytest.raises(ValueError, match=r"typo: describe.. returned unknown feature.s. decay_tua"):
        context_features(make_context("typo"))

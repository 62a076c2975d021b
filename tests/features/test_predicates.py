"""The predicate catalogue: its declarations, its signs, the vectorised torch layer (values,
gradients, clamping, ensemble members) and the ONNX export of that layer."""

from __future__ import annotations

import json
import math
import random
import warnings
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import PredicatesConfig, load_config
from features import predicates as P
from features.catalogue import NUM_SIGNALS, SIGNAL_INDEX, SIGNAL_NAMES
from features.predicates.layer import PredicateLayer

REPO = Path(__file__).resolve().parents[2]
PAIRS = [pytest.param(p, id=p.name) for p in P.CATALOGUE]


def _signals(*rows: dict[str, float], order: tuple[str, ...] = SIGNAL_NAMES) -> torch.Tensor:
    """[1, len(rows), S]: the given channel values, 0 elsewhere."""
    out = torch.zeros(1, len(rows), len(order))
    for t, values in enumerate(rows):
        for name, v in values.items():
            out[0, t, order.index(name)] = v
    return out


def _value(name: str, **signals: float) -> float:
    """A predicate's value at init θ, through the layer."""
    return PredicateLayer([name])(_signals(signals))[0, 0, 0].item()


_FULL: dict[str, PredicateLayer] = {}


def _full_layer() -> PredicateLayer:
    if "all" not in _FULL:
        _FULL["all"] = PredicateLayer(P.NAMES)
    return _FULL["all"]


# ------------------------------------------------------------------------------ declarations
def test_counts_kinds_and_categories() -> None:
    assert len(P.ACTIONS) == 21 and len(P.CONDITIONS) == 63 and len(P.CATALOGUE) == 84
    assert P.CATALOGUE == P.ACTIONS + P.CONDITIONS  # actions first
    assert all(p.kind == "action" for p in P.ACTIONS)
    assert all(p.kind == "condition" for p in P.CONDITIONS)
    assert len(set(P.NAMES)) == 84
    assert {p.category for p in P.CATALOGUE} == set(P.CATEGORIES)
    assert {p.category for p in P.ACTIONS} == set(P.CATEGORIES)


def test_every_signal_exists_and_every_theta_range_holds_its_init() -> None:
    for p in P.CATALOGUE:
        assert p.signals and set(p.signals) <= set(SIGNAL_INDEX), p.name
        assert p.scale > 0 and p.description and p.formula, p.name
        for th in p.thetas:
            assert th.lo < th.hi and th.lo <= th.init <= th.hi, (p.name, th)
            assert th.unit, (p.name, th)


def test_manifest_entries_are_json_ready() -> None:
    entries = json.loads(json.dumps(P.manifest_entries()))
    assert [e["name"] for e in entries] == list(P.NAMES)
    ttc = entries[P.NAMES.index("SafeTTC")]
    assert ttc == {
        "name": "SafeTTC", "kind": "action", "category": "safety", "signals": ["ttc"],
        "formula": "ttc ≥ θ_ttc", "description": ttc["description"],
        "thetas": [{"name": "ttc", "init": 3.0, "range": [1.0, 5.0], "unit": "s"}], "scale": 1.0,
    }


def test_formulas_read_as_the_paper_writes_them() -> None:
    assert P.get("InDrivable").formula == "drivable_margin ≥ −θ_margin"
    assert P.get("Comfortable").formula == (
        "accel_lon ≤ θ_forward ∧ accel_lon ≥ −θ_backward ∧ accel_lat ≤ θ_left ∧ "
        "accel_lat ≥ −θ_right")
    assert P.get("Cruise").formula == "|accel_lon| ≤ θ_accel ∧ speed ≥ 1"
    assert P.get("ChangeLaneLeft").formula == "lateral_from_start_lane ≥ θ_fraction·lane_width"
    assert P.get("CanStop").formula == (
        "stop_line_ahead ≥ speed²/(2·θ_decel) ∨ stop_line_ahead ≥ 99")
    assert P.get("CanStart").formula == "lead_gap ≥ θ_gap ∧ ¬light_red"
    assert P.get("TrafficLightRed").formula == "light_red"
    assert P.get("SafeTTC").render({"ttc": 2.5}) == "ttc ≥ 2.5"


def test_select_and_get_report_unknown_names() -> None:
    assert [p.name for p in P.select(["Stop", "SafeTTC"])] == ["Stop", "SafeTTC"]
    with pytest.raises(P.UnknownPredicateError) as err:
        P.select(["SafeTTC", "SafeTCC", "Flying"])
    message = str(err.value)
    assert "['SafeTCC', 'Flying']" in message and "did you mean ['SafeTTC']" in message
    with pytest.raises(P.UnknownPredicateError, match="'Nope'"):
        P.get("Nope")


def test_a_bad_declaration_is_refused() -> None:
    with pytest.raises(P.PredicateDefinitionError, match="outside"):
        P._p("Bad", P.ACT, "safety", 1.0, P.ge("ttc", "t"), [P.th("t", 9.0, 1.0, 5.0, "s")],
             {"ttc": 1.0}, {"ttc": 0.0}, "θ init outside its range")
    with pytest.raises(P.PredicateDefinitionError, match="does not define"):
        P._p("Bad", P.ACT, "safety", 1.0, P.ge("warp"), [], {"warp": 1.0}, {"warp": 0.0}, "?")


# ------------------------------------------------------------------------------ signs and values
@pytest.mark.parametrize("pred", PAIRS)
def test_documented_examples_have_the_right_sign(pred: P.Predicate) -> None:
    """Each predicate holds on its true example and fails on its false one (at init θ), in the
    reference and in the layer: this is what catches sign errors."""
    ref_true = pred.value({k: torch.tensor(v) for k, v in pred.true_example.items()}).item()
    ref_false = pred.value({k: torch.tensor(v) for k, v in pred.false_example.items()}).item()
    assert ref_true > 0.2 and ref_false < -0.2, (ref_true, ref_false)
    out = PredicateLayer([pred.name])(_signals(pred.true_example, pred.false_example))
    assert out[0, :, 0].tolist() == pytest.approx([ref_true, ref_false], abs=1e-6)


_FREE = {"lead_gap": 100.0, "stop_line_ahead": 100.0, "light_red": 0.0, "stop_sign_ahead": 0.0,
         "vru_in_path": 100.0, "static_in_path": 100.0, "lane_curvature_ahead": 0.0,
         "route_end_ahead": 100.0, "accel_lon": 0.0}  # nothing asks the ego to slow down


@settings(max_examples=60, deadline=None)
@given(speed=st.floats(0.0, 40.0, width=32), limit=st.sampled_from([5.0, 8.94, 13.4, 22.35, 29.06,
                                                                     30.0]))
def test_keeps_pace_holds_at_the_fraction_of_a_known_limit_or_where_it_is_unknown(
        speed: float, limit: float) -> None:
    """KeepsPace on a free road: speed ≥ θ·limit (θ 0.5 at init); the unknown limit's 30 m/s
    cap reads as the 13.4 m/s reference (so neither "G KeepsPace" nor "¬F KeepsPace" passes for
    free), the highest posted US limit below it (65 mph) as itself."""
    v = _value("KeepsPace", speed=speed, speed_limit=limit, **_FREE)
    ref = 13.4 if limit == 30.0 else limit
    if abs(speed - 0.5 * ref) > 1e-3:
        assert (v > 0) == (speed > 0.5 * ref), (speed, limit, v)


@settings(max_examples=60, deadline=None)
@given(speed=st.floats(0.0, 5.0, width=32),
       ahead=st.sampled_from([{"lead_gap": 20.0}, {"stop_line_ahead": 15.0, "light_red": 1.0},
                              {"stop_line_ahead": 30.0, "stop_sign_ahead": 1.0},
                              {"vru_in_path": 10.0}, {"static_in_path": 25.0},
                              {"lane_curvature_ahead": 0.08}, {"route_end_ahead": 5.0}]),
       far=st.sampled_from([{"lead_gap": 60.0}, {"stop_line_ahead": 15.0, "light_red": 0.0},
                            {"stop_line_ahead": 60.0, "light_red": 1.0},
                            {"lane_curvature_ahead": 0.02}]))
def test_keeps_pace_exempts_what_asks_the_ego_to_slow_down(speed: float, ahead: dict,
                                                           far: dict) -> None:
    """A crawl (≤ 5 m/s under a 13.4 m/s limit) keeps pace where a lead, a red light or stop
    sign at the stop line, a VRU or object in the path, a sharp bend or the route's end lies
    within 40 m; not where they are farther, the stop line's light is not red, or the bend is
    gentle."""
    assert _value("KeepsPace", speed=speed, speed_limit=13.4, **{**_FREE, **ahead}) > 0
    assert _value("KeepsPace", speed=speed, speed_limit=13.4, **{**_FREE, **far}) < 0


@settings(max_examples=60, deadline=None)
@given(speed=st.floats(0.0, 5.0, width=32), accel=st.floats(-3.0, 3.0, width=32))
def test_keeps_pace_exempts_a_crawl_that_gains_pace(speed: float, accel: float) -> None:
    """A crawl on a free road keeps pace while it accelerates by ≥ 0.3 m/s² (the
    demonstrations after a turn, a stop or a pull-away), not while it holds or loses speed."""
    v = _value("KeepsPace", speed=speed, speed_limit=13.4, **{**_FREE, "accel_lon": accel})
    if abs(accel - 0.3) > 0.05:
        assert (v > 0) == (accel > 0.3), (speed, accel, v)


def test_known_answers() -> None:
    assert P.get("SafeTTC").theta_init == {"ttc": 3.0}
    assert _value("SafeTTC", ttc=5.0) > 0.5 and _value("SafeTTC", ttc=1.0) < -0.5
    assert _value("InDrivable", drivable_margin=-1.0) < -0.5
    assert _value("InDrivable", drivable_margin=0.5) > 0.5
    assert _value("SpeedLimit", speed_over_limit=3.0) < -0.5
    assert _value("SpeedLimit", speed_over_limit=0.0) > 0.3
    assert _value("Comfortable", accel_lon=-3.0, accel_lat=0.0) < -0.5
    assert _value("Comfortable", accel_lon=0.0, accel_lat=0.0) > 0.3
    assert _value("Stop", speed=0.1) > 0.3 and _value("Stop", speed=1.0) < -0.5
    assert _value("TrafficLightRed", light_red=1.0) > 0.99
    assert _value("TrafficLightRed", light_red=0.0) < -0.99


def test_can_stop_is_smooth_and_safe_at_standstill() -> None:
    layer = PredicateLayer(["CanStop", "CanDecelerateNormal"])
    x = _signals({"stop_line_ahead": 5.0, "speed": 0.0, "lead_gap": 5.0, "lead_rel_speed": 0.0},
                 {"stop_line_ahead": 5.0, "speed": 20.0, "lead_gap": 5.0, "lead_rel_speed": -20.0},
                 {"stop_line_ahead": 100.0, "speed": 30.0, "lead_gap": 100.0,
                  "lead_rel_speed": 5.0})
    out = layer(x)[0]
    assert (out[0] > 0.5).all() and (out[1] < -0.5).all() and (out[2] > 0.5).all()
    out[0].sum().backward()
    assert torch.isfinite(layer.theta_raw.grad).all()
    assert layer.theta_raw.grad.abs().max() == 0  # no braking distance at v = 0


def test_layer_matches_the_reference_definitions() -> None:
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(4, 16, NUM_SIGNALS, generator=gen) * 20
    names = list(P.NAMES)
    random.Random(0).shuffle(names)
    layer = PredicateLayer(names)
    with torch.no_grad():  # some θ away from init
        layer.theta_raw.copy_(layer.theta_lo + torch.rand(len(layer.theta_names), generator=gen)
                              * (layer.theta_hi - layer.theta_lo))
    out = layer(x)
    theta = dict(zip(layer.theta_names, layer.theta, strict=True))
    values = {s: x[..., i] for i, s in enumerate(SIGNAL_NAMES)}
    for j, p in enumerate(layer.predicates):
        ref = p.value(values, {t.name: theta[f"{p.name}.{t.name}"] for t in p.thetas})
        torch.testing.assert_close(out[..., j], ref, atol=1e-5, rtol=1e-5, msg=p.name)


def test_signal_order_is_taken_from_the_caller() -> None:
    order = list(SIGNAL_NAMES)
    random.Random(3).shuffle(order)
    x = torch.randn(2, 5, NUM_SIGNALS) * 10
    perm = [SIGNAL_INDEX[s] for s in order]
    same = PredicateLayer(P.NAMES, signal_names=order)(x[..., perm])
    torch.testing.assert_close(same, _full_layer()(x))
    with pytest.raises(ValueError, match="lacks \\['ttc'\\]"):
        PredicateLayer(["SafeTTC"], signal_names=["speed"])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e4, 1e4, allow_nan=False, width=32), min_size=NUM_SIGNALS,
             max_size=3 * NUM_SIGNALS),
    st.floats(0.0, 1.0),
)
def test_values_are_finite_and_bounded_for_any_finite_signals(values: list[float],
                                                              frac: float) -> None:
    steps = len(values) // NUM_SIGNALS
    x = torch.tensor(values[: steps * NUM_SIGNALS]).reshape(1, steps, NUM_SIGNALS)
    layer = PredicateLayer(P.NAMES)
    with torch.no_grad():
        layer.theta_raw.copy_(layer.theta_lo + frac * (layer.theta_hi - layer.theta_lo))
    out = layer(x)
    assert out.shape == (1, steps, 84)
    assert torch.isfinite(out).all() and out.abs().max() <= 1.0
    out.sum().backward()
    assert torch.isfinite(layer.theta_raw.grad).all()


def test_extreme_signals_saturate_cleanly() -> None:
    x = torch.stack([torch.full((NUM_SIGNALS,), v) for v in (-1e4, -1e2, 0.0, 1e2, 1e4)])
    out = _full_layer()(x[None])
    assert torch.isfinite(out).all() and out.abs().max() <= 1.0


@pytest.mark.parametrize("pred", [pytest.param(p, id=p.name) for p in P.CATALOGUE if p.thetas])
def test_every_theta_gets_a_gradient_on_unsaturated_inputs(pred: P.Predicate) -> None:
    """Inputs scattered around and between the documented examples: each θ is the active,
    unsaturated threshold somewhere, so its gradient is finite and non-zero."""
    gen = torch.Generator().manual_seed(0)
    n = 4096
    lam = torch.rand(n, generator=gen) * 2 - 0.5
    rows = {}
    for s in pred.signals:
        a, b = pred.true_example[s], pred.false_example[s]
        spread = max(abs(a - b), 1.0)
        rows[s] = a + (b - a) * lam + spread * torch.randn(n, generator=gen)
    x = torch.zeros(1, n, NUM_SIGNALS)
    for s, v in rows.items():
        x[0, :, SIGNAL_INDEX[s]] = v
    layer = PredicateLayer([pred.name])
    out = layer(x)
    assert (out.abs() < 0.9).any()
    out.sum().backward()
    grad = layer.theta_raw.grad
    assert torch.isfinite(grad).all()
    assert (grad.abs() > 1e-4).all(), dict(zip(layer.theta_names, grad.tolist(), strict=True))


# ------------------------------------------------------------------------------ θ handling
def test_theta_is_clamped_to_its_range_and_reported_with_units() -> None:
    layer = PredicateLayer(["SafeTTC", "Comfortable", "TrafficLightRed"])
    assert layer.theta_names == ("SafeTTC.ttc", "Comfortable.forward", "Comfortable.backward",
                                 "Comfortable.left", "Comfortable.right")
    x = _signals({"ttc": 4.9}, {"ttc": 5.5})
    with torch.no_grad():
        layer.theta_raw[0] = 42.0  # far above hi = 5 s
    clamped = layer(x)
    with torch.no_grad():
        layer.theta_raw[0] = 5.0
    torch.testing.assert_close(clamped, layer(x))
    assert clamped[0, 0, 0] < 0 < clamped[0, 1, 0]  # 4.9 s < θ = 5 s < 5.5 s
    with torch.no_grad():
        layer.theta_raw[1:] = torch.tensor([-1.0, 2.0, 9.0, 0.5])
    layer.clamp_()
    assert layer.theta_raw.tolist() == pytest.approx([5.0, 0.0, 2.0, 5.0, 0.5])
    thetas = layer.thetas()
    assert thetas["SafeTTC.ttc"] == {"value": 5.0, "unit": "s", "init": 3.0, "range": [1.0, 5.0]}
    assert thetas["Comfortable.left"]["unit"] == "m/s^2"


def test_clamp_passes_gradient_inside_the_range_only() -> None:
    layer = PredicateLayer(["SafeTTC"])
    layer(_signals({"ttc": 3.0})).sum().backward()
    assert layer.theta_raw.grad.item() < 0  # a higher threshold makes ttc = 3 s less safe
    layer.zero_grad()
    with torch.no_grad():
        layer.theta_raw[0] = 7.0
    layer(_signals({"ttc": 3.0})).sum().backward()
    assert layer.theta_raw.grad.item() == 0


def test_ensemble_members_have_their_own_theta() -> None:
    names = ["SafeTTC", "ChangeLaneLeft", "CanStop", "NoCollision", "Comfortable", "Stop"]
    x = torch.randn(3, 7, NUM_SIGNALS) * 5
    plain = PredicateLayer(names, members=4)
    assert plain.theta_raw.shape == (4, 9)
    torch.testing.assert_close(plain(x), PredicateLayer(names)(x).expand(4, -1, -1, -1))

    ens = PredicateLayer(names, members=4, jitter=0.05, seed=7)
    again = PredicateLayer(names, members=4, jitter=0.05, seed=7)
    assert torch.equal(ens.theta_raw, again.theta_raw)
    assert not torch.equal(ens.theta_raw[0], ens.theta_raw[1])
    assert ((ens.theta >= ens.theta_lo) & (ens.theta <= ens.theta_hi)).all()
    out = ens(x)
    assert out.shape == (4, 3, 7, len(names))
    for m in range(4):
        single = PredicateLayer(names)
        with torch.no_grad():
            single.theta_raw.copy_(ens.theta_raw[m])
        torch.testing.assert_close(out[m], single(x))
    out[1].sum().backward()
    grad = ens.theta_raw.grad
    assert grad[1].abs().sum() > 0 and grad[[0, 2, 3]].abs().sum() == 0
    assert len(ens.thetas()["SafeTTC.ttc"]["value"]) == 4
    assert list(ens.state_dict()) == ["theta_raw"]  # the tables are rebuilt from the names
    restored = PredicateLayer(names, members=4)
    restored.load_state_dict(ens.state_dict())
    torch.testing.assert_close(restored(x), ens(x))


# ------------------------------------------------------------------------------ ONNX
def _onnx_parity(layer: PredicateLayer, tmp_path: Path) -> float:
    layer.eval()
    example = torch.randn(2, 80, len(layer.signal_names))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            layer, (example,), dynamo=True, opset_version=18, input_names=["signals"],
            output_names=["values"], verbose=False,
            dynamic_shapes={"signals": {0: torch.export.Dim("batch")}},
        )
    path = tmp_path / "predicates.onnx"
    program.save(str(path))
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    gen = torch.Generator().manual_seed(5)
    x = torch.randn(5, 80, len(layer.signal_names), generator=gen) * 30
    x[0] = 0.0
    (got,) = session.run(None, {"signals": x.numpy()})
    with torch.no_grad():
        want = layer(x).numpy()
    assert got.shape == want.shape
    return float(np.abs(got - want).max())


def test_onnx_export_of_a_subset_matches_torch(tmp_path: Path) -> None:
    cfg = load_config(REPO / "params.yaml")
    names = P.predicate_names(cfg.predicates, "stopping")[::-1]
    order = list(SIGNAL_NAMES)[::-1]
    assert _onnx_parity(PredicateLayer(names, signal_names=order), tmp_path) <= 1e-5
    plain = PredicateLayer(["TrafficLightRed", "SafeTTC"])  # no |s|, no composite
    assert _onnx_parity(plain, tmp_path) <= 1e-5


def test_onnx_export_of_all_83_with_members_matches_torch(tmp_path: Path) -> None:
    assert _onnx_parity(PredicateLayer(P.NAMES), tmp_path) <= 1e-5
    ens = PredicateLayer(P.NAMES, members=3, jitter=0.05)
    assert _onnx_parity(ens, tmp_path) <= 1e-5


# ------------------------------------------------------------------------------ params.yaml
def test_params_yaml_selects_10_to_20_conditions_per_type() -> None:
    cfg = load_config(REPO / "params.yaml")
    assert set(cfg.predicates.conditions) == set(cfg.scenarios.types)
    for type_ in cfg.scenarios.types:
        listed = cfg.predicates.conditions[type_]
        assert 10 <= len(listed) <= 20 and len(set(listed)) == len(listed), type_
        names = P.predicate_names(cfg.predicates, type_)
        assert names[:len(P.ACTION_NAMES)] == list(P.ACTION_NAMES)
        assert sorted(names[len(P.ACTION_NAMES):], key=P.NAMES.index) == names[len(P.ACTION_NAMES):]
        assert set(names[len(P.ACTION_NAMES):]) == set(listed)
    assert P.predicate_names(cfg.predicates, "all") == list(P.NAMES)


def test_predicate_names_reports_bad_config() -> None:
    cfg = PredicatesConfig(conditions={"turn": ["RouteTurnsLeft", "TurnLeftt"],
                                       "odd": ["SafeTTC"]}, all_types="all")
    with pytest.raises(P.UnknownPredicateError, match="TurnLeftt"):
        P.predicate_names(cfg, "turn")
    with pytest.raises(P.UnknownPredicateError, match="actions"):
        P.predicate_names(cfg, "odd")
    with pytest.raises(KeyError, match="following"):
        P.predicate_names(cfg, "following")
    subset = PredicatesConfig(conditions={}, all_types=["EgoFast", "EgoSlow"])
    assert P.predicate_names(subset, "all")[len(P.ACTION_NAMES):] == ["EgoSlow", "EgoFast"]


# ------------------------------------------------------------------------------ vectorised
def _graph_nodes(out: torch.Tensor) -> int:
    """Autograd nodes behind ``out``: the ops the forward ran."""
    seen, todo = set(), [out.grad_fn]
    while todo:
        node = todo.pop()
        if node is not None and node not in seen:
            seen.add(node)
            todo.extend(n for n, _ in node.next_functions)
    return len(seen)


def test_all_83_predicates_are_one_vectorised_pass() -> None:
    """The layer runs the same ops whatever the batch and window size: no Python loop over
    windows or steps (its speed is benchmarks/bench_training.py's)."""
    layer = PredicateLayer(P.NAMES)
    small = layer(torch.randn(2, 4, NUM_SIGNALS) * 5)
    large = layer(torch.randn(32, 80, NUM_SIGNALS) * 5)
    assert _graph_nodes(small) == _graph_nodes(large) < 200
    (large * torch.randn_like(large)).sum().backward()
    assert math.isfinite(layer.theta_raw.grad.abs().sum().item())


def test_theta_monotone_directions_hold_on_every_input() -> None:
    """The directions `PredicateLayer.theta_monotone` lists (the rules order members' atoms by
    them): raising θ moves every listed predicate the listed way, at random inputs."""
    from features.catalogue import SIGNAL_NAMES
    from features.predicates import NAMES
    from features.predicates.layer import PredicateLayer

    layer = PredicateLayer(list(NAMES), SIGNAL_NAMES, members=2)
    direction = layer.theta_monotone()
    assert direction["InDrivable"] == 1 and direction["SafeTTC"] == -1
    assert direction["NoCollision"] == -1  # several terms, one θ: min keeps the direction
    for name in ("Comfortable", "CanStop", "ChangeLaneLeft", "TrafficLightRed"):
        assert name not in direction  # several θ, braking distance, θ × signal, no θ
    x = torch.from_numpy(np.random.default_rng(0).uniform(-30, 30, (64, 4, len(SIGNAL_NAMES)))
                         .astype(np.float32))
    x[..., list(SIGNAL_NAMES).index("collision")] = (x[..., 0] > 0).float()
    slot = {n.partition(".")[0]: i for i, n in enumerate(layer.theta_names)}
    with torch.no_grad():
        lo, hi = layer.theta_lo, layer.theta_hi
        layer.theta_raw[0] = lo + 0.3 * (hi - lo)  # member 0: low θ
        layer.theta_raw[1] = lo + 0.7 * (hi - lo)  # member 1: high θ
        v = layer(x)  # [M, B, T, P]
    for i, name in enumerate(NAMES):
        if name in direction:
            assert name in slot
            change = (v[1, ..., i] - v[0, ..., i]) * direction[name]
            assert change.min() >= -1e-6, name
            assert change.max() > 0, name  # and θ matters somewhere

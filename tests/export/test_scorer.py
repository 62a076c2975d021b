"""ONNX export and the deployable scorer: parity, metadata, explanations, bad input, no torch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_models import drive_safely_network as _drive_safely_network

from features.catalogue import SIGNAL_INDEX, SIGNAL_NAMES
from features.predicates.layer import PredicateLayer
from training.sln import ScoringLogicNetwork

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ScoringLogicNetwork]:
    from export import onnx as onnx_export
    from export import rules

    out = tmp_path_factory.mktemp("model")
    net = _drive_safely_network()
    meta = {
        "scenario_type": "following",
        "signal_names": SIGNAL_NAMES,
        "window_steps": 80,
        "hz": 20.0,
        "training_run_id": "run-123",
        "predicate_names": ["InDrivable", "SafeTTC"],
    }
    report = onnx_export.export(net, out, meta)
    assert report["max_abs_diff"] <= 1e-5
    ckpt = {
        "scenario_type": "following",
        "predicates": ["InDrivable", "SafeTTC"],
        "signals": list(SIGNAL_NAMES),
        "window_steps": 80,
        "hz": 20.0,
        "run_id": "run-123",
        "training": {"members": 2, "temporal_layers": 2, "aggregation": "tree", "hardness": 30.0},
    }
    rules.write(out / "rules.json", rules.build_rules(net, ckpt))
    return out, net


def _windows(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 80, len(SIGNAL_NAMES)), np.float32)
    x[..., SIGNAL_INDEX["drivable_margin"]] = rng.uniform(0.5, 3.0, (n, 1))
    x[..., SIGNAL_INDEX["ttc"]] = rng.uniform(4.0, 10.0, (n, 1))
    return x


def test_parity_on_n_1_and_37_and_metadata(exported) -> None:
    import onnx

    from export.onnx import session

    out, net = exported
    sess = session(out / "scorer.onnx")
    for n in (1, 37):
        x = np.random.default_rng(n).uniform(-5, 5, (n, 80, len(SIGNAL_NAMES))).astype(np.float32)
        s, m = sess.run(["score", "member_scores"], {"signals": x})
        with torch.no_grad():
            ts, tm = net(torch.from_numpy(x))
        assert s.shape == (n,) and m.shape == (n, 2)
        assert np.abs(s - ts.numpy()).max() <= 1e-5 and np.abs(m - tm.numpy()).max() <= 1e-5
    proto = onnx.load(str(out / "scorer.onnx"))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert {
        "scenario_type",
        "signal_names",
        "window_steps",
        "hz",
        "schema_version",
        "training_run_id",
    } <= set(meta)
    assert (
        json.loads(meta["signal_names"]) == list(SIGNAL_NAMES)
        and meta["training_run_id"] == "run-123"
    )
    assert proto.opset_import[0].version >= 18
    onnx.checker.check_model(proto, full_check=True)


def test_explain_names_in_drivable_for_a_candidate_leaving_the_road(exported) -> None:
    from export.scorer import Scorer

    out, _ = exported
    scorer = Scorer.load(out)
    x = _windows(3)
    x[1, 40:, SIGNAL_INDEX["drivable_margin"]] = np.linspace(0.0, -3.0, 40)  # leaves the road
    s = scorer.score(x)
    assert s.dtype == np.float32 and s.shape == (3,) and s[1] < s[0] and s[1] < s[2]
    why = scorer.explain(x)
    assert why[0] == [] and why[2] == []
    texts = [v.rule for v in why[1]]
    assert texts and all("InDrivable" in t for t in texts), texts
    assert why[1][0].robustness < 0 and why[1] == sorted(why[1], key=lambda v: v.robustness)


def test_bad_input_gives_clear_errors(exported) -> None:
    from export.scorer import Scorer, ScorerInputError

    scorer = Scorer.load(exported[0])
    with pytest.raises(ScorerInputError, match=r"expected shape \[N ≥ 1, 80, 62\]"):
        scorer.score(np.zeros((2, 79, len(SIGNAL_NAMES)), np.float32))
    with pytest.raises(ScorerInputError, match=r"\[N, 80, 62\]"):
        scorer.score(np.zeros((80, len(SIGNAL_NAMES)), np.float32))
    bad = _windows(2)
    bad[1, 7, SIGNAL_INDEX["ttc"]] = np.nan
    with pytest.raises(ScorerInputError, match=r"candidate 1, step 7, channel .*'ttc'"):
        scorer.score(bad)
    with pytest.raises(ScorerInputError, match="float32"):
        scorer.score(np.zeros((1, 80, len(SIGNAL_NAMES)), np.int64))
    with pytest.raises(ScorerInputError, match="channel 0"):
        scorer.check_names(["x", *SIGNAL_NAMES[1:]])
    with pytest.raises(FileNotFoundError, match="scorer.onnx"):
        Scorer.load(exported[0] / "nowhere")


def test_the_scorer_runtime_does_not_import_torch(exported) -> None:
    code = (
        "import sys, numpy as np; from export.scorer import Scorer; "
        f"s = Scorer.load({str(exported[0])!r}); "
        "x = np.zeros((2, 80, 62), np.float32); x[..., 8] = 1; x[..., 35] = 10; "
        "print(s.score(x).shape, len(s.explain(x))); "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "(2,) 2" in out.stdout


def test_explain_skips_a_contradictory_formula(exported, monkeypatch) -> None:
    """A ⊥ ensemble's only rule, "⊤ → ⊥", fails for every candidate alike: explain leaves it
    out and still reports the members' own violations."""
    import copy

    from export.scorer import Scorer

    scorer = Scorer.load(exported[0])
    x = _windows(2)
    x[1, 40:, SIGNAL_INDEX["drivable_margin"]] = np.linspace(0.0, -3.0, 40)
    doc = copy.deepcopy(scorer._load_rules())
    doc["ensemble"].update(contradiction=True, rules=[{"if": [], "then": [], "text": "⊤ → ⊥"}])
    monkeypatch.setattr(scorer, "_rules", doc)
    why = scorer.explain(x)
    assert why[0] == [] and why[1] and all(v.member >= 0 for v in why[1])
    assert all("InDrivable" in v.rule for v in why[1])


@pytest.mark.parametrize(
    ("layers", "mode", "hardness", "members", "names"),
    [(1, "tree", 30.0, 3, 5), (3, "chain", 40.0, 3, 5), (2, "tree", 40.0, 4, 11),
     (2, "tree", 20.0, 1, 2)],
)
def test_the_deployed_graph_computes_the_trained_function(
    tmp_path: Path, layers: int, mode: str, hardness: float, members: int, names: int
) -> None:
    """scorer.onnx's hand-written logic part (export.onnx._LogicGraph: time reversed and
    first, member by member, no max shift, folded gates, clusters in tree order) is the
    same function as the network, with random gates and inputs that saturate the predicates
    (the no-shift exponentials at their largest), and predicates.onnx, cut from the same
    export, gives each member's predicates [N, M, T, P]; 11 predicates give 55 clusters, an odd
    count on several tree levels; 1 member and 2 predicates leave nothing to aggregate. The
    crisp graph on the same predicates (`crisp_scorer`) is the network in hard mode, with
    the plain reading (docs/method.md §5) and with switched-off literals and the ∧ threshold."""
    from export.crisp import crisp_scorer
    from export.onnx import _export_scorer, _LogicGraph, session
    from features.predicates.layer import PredicateLayer

    pool = ["InDrivable", "SafeTTC", "Comfortable", "TrafficLightRed", "LeadClose", "EgoFast",
            "EgoStopped", "NoCollision", "SpeedLimit", "SmoothSteering", "InIntersection"]
    layer = PredicateLayer(pool[:names], SIGNAL_NAMES, members=members, jitter=0.05)
    net = ScoringLogicNetwork(layer, members=members, temporal_layers=layers,
                              hardness=hardness, aggregation=mode, seed=1).eval()
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for t in net.temporal:
            t.gate.copy_(3 * torch.randn(t.gate.shape, generator=gen))
        for layer in (net.propositional, net.aggregate, net.ensemble):
            layer.gate.copy_(3 * torch.randn(layer.gate.shape, generator=gen))
        # negation weights of both signs, a third of them nearly closed (|tanh w| < 0.2)
        net.propositional.neg.copy_(0.6 * torch.randn(net.propositional.neg.shape, generator=gen))
        net.propositional.neg[:, 0, 0] = 0.05  # and surely one: the first pair's a, read ∨
        net.propositional.gate[:, 0] = torch.tensor([-3.0, 3.0])
    assert _LogicGraph.applies(net)
    x = np.random.default_rng(4).uniform(-50, 50, (9, 80, len(SIGNAL_NAMES))).astype(np.float32)
    _export_scorer(net, torch.from_numpy(x[:3]), tmp_path / "scorer.onnx",
                   tmp_path / "predicates.onnx")
    with torch.no_grad():
        want, want_m = net(torch.from_numpy(x))
        want_p = net.predicates(torch.from_numpy(x)).permute(1, 0, 2, 3).numpy()
    got, got_m = session(tmp_path / "scorer.onnx").run(["score", "member_scores"], {"signals": x})
    got_p = session(tmp_path / "predicates.onnx").run(["predicates"], {"signals": x})[0]
    assert got_p.shape == want_p.shape and np.abs(got_p - want_p).max() <= 1e-5
    assert want_m.std() > 0.01  # the members' scores vary: a real comparison
    assert np.abs(got - want.numpy()).max() <= 1e-5
    assert np.abs(got_m - want_m.numpy()).max() <= 1e-5
    x = np.random.default_rng(5).normal(0, 2, x.shape).astype(np.float32)  # crisp: unsaturated
    for off, and_at in ((0.0, 0.5), (0.2, 0.6)):
        net.crisp_off, net.crisp_and = off, and_at
        assert off == 0 or net.propositional.switched_off(off, and_at)[0].any()
        crisp = session(crisp_scorer(net, 80, len(SIGNAL_NAMES)).SerializeToString())
        got, got_m = crisp.run(["score", "member_scores"], {"signals": x})
        with torch.no_grad():
            want, want_m = net(torch.from_numpy(x), hard=True)
        assert want_m.std() > 0.01
        assert np.abs(got - want.numpy()).max() <= 1e-5
        assert np.abs(got_m - want_m.numpy()).max() <= 1e-5
    net.hardness = 41.0  # beyond the no-shift range: the export keeps the training graph
    assert not _LogicGraph.applies(net)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 55, 780, 3403])
def test_tree_order_pairs_contiguous_halves_like_the_neighbour_tree(n: int) -> None:
    """Evaluating a tree level by level on `tree_order`-stored inputs with contiguous halves
    combines exactly the inputs the neighbour tree (`training.sln.Aggregation`) does."""
    from export.onnx import tree_order

    order = tree_order(n)
    assert sorted(order) == list(range(n))
    neighbour = [frozenset([i]) for i in range(n)]  # sets of inputs each value combines
    halves = [frozenset([i]) for i in order]
    while len(neighbour) > 1:
        p = len(neighbour) // 2
        neighbour = [neighbour[2 * i] | neighbour[2 * i + 1] for i in range(p)] + neighbour[2 * p:]
        halves = [halves[q] | halves[p + q] for q in range(p)] + halves[2 * p:]
        assert halves == [neighbour[i] for i in tree_order(len(neighbour))]


def test_the_predicate_graph_computes_every_catalogue_predicate(tmp_path: Path) -> None:
    """`export.onnx._PredicateGraph` (the predicate layer written as ONNX nodes, θ of each
    member folded in, predicates in the layer's internal order) gives every one of the 83
    catalogue predicates — one-term rows, |s| terms, multi-clause ones, θ·signal and
    braking-distance terms — as the layer does, and the scorer on top of it the network's
    scores."""
    from export.onnx import _export_scorer, session
    from features.predicates import NAMES

    layer = PredicateLayer(list(NAMES), SIGNAL_NAMES, members=2, jitter=0.1)
    net = ScoringLogicNetwork(layer, members=2, hardness=20.0, seed=2).eval()
    assert layer.has_general and layer.n_extra and len(layer.abs_channels)
    x = np.random.default_rng(6).normal(0, 4, (5, 80, len(SIGNAL_NAMES))).astype(np.float32)
    _export_scorer(net, torch.from_numpy(x[:3]), tmp_path / "scorer.onnx",
                   tmp_path / "predicates.onnx")
    with torch.no_grad():
        want_p = layer(torch.from_numpy(x)).permute(1, 0, 2, 3).numpy()  # [N, M, T, P]
        want = net(torch.from_numpy(x))[0].numpy()
    got_p = session(tmp_path / "predicates.onnx").run(["predicates"], {"signals": x})[0]
    assert want_p.std() > 0.1  # the predicates vary: a real comparison
    assert np.abs(got_p - want_p).max() <= 1e-5
    got = session(tmp_path / "scorer.onnx").run(["score"], {"signals": x})[0]
    assert np.abs(got - want).max() <= 1e-5


def test_a_model_beyond_the_written_graphs_exports_through_torch(tmp_path: Path) -> None:
    """At h > 40 the exponentials need the training graph's max shift: scorer.onnx and
    predicates.onnx then come from torch.export of the training graph, with the same
    contract (inputs, outputs, metadata) and parity."""
    import onnx

    from export import onnx as onnx_export

    names = ["InDrivable", "SafeTTC", "LeadClose"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=2, jitter=0.05)
    net = ScoringLogicNetwork(layer, members=2, hardness=45.0, seed=3).eval()
    assert not onnx_export._LogicGraph.applies(net)
    meta = {"scenario_type": "following", "signal_names": SIGNAL_NAMES, "window_steps": 80,
            "hz": 20.0, "training_run_id": "", "predicate_names": names}
    report = onnx_export.export(net, tmp_path, meta)
    assert report["max_abs_diff"] <= 1e-5 and report["max_abs_diff_predicates"] <= 1e-5
    proto = onnx.load(str(tmp_path / "scorer.onnx"))
    assert proto.producer_name == "pytorch"  # the torch.export path, not the written graphs
    assert [o.name for o in proto.graph.output] == ["score", "member_scores"]
    assert {p.key for p in proto.metadata_props} >= {"signal_names", "window_steps", "members"}


@pytest.mark.parametrize("gates", ["soft", "straight"])
def test_the_deployed_graphs_of_a_driving_network_with_pruned_pairs(tmp_path: Path,
                                                                    gates: str) -> None:
    """The driving configuration (action pairs only, ∨ action–condition pairs, ∧-fixed
    aggregation, pruned pairs read as 1, straight-through gates, one θ for all members):
    scorer.onnx is the soft network and the crisp graph the hard one."""
    from export.crisp import crisp_scorer
    from export.onnx import _export_scorer, _LogicGraph, session
    from features.predicates.layer import PredicateLayer

    names = ["InDrivable", "SafeTTC", "Comfortable", "Stop", "TrafficLightRed", "LeadClose",
             "EgoFast"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=3)
    net = ScoringLogicNetwork(layer, members=3, temporal_layers=2, hardness=30.0, seed=2,
                              pairs="driving", aggregate_ops="and", gates=gates).eval()
    gen = torch.Generator().manual_seed(6)
    with torch.no_grad():
        for t in net.temporal:
            t.gate.copy_(3 * torch.randn(t.gate.shape, generator=gen))
        net.propositional.neg.copy_(torch.randn(net.propositional.neg.shape, generator=gen))
        net.propositional.gate.copy_(3 * torch.randn(net.propositional.gate.shape, generator=gen))
        net.propositional.pruned.copy_(torch.rand(net.propositional.pruned.shape,
                                                  generator=gen) < 0.85)
    net.fix_gates_()
    assert _LogicGraph.applies(net) and net.propositional.pruned.any()
    x = np.random.default_rng(7).normal(0, 1, (9, 80, len(SIGNAL_NAMES))).astype(np.float32)
    _export_scorer(net, torch.from_numpy(x[:3]), tmp_path / "scorer.onnx",
                   tmp_path / "predicates.onnx")
    crisp = session(crisp_scorer(net, 80, len(SIGNAL_NAMES)).SerializeToString())
    for graph, hard in ((session(tmp_path / "scorer.onnx"), False), (crisp, True)):
        got, got_m = graph.run(["score", "member_scores"], {"signals": x})
        with torch.no_grad():
            want, want_m = net(torch.from_numpy(x), hard=hard)
        assert want_m.std() > 0.01
        assert np.abs(got - want.numpy()).max() <= 1e-5
        assert np.abs(got_m - want_m.numpy()).max() <= 1e-5


@pytest.mark.parametrize(("layers", "prune"), [(2, 0.85), (1, 0.5), (2, 0.0), (2, 1.0)])
def test_the_shared_input_graph_computes_the_trained_function(tmp_path: Path, layers: int,
                                                              prune: float) -> None:
    """Members that share θ with straight gates (`_SharedLogicGraph`): the predicates once and
    each temporal path some kept pair reads once give the network's scores and member scores
    (≤ 1e−5) with one or two temporal layers, some, none or all pairs pruned; predicates.onnx
    still gives every member's predicates."""
    from export.onnx import _export_scorer, _SharedLogicGraph, session
    from features.predicates.layer import PredicateLayer

    names = ["InDrivable", "SafeTTC", "Comfortable", "Stop", "KeepsPace", "TrafficLightRed",
             "LeadClose", "EgoFast"]
    layer = PredicateLayer(names, SIGNAL_NAMES, members=4)
    net = ScoringLogicNetwork(layer, members=4, temporal_layers=layers, hardness=30.0, seed=3,
                              pairs="driving", aggregate_ops="and", gates="straight",
                              shared_inputs=True).eval()
    gen = torch.Generator().manual_seed(8)
    with torch.no_grad():
        for t in net.temporal:
            t.gate.copy_(3 * torch.randn(t.gate.shape, generator=gen))
        net.propositional.neg.copy_(torch.randn(net.propositional.neg.shape, generator=gen))
        net.propositional.pruned.copy_(torch.rand(net.propositional.pruned.shape,
                                                  generator=gen) < prune)
    net.fix_gates_()
    assert _SharedLogicGraph.applies(net)
    x = np.random.default_rng(9).normal(0, 2, (11, 80, len(SIGNAL_NAMES))).astype(np.float32)
    _export_scorer(net, torch.from_numpy(x[:3]), tmp_path / "scorer.onnx",
                   tmp_path / "predicates.onnx")
    got, got_m = session(tmp_path / "scorer.onnx").run(["score", "member_scores"],
                                                       {"signals": x})
    with torch.no_grad():
        want, want_m = net(torch.from_numpy(x))
        want_p = net.predicates(torch.from_numpy(x)).permute(1, 0, 2, 3).numpy()
    if prune < 1.0:  # the members' scores vary (≫ the tolerance): a real comparison
        assert want_m.std() > 1e-3
    else:
        assert np.all(want_m.numpy() == 1.0)
    assert np.abs(got - want.numpy()).max() <= 1e-5
    assert np.abs(got_m - want_m.numpy()).max() <= 1e-5
    got_p = session(tmp_path / "predicates.onnx").run(["predicates"], {"signals": x})[0]
    assert got_p.shape == want_p.shape and np.abs(got_p - want_p).max() <= 1e-5

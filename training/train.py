"""`flora train`: Algorithm 1 of the FLoRA paper for one scenario type, tracked in MLflow.

    J = mean score of demonstrations; loss = −J; Adam, batch 32   (docs/method.md §4)
    after every step:  θ ← θ − α·sign(∂J/∂θ)          (tightening: lowers the score)
                       w∧ ← min(w∧ + β, w_max)          (every aggregation layer's ∧ weight)
    early stop when the selected epoch (``training.select``) has not improved for `patience`
    epochs (with ``select: val_loss``, the paper's: val loss)

The paper's lr, α and β (1e−4, 1e−5, 1e−3) are scaled up in params.yaml (docs/method.md §7).
Positive-only: the data are demonstrations. Perturbed versions of the val windows
(`flora negatives`) are used only to measure discrimination (AUROC), never for training.
Outputs: ``models/<type>/ensemble.pt`` (best epoch) and ``metrics/train/<type>.json`` (with the
MLflow run id, so DVC metrics and MLflow runs can be joined).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from common.atomic import write_json
from common.config import FloraConfig, TrainingConfig
from common.sampling import seeded_draw
from features.catalogue import SIGNAL_NAMES
from features.predicates import predicate_names
from features.predicates.layer import PredicateLayer
from training.auroc import auroc
from training.calibrate import calibrate_norms_
from training.checkpoint import save_checkpoint
from training.pooling import pooling_reason, read_type_windows
from training.sln import ScoringLogicNetwork

logger = logging.getLogger(__name__)

# metrics/train/<type>.json (what `dvc metrics show` compares); the rest: train_report.json
KEY_METRICS = ("epochs", "val_score", "val_accept", "auroc", "trivial_fraction", "fidelity",
               "ensemble_fidelity")

def select_device(preference: str) -> torch.device:
    if preference == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("training.device=cuda but no CUDA device is available")
    if preference == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(preference)


def build_model(cfg: FloraConfig, names: list[str]) -> ScoringLogicNetwork:
    t = cfg.training
    jitter = 0.0 if t.shared_theta else t.theta_jitter  # shared: all members start equal
    layer = PredicateLayer(names, SIGNAL_NAMES, members=t.members, jitter=jitter, seed=t.seed)
    return ScoringLogicNetwork(
        layer,
        members=t.members,
        temporal_layers=t.temporal_layers,
        hardness=t.hardness,
        aggregation=t.aggregation,
        seed=t.seed,
        crisp_off=t.crisp_off,
        crisp_and=t.crisp_and,
        pairs=t.pairs,
        aggregate_ops=t.aggregate_ops,
        gates=t.gates,
        shared_inputs=t.shared_theta and t.gates == "straight" and t.temporal_layers <= 2,
    )


def tighten_(model: ScoringLogicNetwork, alpha: float, shared: bool = False) -> None:
    """θ ← θ − α·sign(∂J/∂θ) = θ + α·sign(∂loss/∂θ) (loss = −J), then clamp to the ranges.
    ``shared`` (`training.shared_theta`): one θ per predicate, so the sign is the summed
    gradient's over the members' rows (the gradient of the one shared θ; the shared-input
    network puts it all on row 0), and every row takes the members' mean (the rows stay bit-
    for-bit equal, which the exported graphs and the rule atoms take as one θ)."""
    layer = model.predicates
    with torch.no_grad():
        grad = layer.theta_raw.grad
        if alpha > 0 and grad is not None:
            if shared and grad.dim() == 2:
                grad = grad.sum(0, keepdim=True)
            layer.theta_raw.add_(alpha * torch.sign(grad))
        layer.clamp_()
        if shared and layer.theta_raw.dim() == 2:
            layer.theta_raw.copy_(layer.theta_raw.mean(0, keepdim=True).expand_as(layer.theta_raw))


@torch.no_grad()
def score(
    model: ScoringLogicNetwork, x: torch.Tensor, batch: int = 64, hard: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble [W] and member [W, M] scores, evaluated in batches (64: the [M, P, B, T]
    intermediates stay cache-sized; docs/tuning.md, "Evaluation batch of the training loop")."""
    model.eval()
    outs, members = [], []
    for i in range(0, len(x), batch):
        s, m = model(x[i : i + batch], hard=hard)
        outs.append(s.cpu().numpy())
        members.append(m.cpu().numpy())
    if not outs:
        return np.zeros(0), np.zeros((0, model.members))
    return np.concatenate(outs), np.concatenate(members)


@torch.no_grad()
def trivial_members(
    model: ScoringLogicNetwork, steps: int, samples: int = 128, seed: int = 0
) -> np.ndarray:
    """bool [M]: the member's crisp formula held on every random predicate input.

    An empirical tautology test (the crisp formula is evaluated on ``samples`` random
    predicate-value sequences in [−1, 1]): a member that is true on all of them almost surely
    is ⊤. The exact, structural test is rule extraction's (`export.rules`).
    """
    gen = torch.Generator().manual_seed(seed)
    p = model.predicates.num_predicates
    dev = next(model.parameters()).device
    x = (torch.rand(model.members, samples, steps, p, generator=gen) * 2 - 1).to(dev)
    crisp = model.logic(x, hard=True)  # [M, samples]
    return (crisp > 0).all(dim=1).cpu().numpy()


@dataclass
class Data:
    train: torch.Tensor  # [W, T, S]
    val: torch.Tensor
    val_negatives: torch.Tensor
    names: list[str]


def load_data(
    cfg: FloraConfig,
    scenario_type: str,
    data_dir: Path,
    negatives_dir: Path | None,
    device: torch.device,
) -> Data:
    pooled = pooling_reason(cfg, data_dir, scenario_type) is not None
    train, _ = read_type_windows(cfg, data_dir, scenario_type, "train", pooled)
    val, _ = read_type_windows(cfg, data_dir, scenario_type, "val", pooled)
    if len(train) == 0:
        raise ValueError(f"{data_dir}: no train windows of scenario type {scenario_type!r}")
    cap = cfg.training.max_train_windows
    keep = seeded_draw(len(train), cap, cfg.training.seed)
    if len(keep) < len(train):
        train = train[keep]
    neg = np.zeros((0,) + train.shape[1:], np.float32)
    if (
        negatives_dir is not None
        and (Path(negatives_dir) / f"scenario_type={scenario_type}").exists()
    ):
        neg, _ = read_type_windows(cfg, negatives_dir, scenario_type, "val", pooled)
    rng = np.random.default_rng(cfg.training.seed + 1)
    ev = cfg.training.max_eval_windows
    if ev is not None:  # seeded subsets scored every epoch
        if len(val) > ev:
            val = val[np.sort(rng.choice(len(val), ev, replace=False))]
        if len(neg) > 2 * ev:
            neg = neg[np.sort(rng.choice(len(neg), 2 * ev, replace=False))]
    names = predicate_names(cfg.predicates, scenario_type)
    as_t = lambda a: torch.from_numpy(np.array(a, dtype=np.float32)).to(device)  # noqa: E731
    return Data(as_t(train), as_t(val), as_t(neg), names)


@torch.no_grad()
def init_signs_from_data(
    model: ScoringLogicNetwork, windows: torch.Tensor, samples: int = 256, seed: int = 0,
    actions_only: bool = False,
) -> torch.Tensor:
    """``training.sign_init: data``: give every negation gate the sign that makes its literal
    true on the demonstrations on average; the magnitudes stay random. Returns the mean atom
    values [M, P] it went by.

    With random signs, a member whose aggregation the β step turns into one big ∧ is a dense
    2-CNF over all C(P, 2) pairs of random literals, unsatisfiable (⊥) unless training flips
    signs. The mean over ``samples`` training windows of each member's last temporal layer
    (its soft mix at the start) decides; exact zeros keep their random sign. The price: the
    members' ∨ pairs then read "at most one literal false", which lets a plan that breaks one
    predicate through, so AUROC can drop. Not the default for that reason (docs/tuning.md,
    "training.sign_init"). ``actions_only`` (``sign_init: actions``): only the action inputs
    get the data's sign, the conditions keep their random one: a rule whose condition never
    holds on the demonstrations then asks for what they do anyway, so two such rules cannot
    ask for opposite actions (which the CNF resolves into "condition → ⊥").
    """
    gen = torch.Generator().manual_seed(seed)
    pick = torch.randperm(len(windows), generator=gen)[:samples].to(windows.device)
    x = model.atoms(windows[pick])  # [M, P, B]
    mean = x.mean(-1)  # [M, P]
    sign = torch.sign(mean)
    prop = model.propositional
    actions = getattr(model.predicates, "num_actions", None) if actions_only else None
    for side, idx in ((0, prop.j), (1, prop.k)):
        s = sign[:, idx]  # [M, C]
        w = prop.neg[..., side]
        take = s != 0
        if actions_only:
            take &= (idx < (actions or 0))[None]
        prop.neg[..., side] = torch.where(take, w.abs() * s, w)
    return mean


@torch.no_grad()
def fix_norm_signs_(model: ScoringLogicNetwork, norms: torch.Tensor | None) -> None:
    """``training.norms``: the literals of these action predicates (indices into the model's
    predicates) stay positive. A norm — inside the drivable area, clear of others, comfortable,
    centred, at a safe headway, keeping pace — is what a plan should do; a rule asking for its
    negation ("¬G F Comfortable": end the plan uncomfortable) only says where the learned θ
    lie against the demonstrations' noise, and it ranks good plans below bad ones
    (docs/method.md §3, "Norms")."""
    if norms is None or not len(norms):
        return
    prop = model.propositional
    for side, idx in ((0, prop.j), (1, prop.k)):
        is_norm = torch.isin(idx, norms.to(idx.device))[None]  # [1, C]
        w = prop.neg[..., side]
        w.copy_(torch.where(is_norm, w.abs().clamp_min(1e-3), w))


def norm_indices(names: list[str], norms: list[str]) -> torch.Tensor | None:
    """Indices of ``norms`` among ``names`` (the model's predicates); None when there are none."""
    wanted = set(norms)
    idx = [i for i, n in enumerate(names) if n in wanted]
    return torch.tensor(idx, dtype=torch.long) if idx else None


@torch.no_grad()
def temporal_bias_(model: ScoringLogicNetwork, beta: float, w_max: float) -> None:
    """The temporal analogue of the ∧ bias: each predicate's G logit (F logit) grows by ``beta``
    where its kept literals are mostly positive (negated), up to ``w_max``. G a is stricter
    than F a, and ¬F a than ¬G a, so the rules tighten toward what the demonstrations keep
    over the whole window (docs/method.md §4)."""
    prop = model.propositional
    sign = torch.sign(prop.neg)  # [M, C, 2]
    keep = (~prop.pruned).float()
    p = model.predicates.num_predicates
    total = torch.zeros(model.members, p, device=sign.device)
    total.index_add_(1, prop.j, sign[..., 0] * keep)
    total.index_add_(1, prop.k, sign[..., 1] * keep)
    for layer in model.temporal:
        g = layer.gate
        g[..., 0] += beta * (total > 0).float()
        g[..., 1] += beta * (total < 0).float()
        g.clamp_(max=w_max)


@torch.no_grad()
def prune_unsupported(
    model: ScoringLogicNetwork, windows: torch.Tensor | None, min_support: float,
    min_confidence: float = 0.0, batch: int = 256, atoms: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Read as ⊤ (prune) every pair whose crisp rule the demonstrations ``windows`` do not
    back: an action–condition rule "c → a" whose condition holds (its crisp condition literal
    false) on fewer than ``min_support`` of them (never tested: it describes what the
    training towns lack, and rejects every plan where that condition occurs), and any pair
    that holds on fewer than ``min_confidence`` of them (a rule the demonstrations break is
    not theirs). Recomputed from the unpruned values, so a pair can come back. A member
    keeps at least its most confident pair. ``atoms``: the windows' crisp atoms [M, P, N]
    where the caller has them (`Pruning`; ``windows`` is then unused). Returns support and
    confidence [M, C] (support NaN for action–action pairs)."""
    prop = model.propositional
    if model.aggregate_ops != "and":
        raise ValueError("training.min_support / min_confidence need training.aggregate_ops: "
                         "and (a pruned pair is ⊤, which only an ∧ drops)")
    if atoms is not None and model.crisp_off != 0:
        raise ValueError("prune_unsupported(atoms=...) reads the atoms' signs: crisp_off 0 only")
    sign = torch.sign(prop.neg[..., 1])  # [M, C]: the second literal's crisp sign
    holds = torch.zeros_like(sign)
    sat = torch.zeros_like(sign)
    kept = prop.pruned.clone()
    prop.pruned.zero_()
    n = atoms.shape[-1] if atoms is not None else len(windows)
    chunks = ([atoms] if atoms is not None else
              (model.atoms(windows[i : i + batch], hard=True) for i in range(0, n, batch)))
    try:
        for x in chunks:  # [M, P, B]
            if model.crisp_off == 0:  # no switched-off literal: counts from the atoms' signs
                h, c = _pair_counts(prop, x, model.crisp_and)
                holds += h
                sat += c
                continue
            lit = x.index_select(1, prop.k) * sign[..., None]  # [M, C, B]
            holds += (lit < 0).sum(-1)
            c = prop(x.transpose(1, 2), model.hardness, True, model.crisp_off, model.crisp_and)
            sat += (c > 0).sum(1)  # [M, C]
    except BaseException:
        prop.pruned.copy_(kept)
        raise
    n = max(n, 1)
    support, confidence = holds / n, sat / n
    support = torch.where(prop.or_only[None], support, torch.full_like(support, float("nan")))
    pruned = (prop.or_only[None] & (support < min_support)) | (confidence < min_confidence)
    all_gone = pruned.all(1)  # never prune a whole member
    pruned[all_gone, confidence[all_gone].argmax(1)] = False
    prop.pruned.copy_(pruned)
    return {"support": support, "confidence": confidence}


def _pair_counts(prop, x: torch.Tensor, and_at: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Crisp atoms x [M, P, B] → per pair [M, C]: the windows where its second literal is
    negative, and where its clause is true (what `prune_unsupported` counts), from one Gram
    matrix of the indicators x > 0, x < 0 and 1 instead of the [M, B, C] pair values. A
    literal s·x is > 0 where x > 0 (s = 1) or x < 0 (s = −1), never (s = 0), and ≤ 0 on
    the complement; an indicator is a Gram row z or its complement 1 − z, so the count of
    two is a sum of Gram entries. An ∨ clause is true unless both literals are ≤ 0, an ∧
    clause where both are > 0."""
    m, p, b = x.shape
    ones = torch.ones(m, 1, b, dtype=x.dtype, device=x.device)
    z = torch.cat([(x > 0).to(x.dtype), (x < 0).to(x.dtype), ones], 1)  # [M, 2P + 1, B]
    gram = z @ z.transpose(1, 2)  # [M, 2P + 1, 2P + 1]: windows where both indicators hold
    one = 2 * p
    s = torch.sign(prop.neg).long()  # [M, C, 2]
    idx = torch.stack([prop.j, prop.k])[None].expand(m, -1, -1).transpose(1, 2)  # [M, C, 2]
    r = torch.where(s > 0, idx, torch.where(s < 0, idx + p, one))  # the row of "literal > 0"
    never = (s == 0).to(x.dtype)  # a zero literal: "> 0" is the complement of row 1
    w = 2 * p + 1
    base = torch.arange(m, device=x.device)[:, None] * (w * w)  # gram[m, a, b] by torch.take
    at = lambda a, b2: torch.take(gram, base + a * w + b2)  # noqa: E731  (a plain gather)

    def count(c: torch.Tensor) -> torch.Tensor:  # both indicators c + (1 − 2c)·z, [M, C]
        r1, r2, c1, c2 = r[..., 0], r[..., 1], c[..., 0], c[..., 1]
        g12, g1, g2 = at(r1, r2), at(one, r1), at(one, r2)
        return (c1 * c2 * b + c1 * (1 - 2 * c2) * g2 + c2 * (1 - 2 * c1) * g1
                + (1 - 2 * c1) * (1 - 2 * c2) * g12)

    both_gt, both_le = count(never), count(1 - never)
    sat = torch.where(prop.reads_and(and_at), both_gt, b - both_le)
    # the second literal < 0: s = 1 reads x < 0, s = −1 x > 0, s = 0 never
    r2 = torch.where(s[..., 1] > 0, idx[..., 1] + p, torch.where(s[..., 1] < 0, idx[..., 1], one))
    c2 = never[..., 1]
    holds = c2 * b + (1 - 2 * c2) * at(one, r2)
    return holds, sat


class Pruning:
    """`prune_unsupported` during training, every `prune_every` steps and after each epoch,
    on `prune_windows` train windows. Where the members share their inputs (the default),
    the windows are the ones the last steps trained on: each step's forward hands its crisp
    path values to a ring of that many windows (the model's `path_sink`), so a pruning
    computes no predicates (docs/tuning.md, "Pruning on the steps' own windows"). The ring's
    values are those of θ when each batch was seen, at most `prune_windows` / `batch_size`
    steps old; the saved model is pruned afresh on all train windows. The ring starts as a
    seeded draw of train windows; without shared inputs every pruning draws a fresh one."""

    def __init__(self, model: ScoringLogicNetwork, windows: torch.Tensor, t: TrainingConfig,
                 gen: torch.Generator) -> None:
        self.model, self.windows, self.t, self.gen = model, windows, t, gen
        self.reuse = model.shared_inputs and len(model.temporal) == 2
        self.ring: torch.Tensor | None = None  # [P, 9, N]
        self.pos = 0

    def _draw(self) -> torch.Tensor:
        sample = torch.randperm(len(self.windows), generator=self.gen)[:self.t.prune_windows]
        return self.windows[sample.to(self.windows.device)]

    def __call__(self) -> None:
        t, model = self.t, self.model
        if not self.reuse:
            prune_unsupported(model, self._draw(), t.min_support, t.min_confidence)
            return
        if self.ring is None:
            with torch.no_grad():
                self.ring = model.crisp_paths(self._draw())
            model.path_sink = self.record
        with torch.no_grad():
            atoms = model.atoms_from_paths(self.ring)
        prune_unsupported(model, None, t.min_support, t.min_confidence, atoms=atoms)

    def record(self, paths: torch.Tensor) -> None:
        """One batch's crisp path values [P, 9, B] in place of the ring's oldest."""
        ring = self.ring
        n, b = ring.shape[-1], min(paths.shape[-1], ring.shape[-1])
        idx = (self.pos + torch.arange(b, device=ring.device)) % n
        ring[..., idx] = paths[..., -b:].to(ring.dtype)
        self.pos = (self.pos + b) % n

    def close(self) -> None:
        self.model.path_sink = None


def train_step(model: ScoringLogicNetwork, opt: torch.optim.Optimizer, batch: torch.Tensor,
               t: TrainingConfig, norms: torch.Tensor | None = None) -> float:
    """One step of Algorithm 1 on ``batch`` [B, T, S] (``t``: the `training` config): Adam on
    −J, then the θ, ∧ and temporal steps and the fixed gates. Returns the loss."""
    opt.zero_grad(set_to_none=True)
    s, _ = model(batch)
    loss = -s.mean()
    loss.backward()
    opt.step()
    tighten_(model, t.alpha, t.shared_theta)
    model.raise_and_weights(t.beta, t.w_max)
    if t.beta_temporal > 0:
        temporal_bias_(model, t.beta_temporal, t.w_max)
    model.fix_gates_()
    fix_norm_signs_(model, norms)
    return loss.item()


def train(cfg: FloraConfig, data: Data, device: torch.device, on_epoch=None) -> dict:
    """Algorithm 1. Returns the model at the selected epoch (``training.select``), the history,
    ``best_epoch`` (the selected one) and ``loss_epoch`` (the best val loss: what the early stop
    and "epochs to converge" go by)."""
    t = cfg.training
    torch.manual_seed(t.seed)
    model = build_model(cfg, data.names).to(device)
    if t.sign_init in ("data", "actions"):
        init_signs_from_data(model, data.train, seed=t.seed, actions_only=t.sign_init == "actions")
    norms = norm_indices(list(data.names), t.norms)
    fix_norm_signs_(model, norms)
    opt = torch.optim.Adam(model.parameters(), lr=t.lr)
    gen = torch.Generator().manual_seed(t.seed)
    history: list[dict] = []
    best: dict = {"key": None, "epoch": -1, "state": None}
    best_loss, loss_epoch, stale = float("inf"), 0, 0
    steps = data.train.shape[1]
    n = len(data.train)
    passes = max(1, math.ceil(t.min_epoch_windows / n))  # small types: several passes an epoch
    prunes = t.min_support > 0 or t.min_confidence > 0
    prune_sampled = Pruning(model, data.train, t, gen)
    try:
        for epoch in range(t.max_epochs):
            model.train()
            t0 = time.perf_counter()
            order = torch.cat([torch.randperm(n, generator=gen) for _ in range(passes)]).to(device)
            losses = []
            for step, i in enumerate(range(0, len(order), t.batch_size)):
                # train the pairs the demonstrations back (step 0 of a later epoch: the previous
                # epoch's closing pruning holds)
                if prunes and step % t.prune_every == 0 and (step or epoch == 0):
                    prune_sampled()
                losses.append(train_step(model, opt, data.train[order[i : i + t.batch_size]], t,
                                         norms))
            seconds = time.perf_counter() - t0
            if prunes:  # the epoch's model as it would be saved: pruned after its last step
                prune_sampled()
            row = {"epoch": epoch, "train_loss": float(np.mean(losses)),
                   "train_score": -float(np.mean(losses)),
                   **evaluate(model, data, steps, seed=t.seed + epoch),
                   "windows_per_s": len(order) / seconds}
            val_loss = row["val_loss"]
            history.append(row)
            if on_epoch is not None:
                on_epoch(row)
            key = _selection_key(row, t.select, epoch, t.select_accept)
            if best["state"] is None or _better(key, best["key"]):
                state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
                best = {"key": key, "epoch": epoch, "state": state}
                stale = 0
            else:
                stale += 1
            if val_loss < best_loss - 1e-6:
                best_loss, loss_epoch = val_loss, epoch
            if t.stop == "val_loss":  # the paper's early stop, whatever the selection
                stale = epoch - loss_epoch
            if stale >= t.patience:
                break
    finally:  # the ring is training state, not the model's
        prune_sampled.close()
    model.load_state_dict(best["state"])
    final = {**history[best["epoch"]]}
    if prunes:  # pruned on all train windows
        prune_unsupported(model, data.train, t.min_support, t.min_confidence)
        prop = model.propositional
        final["pruned_fraction"] = (float(prop.pruned[:, prop.or_only].float().mean())
                                    if bool(prop.or_only.any()) else 0.0)
    calibration: list[dict] = []
    if t.calibrate:  # the listed norms' θ at the tightest the train demonstrations keep
        keep = seeded_draw(len(data.train), t.calibrate_windows, t.seed + 2)
        sample = (data.train if len(keep) == len(data.train)
                  else data.train[torch.from_numpy(keep).to(data.train.device)])
        calibration = calibrate_norms_(model, sample, t.calibrate, t.calibrate_tolerance)
    if prunes or t.calibrate:  # the figures of the model as saved
        final |= evaluate(model, data, steps, seed=t.seed + best["epoch"])
    return {"model": model, "history": history, "best_epoch": best["epoch"],
            "loss_epoch": loss_epoch, "final": final, "calibration": calibration}


def evaluate(model: ScoringLogicNetwork, data: Data, steps: int, seed: int) -> dict:
    """The per-epoch figures on val: soft and crisp scores, the negatives' AUROC, the trivial
    members' share and the crisp-vs-soft sign agreement (members and ensemble)."""
    val_s, val_m = score(model, data.val)
    val_c, val_crisp = score(model, data.val, hard=True)
    neg_s, _ = score(model, data.val_negatives)
    trivial = trivial_members(model, steps, seed=seed)
    val_loss = -float(val_s.mean()) if len(val_s) else float("nan")
    nan = float("nan")
    return {
        "val_loss": val_loss,
        "val_score": -val_loss,
        "val_accept": float((val_s > 0).mean()) if len(val_s) else nan,
        "trivial_fraction": float(trivial.mean()),
        "fidelity": float((np.sign(val_m) == np.sign(val_crisp)).mean()) if len(val_m) else nan,
        "ensemble_fidelity": float((np.sign(val_s) == np.sign(val_c)).mean())
        if len(val_s) else nan,
        "auroc": auroc(val_s, neg_s),
    }


def _selection_key(row: dict, select: str, epoch: int, accept_floor: float = 0.95
                   ) -> tuple[float, ...]:
    """The epoch's key; the larger is kept (lexicographic). ``val_auroc``: AUROC, ties broken
    by the val score. AUROC saturates, and the earliest of the tied epochs is one whose
    members are negative on every demonstration, i.e. ⊥ rules (docs/tuning.md,
    "training.select"). ``val_loss``: −loss. ``accept_auroc``: the share of val
    demonstrations accepted up to ``accept_floor`` first (every epoch that accepts that many
    ties), then AUROC, then the val score: the most discriminating rules that still accept
    the demonstrations. Without negatives (AUROC undefined) or val windows, the val score,
    else the epoch."""
    val = row["val_score"] if np.isfinite(row["val_score"]) else -float("inf")
    auc = row["auroc"] if np.isfinite(row["auroc"]) else val
    if select == "accept_auroc":
        acc = row.get("val_accept", float("nan"))
        acc = min(acc, accept_floor) if np.isfinite(acc) else -float("inf")
        return acc, auc, val
    primary = row["auroc"] if select == "val_auroc" else val
    if not np.isfinite(primary):
        primary = val if np.isfinite(val) else float(epoch)
    return primary, val


def _better(key: tuple[float, ...], than: tuple[float, ...], tol: float = 1e-6) -> bool:
    for a, b in zip(key, than, strict=True):
        if a > b + tol:
            return True
        if a < b - tol:
            return False
    return False


def _curves_png(history: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    axes[0].plot(ep, [h["train_score"] for h in history], label="train")
    axes[0].plot(ep, [h["val_score"] for h in history], label="val")
    axes[0].set_title("mean score")
    axes[0].legend()
    axes[1].plot(ep, [h["auroc"] for h in history])
    axes[1].set_title("AUROC demos vs perturbed")
    axes[2].plot(ep, [h["trivial_fraction"] for h in history])
    axes[2].set_title("trivial members")
    for ax in axes:
        ax.set_xlabel("epoch")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(
    cfg: FloraConfig,
    scenario_type: str,
    *,
    data_dir: Path | None = None,
    negatives_dir: Path | None = None,
    models_dir: Path | None = None,
    metrics_dir: Path | None = None,
    device: str | None = None,
    track: bool = True,
) -> dict:
    """Train one scenario type's ensemble; returns the metrics written to the DVC metrics file."""
    from common.tracking import file_digest, git_commit, mlflow_client

    data_dir = Path(data_dir or cfg.path("predicates"))
    negatives_dir = Path(negatives_dir or cfg.path("negatives"))
    models_dir = Path(models_dir or cfg.path("models"))
    metrics_dir = Path(metrics_dir or cfg.path("metrics")) / "train"
    torch.set_num_threads(cfg.training.threads)
    dev = select_device(device or cfg.training.device)
    data = load_data(cfg, scenario_type, data_dir, negatives_dir, dev)
    t = cfg.training
    params = {
        "scenario_type": scenario_type,
        "alpha": t.alpha,
        "beta": t.beta,
        "lr": t.lr,
        "batch_size": t.batch_size,
        "members": t.members,
        "temporal_layers": t.temporal_layers,
        "hardness": t.hardness,
        "w_max": t.w_max,
        "aggregation": t.aggregation,
        "seed": t.seed,
        "select": t.select,
        "sign_init": t.sign_init,
        "crisp_off": t.crisp_off,
        "crisp_and": t.crisp_and,
        "pairs": t.pairs,
        "shared_theta": t.shared_theta,
        "aggregate_ops": t.aggregate_ops,
        "gates": t.gates,
        "min_support": t.min_support,
        "min_confidence": t.min_confidence,
        "calibrate": ",".join(t.calibrate),
        "calibrate_tolerance": t.calibrate_tolerance,
        "prune_every": t.prune_every,
        "prune_windows": t.prune_windows,
        "stop": t.stop,
        "select_accept": t.select_accept,
        "patience": t.patience,
        "beta_temporal": t.beta_temporal,
        "min_epoch_windows": t.min_epoch_windows,
        "max_epochs": t.max_epochs,
        "predicates": ",".join(data.names),
        "num_predicates": len(data.names),
        "train_windows": len(data.train),
        "val_windows": len(data.val),
        "val_negatives": len(data.val_negatives),
        "device": str(dev),
    }
    run_id = None
    mlflow = None
    if track:
        mlflow = mlflow_client(cfg)
        active = mlflow.start_run(
            run_name=f"train-{scenario_type}",
            tags={
                "scenario_type": scenario_type,
                "git_commit": git_commit(cfg.root),
                "data_manifest_sha256": file_digest(data_dir / "manifest.json"),
                "stage": "train",
            },
        )
        run_id = active.info.run_id
        mlflow.log_params(params)
    t0 = time.perf_counter()
    try:
        on_epoch = (
            (
                lambda row: mlflow.log_metrics(
                    {k: v for k, v in row.items() if k != "epoch" and np.isfinite(v)},
                    step=row["epoch"],
                )
            )
            if mlflow
            else None
        )
        result = train(cfg, data, dev, on_epoch=on_epoch)
        model, history = result["model"], result["history"]
        ckpt = models_dir / scenario_type / "ensemble.pt"
        save_checkpoint(ckpt, model, cfg, scenario_type, data.names, run_id)
        best = result["final"]  # the selected epoch's figures, after pruning where it prunes
        metrics = {
            "scenario_type": scenario_type,
            "mlflow_run_id": run_id,
            "epochs": len(history),
            "best_epoch": result["best_epoch"],
            "selected_by": t.select,
            "epochs_to_converge": result["loss_epoch"] + 1,
            "val_score": best["val_score"],
            "train_score": best["train_score"],
            "auroc": best["auroc"],
            "trivial_fraction": best["trivial_fraction"],
            "fidelity": best["fidelity"],
            "ensemble_fidelity": best["ensemble_fidelity"],
            "val_accept": best["val_accept"],
            "pruned_fraction": best.get("pruned_fraction", 0.0),
            "train_windows": len(data.train),
            "val_windows": len(data.val),
            "pooled": pooling_reason(cfg, data_dir, scenario_type),
            "train_seconds": time.perf_counter() - t0,
            "windows_per_s": float(np.median([h["windows_per_s"] for h in history])),
            "calibration": result["calibration"],
        }
        # the full record beside the model; DVC's metrics keep the figures compared across runs
        write_json(models_dir / scenario_type / "train_report.json", metrics)
        write_json(metrics_dir / f"{scenario_type}.json", {k: metrics[k] for k in KEY_METRICS})
        if mlflow:
            plot = models_dir / scenario_type / "curves.png"
            _curves_png(history, plot, f"{scenario_type}: α={t.alpha:g} β={t.beta:g}")
            mlflow.log_artifact(str(ckpt))
            mlflow.log_artifact(str(plot))
            mlflow.log_metrics(
                {
                    f"best_{k}": float(v)
                    for k, v in metrics.items()
                    if isinstance(v, int | float) and np.isfinite(v)
                }
            )
        return metrics
    finally:
        if mlflow:
            mlflow.end_run()

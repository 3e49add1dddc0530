"""``olsf train imitate``: one policy head learned from one stage's expert data.

Reads top to bottom: replay the expert records into samples, fit the feature
standardisation on the training samples, train with the multi-target cross-entropy plus
the soft coupling term, keep the epoch with the best validation loss, export it to ONNX
and write it to the model store with its manifest.

Loss of a sample (paper, Methods: ``L_k = CE + lambda_k * ||I_pred - I_true||^2``):

* ``CE = -log sum_{a in A*} p(a)``: the log-likelihood of the *set* ``A*`` of equally
  optimal expert actions, so the head is not taught to prefer one arbitrary member;
* ``I`` is the part of the action that the next stage receives as input (order stage: the
  new SKUs a choice adds, which become tote demand; tote stage: whether the tote covers the
  gap and its trip, which become robot work; see ``COUPLING`` in each feature module),
  standardised; ``I_pred = sum_a p(a) I(a)``, ``I_true`` the mean over ``A*``. The robot
  stage is last and has no coupling term.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from olsf.features.observation import pad_rows
from olsf.features.spec import features_of
from olsf.policies.learned import model_store
from olsf.training.imitation import online
from olsf.training.imitation.export import head_from_onnx, onnx_bytes
from olsf.training.imitation.network import PolicyHead
from olsf.training.imitation.replay import Samples, load_samples

#: where each source of targets (a stage's ``StageFeatures.expert``) keeps its samples
DATA = {"static": "data/expert", "online": "data/online"}


@dataclass(frozen=True)
class TrainConfig:
    stage: str
    """decision stage"""
    system: str
    """robot system"""
    source: str | None = None
    """where the targets come from: static (exact stage solutions replayed) or online (C-SGH's choices in whole
    shifts); default: the stage's first source (features/spec.py; only the robot stage has both)"""
    data: str | None = None
    """expert data folder (default: data/expert for static targets, data/online for online ones)"""
    epochs: int = 20
    """epochs"""
    batch: int = 256
    """batch size"""
    lr: float = 1e-3
    """peak learning rate, one-cycle schedule"""
    coupling: float = 0.1
    """lambda_k, the weight of the soft coupling term"""
    k: int | None = None
    """candidate bound (default: the stage's, as the shipped heads; tote and hold: fixed, their online samples
    were recorded with it)"""
    seed: int = 0
    """seed of initialisation and shuffling"""
    threads: int = 2
    """torch threads"""
    max_minutes: float = 30.0
    """stop after the epoch that passes this"""
    limit: int | None = None
    """use only the first N records of each split (tests, quick runs)"""
    proven_only: bool = False
    """static targets: train on the records CP-SAT proved optimal only (its incumbents teach worse; validation
    keeps them all)"""
    init_channel: str | None = None
    """warm start from this channel's head (its feature scale kept; a head of an older feature schema is widened,
    the new columns starting at zero weight); default: a fresh head"""


def expert_source(stage: str, source: str | None) -> str:
    """``source``, or the stage's default; ValueError naming the stage's sources if it has no such one."""
    sources = features_of(stage).sources
    if source is None:
        return sources[0]
    if source not in sources:
        raise ValueError(f"the {stage} head learns from {' or '.join(sources)} targets, not {source!r}")
    return source


def batches(samples: Samples, size: int, rng: np.random.Generator | None):
    """Padded batches of similar length (shuffled when ``rng`` is given)."""
    order = np.arange(len(samples)) if rng is None else rng.permutation(len(samples))
    chunk = size * 32
    for start in range(0, len(order), chunk):
        part = sorted(order[start : start + chunk], key=lambda i: len(samples.cont[i]))
        groups = [part[j : j + size] for j in range(0, len(part), size)]
        if rng is not None:
            rng.shuffle(groups)
        for g in groups:
            yield pad(samples, g)


def pad(samples: Samples, idx) -> tuple[torch.Tensor, ...]:
    arrays = pad_rows(*([getattr(samples, name)[i] for i in idx] for name in ("cont", "kind", "mask", "target")))
    return tuple(torch.from_numpy(a) for a in arrays)


def standardisation(samples: Samples) -> tuple[np.ndarray, np.ndarray]:
    """Mean and deviation of every feature over the candidate rows (row 0 is all context)."""
    rows = np.concatenate([c[1:] for c in samples.cont])
    std = rows.std(axis=0)
    return rows.mean(axis=0), np.where(std > 1e-6, std, 1.0)


def loss_terms(
    model: PolicyHead, batch, coupling_cols: tuple[int, ...]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    cont, kind, mask, target = batch
    logp = model(cont, kind, mask)
    ce = -torch.logsumexp(torch.where(target, logp, -1e9), dim=-1)
    correct = target.gather(1, logp.argmax(dim=-1, keepdim=True)).squeeze(1).float()
    if not coupling_cols:
        return ce, torch.zeros_like(ce), correct
    values = model.standardise(cont)[..., list(coupling_cols)]  # [b, n, c]
    true_w = target.float() / target.float().sum(-1, keepdim=True)
    gap = (logp.exp()[..., None] * values).sum(1) - (true_w[..., None] * values).sum(1)
    return ce, (gap**2).sum(-1), correct


def widened(head: PolicyHead, n_features: int, samples: Samples) -> PolicyHead:
    """``head`` reading ``n_features`` columns: a head of an older feature schema reads a
    prefix of today's (``READ_WIDTH``), so the new columns get zero input weights (the
    widened head scores every row as the old one did) and their scale from ``samples``."""
    old = head.config["n_features"]
    if old == n_features:
        return head
    if old > n_features:
        raise ValueError(f"a head of {old} features cannot read {n_features}")
    wide = PolicyHead(**{**head.config, "n_features": n_features})
    state = head.state_dict()
    mean, std = standardisation(samples)
    state["mean"] = torch.cat([state["mean"], torch.from_numpy(mean[old:])])
    state["std"] = torch.cat([state["std"], torch.from_numpy(std[old:])])
    w = state["inp.weight"]  # [d, old + kind_dim]: the features' columns, then the kind embedding's
    state["inp.weight"] = torch.cat([w[:, :old], torch.zeros(w.shape[0], n_features - old), w[:, old:]], dim=1)
    wide.load_state_dict(state)
    return wide


def evaluate(model: PolicyHead, samples: Samples, cfg: TrainConfig) -> dict:
    model.eval()
    ce_sum = cp_sum = acc_sum = 0.0
    with torch.no_grad():
        for batch in batches(samples, 1024, None):
            ce, cp, correct = loss_terms(model, batch, features_of(cfg.stage).coupling)
            ce_sum, cp_sum, acc_sum = ce_sum + ce.sum().item(), cp_sum + cp.sum().item(), acc_sum + correct.sum().item()
    n = max(len(samples), 1)
    return {"ce": ce_sum / n, "coupling": cp_sum / n, "accuracy": acc_sum / n}


def train(
    cfg: TrainConfig,
    *,
    store: str | Path = model_store.DEFAULT_STORE,
    checkpoints: str | Path = "runs/train",
    version: str | None = None,
    progress: bool = True,
    command: str = "",
    channel: str = "current",
    extra: dict | None = None,
) -> dict:
    """Train ``cfg``'s head, export it and write it to ``store`` as ``version`` under
    ``channel``; ``extra`` goes into its manifest (a site model's provenance)."""
    started = time.perf_counter()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    spec = features_of(cfg.stage)
    k = cfg.k or spec.k
    source = expert_source(cfg.stage, cfg.source)
    data = Path(cfg.data or DATA[source]) / cfg.system
    if source == "online":
        if k != spec.k:
            raise ValueError(f"the {cfg.stage} head's online samples were recorded with k={spec.k}")
        split = {s: data / cfg.stage / f"{s}.npz" for s in ("train", "val")}
        if not all(p.exists() for p in split.values()):
            raise ValueError(f"no online samples in {data / cfg.stage}: run `olsf expert --online` first")
        train_set, val_set = (online.load_samples(split[s], cfg.limit) for s in ("train", "val"))
    else:
        train_set = load_samples(
            data / cfg.stage / "train.jsonl.gz", cfg.stage, k, cfg.limit, proven_only=cfg.proven_only
        )
        val_set = load_samples(data / cfg.stage / "val.jsonl.gz", cfg.stage, k, cfg.limit)
    if not len(train_set) or not len(val_set):
        raise ValueError(f"no training samples in {data / cfg.stage}: run `olsf expert` first")

    if cfg.init_channel is None:
        model = PolicyHead(spec.n_features)
        mean, std = standardisation(train_set)
        model.mean.copy_(torch.from_numpy(mean))
        model.std.copy_(torch.from_numpy(std))
    else:  # adapt a trained head (a site's own model, a generalist from a profile's head): its scale kept
        data_bytes, init_manifest = model_store.load(store, cfg.system, cfg.stage, channel=cfg.init_channel)
        model = widened(head_from_onnx(data_bytes, init_manifest["model"]), spec.n_features, train_set).train()
    # what the warm start knew of this data before adapting to it (the head it started from, as it was)
    warm_start = None if cfg.init_channel is None else evaluate(model, val_set, cfg)
    optimiser = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    steps_per_epoch = -(-len(train_set) // cfg.batch)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, cfg.lr, total_steps=cfg.epochs * steps_per_epoch)

    ckpt_dir = Path(checkpoints) / f"{cfg.system}-{cfg.stage}"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    best, history = None, []
    bar = tqdm(range(cfg.epochs), desc=f"imitate {cfg.system}/{cfg.stage}", disable=not progress)
    for epoch in bar:
        model.train()
        for batch in batches(train_set, cfg.batch, rng):
            ce, cp, _ = loss_terms(model, batch, features_of(cfg.stage).coupling)
            loss = (ce + cfg.coupling * cp).mean()
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimiser.step()
            schedule.step()
        val = evaluate(model, val_set, cfg)
        history.append({"epoch": epoch, **{key: round(v, 5) for key, v in val.items()}})
        bar.set_postfix(val_ce=f"{val['ce']:.3f}", val_acc=f"{val['accuracy']:.3f}")
        if best is None or val["ce"] < best[0]:
            best = (val["ce"], epoch, {key: v.clone() for key, v in model.state_dict().items()})
            torch.save(
                {"config": model.config, "state": best[2], "epoch": epoch, "train": asdict(cfg)}, ckpt_dir / "best.pt"
            )
        torch.save(
            {"config": model.config, "state": model.state_dict(), "epoch": epoch, "train": asdict(cfg)},
            ckpt_dir / "last.pt",
        )
        if (time.perf_counter() - started) / 60 > cfg.max_minutes:
            break  # the time budget: keep the best epoch so far

    assert best is not None, "at least one epoch runs"
    model.load_state_dict(best[2])
    final = {"train": evaluate(model, train_set, cfg), "val": evaluate(model, val_set, cfg)}
    data_manifest_path = data / "manifest.json"
    manifest = {
        "command": command,
        "config": asdict(cfg),
        "targets": source,
        "k": k,
        "model": model.config,
        "best_epoch": best[1],
        "epochs_run": len(history),
        "train_minutes": round((time.perf_counter() - started) / 60, 2),
        "samples": {"train": len(train_set), "val": len(val_set)},
        "replay": {
            "steps": train_set.steps,
            "forced": train_set.forced,
            "cut_by_k": train_set.cut,
            "val_cut_by_k": val_set.cut,
        },
        "metrics": {split: {key: round(v, 5) for key, v in m.items()} for split, m in final.items()},
        "warm_start_val": None if warm_start is None else {key: round(v, 5) for key, v in warm_start.items()},
        "history": history,
        "training_data": json.loads(data_manifest_path.read_text()) if data_manifest_path.exists() else None,
        **(extra or {}),
    }
    folder = model_store.save(store, cfg.system, cfg.stage, onnx_bytes(model), manifest, version, channel)
    return {
        "folder": str(folder),
        **{
            key: manifest[key]
            for key in ("best_epoch", "epochs_run", "train_minutes", "samples", "replay", "metrics", "warm_start_val")
        },
    }

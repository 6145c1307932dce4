"""`train-mtl`: joint training of the multitask ConvNet on any mix of grasp, push, poke data.

    $ train-mtl --data data --n-grasp 2500 --n-push 2500 --n-poke 0 --arch small --iters 2000 --out runs/mtl
    $ train-mtl --data data --n-grasp 5000 --n-push 0 --n-poke 0 --out runs/grasp-only   # task-specific

Each iteration draws a batch of 128 per active task; the loss is the sum of the paper's
task losses (sigmoid cross-entropy on the attempted angle, Euclidean for push and poke),
one backward pass, RMSProp (lr 0.002, momentum 0.9, decay 0.9), lr x0.1 every 5000
iterations; each preset's recipe (RECIPES) adds BatchNorm1d to the heads' hidden layers, and
the `paper` preset's evaluates with BatchNorm averages re-estimated on training batches.
With --val-share, held-out training objects choose each task's reported iteration. Push
targets are the action in the push window's frame (table axes, origin at the window
centre), and push and poke targets are normalised by training-set statistics stored in the
checkpoint.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from pushgrasp import headless
from pushgrasp.config import build, parser

log = logging.getLogger(__name__)

OPTIMIZERS = ("rmsprop", "adam")
PRECISIONS = ("auto", "fp32", "bf16")
FOLD_SALT = 7919  # folds draw from their own stream, independent of --seed
RARE_SALT = 104729  # the paper's class regime draws its successes from its own stream
BN_SALT = 15485863  # the batches that re-estimate BatchNorm averages (--bn-refresh) draw from their own stream
VAL_SALT = b"pushgrasp-validation:"  # hashed with an object's id: is it held out for validation?


RECIPES = {  # per preset, what --lr, --head-norm and --bn-refresh default to (docs/results.md, "Leaving the plateau")
    "small": {"lr": 0.002, "head_norm": True, "bn_refresh": 0},
    "paper": {"lr": 0.002, "head_norm": True, "bn_refresh": 20},  # ... and "The `paper` preset's start"
}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    data: tuple[str, ...]
    """Folders of shards; train-split shards are drawn from, test-split shards evaluate."""
    out: str
    """Run folder: config.json, metrics.csv, metrics.json, model.safetensors."""
    n_grasp: int = 0
    """Grasp training examples to draw (0 drops the task and its head)."""
    n_push: int = 0
    """Push training examples to draw (pushes that missed are not counted unless --push-misses)."""
    n_poke: int = 0
    """Poke training examples to draw (pokes with contact)."""
    arch: str = "small"
    """'paper' (the paper's layer sizes, for a GPU) or 'small' (CPU)."""
    modality: str = "rgb"
    """rgb (the paper's images) or rgbd: the height the camera sees as a fourth input channel;
    needs data collected with --modality rgbd."""
    iters: int = 2000
    """Training iterations; each draws a batch of every task."""
    batch: int = 128
    """Examples per task per iteration."""
    lr: float | None = None
    """Learning rate; None: the preset's recipe (RECIPES: 0.002 for both)."""
    optimizer: str = "rmsprop"
    """'rmsprop' (the paper's, with ``momentum`` and ``decay``) or 'adam' (betas 0.9, 0.999)."""
    momentum: float = 0.9
    """RMSProp's momentum."""
    decay: float = 0.9
    """RMSProp's squared-gradient averaging constant."""
    lr_step: int = 5000
    """Iterations between x0.1 learning-rate drops."""
    warmup: int = 0
    """Iterations over which the learning rate rises linearly to lr (0: none, as in the paper)."""
    eval_every: int = 200
    """Iterations between evaluations on the validation and test splits (a row of metrics.csv)."""
    device: str = "auto"
    """'cpu', 'cuda' or 'auto' (a GPU when there is one)."""
    precision: str = "auto"
    """fp32, or bf16: the forward pass under bfloat16 autocast (weights, optimiser state and
    evaluation stay float32). auto: bf16 on a CUDA device that has it, else fp32, so that runs
    on a CPU are what they always were."""
    compile: bool = False
    """torch.compile the joint loss (for a GPU: the first iterations spend time compiling)."""
    seed: int = 0
    """Initialisation and batch order."""
    fold: int = 0
    """Which subset of the available examples is drawn."""
    threads: int = 0
    """CPU threads for torch; 0 = torch's default."""
    augment: bool = False
    """Train on the eight exact symmetries of the top-down view (learn/augment.py); not in the paper."""
    ema: float = 0.0
    """Evaluate, choose and save an exponential moving average of the weights and BatchNorm
    statistics instead of the weights themselves, with this decay, ramped up as
    min(ema, (1 + n) / (10 + n)) over the first n updates so the start's random weights fade
    fast (not in the paper; docs/results.md, "Leaving the plateau"). Training itself is
    unchanged. 0: off, the weights as trained."""
    bn_refresh: int | None = None
    """Before each evaluation, and so before each checkpoint is written, re-estimate every
    BatchNorm layer's averages over this many training batches (of every task, dropout off,
    the weights fixed) instead of using the running averages gathered in training (not in the
    paper; docs/results.md, "The `paper` preset's start": stale running averages of conv1 can
    hold a model at the coin flip). Training itself is unchanged. 0: the running averages.
    None: the preset's recipe (RECIPES: 20 for ``paper``, 0 for ``small``)."""
    head_norm: bool | None = None
    """BatchNorm1d after each hidden fc layer of the heads (not in the paper). Without it the
    heads' ReLUs die in the first optimiser steps and a run can stay at the coin-flip loss
    (docs/results.md, "Leaving the plateau"). None: the preset's recipe (RECIPES)."""
    push_misses: bool = False
    """Keep pushes that did not move the object (``contact`` 0) in the push loss and the push
    test figures. Left out by default: their two images are the same, so their action cannot
    be read from them."""
    val_share: float = 0.0
    """Share of the training-split objects held out of training as a validation set (chosen by
    a hash of the object's id: the same objects for every task, fold and seed). A validation
    figure of each task (SELECT_BY: grasp AUC, push and poke MSE) then chooses the iteration
    whose test figures are reported for it (metrics.json ``selected``); 0: no validation set,
    the last iteration is reported."""
    val_max: int = 1000
    """At most this many validation examples per task (a fixed draw), to keep evaluation cheap."""
    grasp_success_share: float = 0.0
    """Subsample successful grasps in training, validation and test data until they make this
    share of each (the paper's regime: 3K successes of 40K, 0.075); 0: the data as collected."""
    overwrite: bool = False
    """Replace a run folder that holds a run of another configuration (its config, metrics and
    checkpoints are deleted first); without it such a folder is refused."""

    def __post_init__(self):
        from pushgrasp.learn.model import PRESETS

        if self.arch not in PRESETS:
            raise ValueError(f"--arch must be one of {sorted(PRESETS)}, got {self.arch!r}")
        from pushgrasp.dataset.schema import MODALITIES

        if self.modality not in MODALITIES:
            raise ValueError(f"--modality must be one of {', '.join(MODALITIES)}, got {self.modality!r}")
        for name, value in RECIPES[self.arch].items():  # what was left to the preset
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        if self.lr <= 0:
            raise ValueError(f"--lr must be > 0, got {self.lr}")
        for name in ("n_grasp", "n_push", "n_poke"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}")
        if self.n_grasp + self.n_push + self.n_poke == 0:
            raise ValueError("all of --n-grasp, --n-push, --n-poke are 0: nothing to train")
        if self.iters < 1 or self.batch < 1 or self.eval_every < 1 or self.lr_step < 1:
            raise ValueError("--iters, --batch, --eval-every and --lr-step must be >= 1")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"--optimizer must be one of {', '.join(OPTIMIZERS)}, got {self.optimizer!r}")
        if self.warmup < 0:
            raise ValueError(f"--warmup must be >= 0, got {self.warmup}")
        if self.bn_refresh < 0:
            raise ValueError(f"--bn-refresh must be >= 0, got {self.bn_refresh}")
        if not 0 <= self.ema < 1:
            raise ValueError(f"--ema must be in [0, 1), got {self.ema}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"--precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"--device must be auto, cpu or cuda, got {self.device!r}")
        if not self.data:
            raise ValueError("--data needs at least one folder")
        if not 0 <= self.val_share < 1:
            raise ValueError(f"--val-share must be in [0, 1), got {self.val_share}")
        if not 0 <= self.grasp_success_share < 1:
            raise ValueError(f"--grasp-success-share must be in [0, 1), got {self.grasp_success_share}")
        if self.val_max < 1:
            raise ValueError(f"--val-max must be >= 1, got {self.val_max}")
        if Path(self.out).exists() and not Path(self.out).is_dir():
            raise ValueError(f"--out {self.out!r} is a file; a run folder is a folder")

    @property
    def counts(self) -> dict[str, int]:
        return {"grasp": self.n_grasp, "push": self.n_push, "poke": self.n_poke}


def read_fields(task: str, modality: str = "rgb") -> list[str]:
    """The fields training reads of a task's shards (the rest, full frames included, stay on disk)."""
    from pushgrasp.dataset import schema as S

    heights = [S.height_of(k) for k in S.IMAGE_FIELDS[task]] if modality == "rgbd" else []
    return [S.OBJECT_ID, *{"grasp": (S.PATCH, S.ANGLE_INDEX, S.SUCCESS),
                           "push": (S.IMAGE_BEGIN, S.IMAGE_END, S.ACTION, S.WINDOW_CENTER, S.CONTACT,
                                    S.OBJECT_POSE, S.POSE_AFTER, S.OBJECT_EXTENT),
                           "poke": (S.IMAGE, S.RESPONSE, S.CONTACT, S.MATERIAL)}[task], *heights]


def _load(cfg: TrainConfig, task: str, split: str) -> dict:
    """The fields training reads of a task's ``split`` shards, each image as the network reads
    it: with ``--modality rgbd``, its height stacked on as a fourth channel."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import DatasetError, load_task
    from pushgrasp.learn.model import with_height

    d = load_task(list(cfg.data), task, split, read_fields(task, cfg.modality))
    if cfg.modality == "rgb":
        return d
    for key in S.IMAGE_FIELDS[task]:
        if S.height_of(key) not in d:  # (the reader refuses shards of which some hold it and some not)
            raise DatasetError(f"no {task} shard in {', '.join(cfg.data)} holds {S.height_of(key)!r}, which "
                               f"--modality rgbd needs; collect with 'collect --task {task} --modality rgbd' into "
                               f"another --out")
        d[key] = with_height(d[key], d.pop(S.height_of(key)))
    return d


def _targets(task: str, d: dict) -> dict:
    """Arrays a task trains on: images and raw targets."""
    from pushgrasp.dataset import schema as S

    if task == "grasp":
        return {"images": d[S.PATCH], "angle": d[S.ANGLE_INDEX].astype(np.int64),
                "success": d[S.SUCCESS].astype(np.float32)}
    if task == "push":
        c = d[S.WINDOW_CENTER]
        offset = np.c_[c, c, np.zeros(len(c))].astype(np.float32)
        return {"begin": d[S.IMAGE_BEGIN], "end": d[S.IMAGE_END], "target": d[S.ACTION] - offset,
                "contact": d[S.CONTACT], "truth_pose_before": d[S.OBJECT_POSE], "truth_pose_after": d[S.POSE_AFTER],
                "truth_centre": c, "truth_extent": d[S.OBJECT_EXTENT]}
    return {"images": d[S.IMAGE], "target": d[S.RESPONSE].astype(np.float32), "contact": d[S.CONTACT],
            "truth_material": d[S.MATERIAL]}


TRUTH = "truth_"  # prefix of the simulator-truth columns that only the ceilings read


def split_truth(arrays: dict) -> dict:
    """Remove and return (without the prefix) the simulator-truth columns of a task's arrays."""
    return {k[len(TRUTH):]: arrays.pop(k) for k in [k for k in arrays if k.startswith(TRUTH)]}


def ceilings(train: dict, test: dict, truth_train: dict, truth_test: dict, norm: dict) -> dict:
    """The privileged predictors' test figures (learn/ceilings.py) for the push and poke tasks
    that have test data."""
    from pushgrasp.learn.ceilings import poke_ceiling, push_ceiling

    out = {}
    if "push" in test:
        out |= push_ceiling(truth_train["push"], train["push"]["target"], truth_test["push"],
                            test["push"]["target"], norm["push"])
    if "poke" in test:
        out |= poke_ceiling(truth_train["poke"]["material"], train["poke"]["target"],
                            truth_test["poke"]["material"], test["poke"]["target"], norm["poke"])
    return out


def _rows(arrays: dict, idx: np.ndarray) -> dict:
    return {k: v[idx] for k, v in arrays.items()}


def _measured(task: str, arrays: dict, push_misses: bool) -> dict:
    """The rows whose target was measured: pokes that touched, pushes that moved the object
    (all pushes with ``push_misses``). The ``contact`` column is dropped."""
    contact = arrays.pop("contact", None)
    if contact is None or (task == "push" and push_misses):
        return arrays
    return _rows(arrays, contact > 0)


def held_out(object_ids: np.ndarray, share: float) -> np.ndarray:
    """Boolean mask over rows: those whose object is held out for validation. An object is held
    out when a hash of its id falls below ``share``, so the choice depends on the object alone."""
    import zlib

    ids, inverse = np.unique(object_ids, return_inverse=True)
    held = np.array([zlib.crc32(VAL_SALT + bytes(i)) < share * 2**32 for i in ids], dtype=bool)
    return held[inverse] if len(ids) else np.zeros(0, dtype=bool)


def rare_successes(success: np.ndarray, share: float, stream: int) -> np.ndarray:
    """Sorted row indices keeping every failure and a fixed random draw of the successes that
    makes them ``share`` of the rows (the paper's class regime)."""
    pos, neg = np.flatnonzero(success > 0.5), np.flatnonzero(success <= 0.5)
    k = min(len(pos), int(round(share * len(neg) / (1 - share))))
    keep = np.random.default_rng([RARE_SALT, stream]).permutation(pos)[:k]
    return np.sort(np.concatenate([neg, keep]))


def load_training_data(cfg: TrainConfig) -> tuple[dict, dict, dict]:
    """(train, val, test): task -> arrays. train is drawn to the exact counts of ``cfg`` from the
    objects not held out; val (empty without ``val_share``) holds the held-out objects' rows."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import DatasetError, shard_paths
    from pushgrasp.dataset.schema import TASK_IDS

    train, val, test = {}, {}, {}
    where = ", ".join(cfg.data)
    for task, n in cfg.counts.items():
        if n == 0:
            continue
        if not shard_paths(list(cfg.data), task, "train"):
            raise DatasetError(f"no {task}-train-*.h5 shards in {where}; "
                               f"collect them with 'collect --task {task} --n N --out DIR'")
        raw = _load(cfg, task, "train")
        full = _targets(task, raw)
        pool = np.arange(len(raw[S.OBJECT_ID]))
        if task == "grasp" and cfg.grasp_success_share:
            pool = rare_successes(full["success"], cfg.grasp_success_share, 0)
        held = held_out(raw[S.OBJECT_ID][pool], cfg.val_share) if cfg.val_share else np.zeros(len(pool), bool)
        available = int((~held).sum())
        if n > available:
            regime = f" at success share {cfg.grasp_success_share}" if task == "grasp" and cfg.grasp_success_share else ""
            kept = f" (the rest of the objects are held out for validation by --val-share {cfg.val_share})" \
                if cfg.val_share else ""
            raise DatasetError(f"--n-{task} {n} asks for more {task} examples than the data hold{regime}: "
                               f"{available} in {where}{kept}")
        rng = np.random.default_rng([FOLD_SALT, cfg.fold, TASK_IDS[task]])
        pick = pool[~held][rng.permutation(available)[:n]]
        train[task] = _measured(task, _rows(full, pick), cfg.push_misses)
        if held.any():
            v = pool[held]
            v = v[np.random.default_rng([FOLD_SALT, TASK_IDS[task]]).permutation(len(v))[:cfg.val_max]]
            val[task] = _measured(task, _rows(full, np.sort(v)), cfg.push_misses)
        elif cfg.val_share:
            log.warning("no %s training object falls in the validation share %s: %s has no validation set",
                        task, cfg.val_share, task)
        if shard_paths(list(cfg.data), task, "test"):
            t = _targets(task, _load(cfg, task, "test"))
            if task == "grasp" and cfg.grasp_success_share:
                t = _rows(t, rare_successes(t["success"], cfg.grasp_success_share, 1))
            test[task] = _measured(task, t, cfg.push_misses)
        else:
            log.warning("no %s test-split shards in %s: %s is trained but not evaluated", task, cfg.data, task)
    return train, val, test


HEAD_INPUTS = {"grasp": ("images",), "push": ("begin", "end"), "poke": ("images",)}
# The validation figure that chooses each task's reported iteration, and its sign (+1: higher is
# better). Grasping is chosen by AUC, not cross-entropy: on held-out objects the cross-entropy
# rises from the first few hundred iterations, as the head grows confident, while the error
# and AUC still improve (docs/results.md, "Choosing the iteration").
SELECT_BY = {"grasp": ("grasp_auc", 1), "push": ("push_mse", -1), "poke": ("poke_mse", -1)}


def _batch(arrays: dict, idx: np.ndarray, task: str, g: np.ndarray | None) -> dict:
    """Rows ``idx`` of a task's tensors, under the symmetry transforms ``g`` when given."""
    from pushgrasp.learn import augment

    b = {k: v[idx] for k, v in arrays.items()}
    if g is None:
        return b
    if task == "grasp":
        b["images"], b["angle"] = augment.grasp(b["images"], b["angle"], g)
    elif task == "push":
        b["begin"], b["end"], b["target"] = augment.push(b["begin"], b["end"], b["target"], g)
    else:
        b["images"] = augment.images(b["images"], g)
    return b


def joint_losses(net, b: dict, device) -> dict:
    """The paper's loss of each active task on batch ``b`` (task -> tensors: uint8 images
    (B, 64, 64, 3), grasp angle and success, normalised push and poke targets), from one pass
    of the shared tower over every task's images."""
    import torch

    from pushgrasp.learn.model import euclidean_loss, grasp_loss, to_tensor

    parts = [b[t][k] for t, keys in HEAD_INPUTS.items() if t in b for k in keys]
    feats = list(net.features(to_tensor(torch.cat(parts), device)).split([len(p) for p in parts]))
    losses = {}
    if "grasp" in b:
        losses["grasp"] = grasp_loss(net.grasp_from(feats.pop(0)), b["grasp"]["angle"].to(device),
                                     b["grasp"]["success"].to(device))
    if "push" in b:
        fb, fe = feats.pop(0), feats.pop(0)
        losses["push"] = euclidean_loss(net.push_from(fb, fe), b["push"]["target"].to(device))
    if "poke" in b:
        losses["poke"] = euclidean_loss(net.poke_from(feats.pop(0)), b["poke"]["target"].to(device))
    return losses


def normalisation(train: dict, symmetric: bool = False) -> dict:
    """Mean and std of the push and poke targets (over all eight symmetries when ``symmetric``)."""
    import torch

    from pushgrasp.learn import augment as A

    norm = {}
    for task in ("push", "poke"):
        if task in train:
            t = train[task]["target"]
            if symmetric and task == "push":
                tt = torch.as_tensor(t)
                t = np.concatenate([A.action(tt, np.tile(g, (len(t), 1))).numpy() for g in A.ALL])
            norm[task] = {"mean": t.mean(0).tolist(), "std": np.maximum(t.std(0), 1e-6).tolist()}
    return norm


def roc_auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve: the chance that a random success outscores a random failure."""
    pos, neg = int(label.sum()), int((~label).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    order = np.argsort(score, kind="stable")
    _, first, counts = np.unique(score[order], return_index=True, return_counts=True)
    ranks = np.empty(len(score))
    ranks[order] = np.repeat(first + (counts + 1) / 2, counts)  # tied scores share their mean rank
    return float((ranks[label].sum() - pos * (pos + 1) / 2) / (pos * neg))


def evaluate(net, test: dict, norm: dict, device) -> dict:
    """Metrics on held-out data: grasp_error, grasp_balanced_error (the mean of the two classes'
    error rates), grasp_auc and grasp_loss (cross-entropy), push_mse (normalised) and push_mse_m (m²),
    poke_mse (normalised), poke_mse_slope ((N/mm)²) and poke_mse_intercept (N²), for the active tasks."""
    import torch

    from pushgrasp.learn.model import to_tensor

    out = {}
    was_training = net.training
    net.eval()
    with torch.no_grad():
        if "grasp" in test:
            t = test["grasp"]
            picked = []
            for i in range(0, len(t["images"]), 512):
                logits = net.grasp(to_tensor(t["images"][i:i + 512], device)).cpu().numpy()
                picked.append(logits[np.arange(len(logits)), t["angle"][i:i + 512]])
            picked = np.concatenate(picked)
            label = t["success"] > 0.5
            wrong = (picked > 0) != label
            out["grasp_error"] = float(wrong.mean())
            out["grasp_balanced_error"] = float(np.mean([wrong[label].mean() if label.any() else np.nan,
                                                         wrong[~label].mean() if (~label).any() else np.nan]))
            out["grasp_auc"] = roc_auc(picked, label)
            out["grasp_loss"] = float(torch.nn.functional.binary_cross_entropy_with_logits(
                torch.as_tensor(picked), torch.as_tensor(label, dtype=torch.float32)))
        for task in ("push", "poke"):
            if task not in test:
                continue
            t = test[task]
            mean, std = np.array(norm[task]["mean"]), np.array(norm[task]["std"])
            preds = []
            for i in range(0, len(t["target"]), 512):
                if task == "push":
                    p = net.push(to_tensor(t["begin"][i:i + 512], device), to_tensor(t["end"][i:i + 512], device))
                else:
                    p = net.poke(to_tensor(t["images"][i:i + 512], device))
                preds.append(p.cpu().numpy())
            pred = np.concatenate(preds)
            target_n = (t["target"] - mean) / std
            out[f"{task}_mse"] = float(((pred - target_n) ** 2).mean())
            err = (pred * std + mean - t["target"]) ** 2  # in the target's own units
            if task == "push":
                out["push_mse_m"] = float(err.mean())
            else:
                out["poke_mse_slope"], out["poke_mse_intercept"] = float(err[:, 0].mean()), float(err[:, 1].mean())
    net.train(was_training)
    return out


def improved(selected: dict, scores: dict, metrics: dict, it: int) -> list[str]:
    """Record in ``selected`` each task whose validation figure (``scores``) beats its best so
    far, with iteration ``it`` and that task's test ``metrics``; returns those tasks."""
    better = []
    for task, (name, sign) in SELECT_BY.items():
        if name not in scores:
            continue
        if task not in selected or sign * scores[name] > sign * selected[task][f"val_{name}"]:
            selected[task] = {"iteration": it, f"val_{name}": scores[name],
                              **{k: v for k, v in metrics.items() if k.startswith(task)}}
            better.append(task)
    return better


class TrainingDiverged(RuntimeError):
    """The loss left the finite numbers; the message names the iteration."""


def _device(cfg: TrainConfig):
    import torch

    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda asked for, but torch sees no CUDA device; use --device cpu or auto")
    return torch.device("cuda" if cfg.device == "auto" and torch.cuda.is_available() else
                        ("cpu" if cfg.device == "auto" else cfg.device))


def optimiser(cfg: TrainConfig, net):
    """The optimiser and its schedule: linear warm-up (if any), then x0.1 every lr_step steps."""
    import torch

    if cfg.optimizer == "adam":
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    else:
        opt = torch.optim.RMSprop(net.parameters(), lr=cfg.lr, alpha=cfg.decay, momentum=cfg.momentum)

    def lr_factor(i: int) -> float:  # i optimizer steps taken so far
        ramp = min(1.0, (i + 1) / cfg.warmup) if cfg.warmup else 1.0
        return ramp * 0.1 ** (i // cfg.lr_step)

    return opt, torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)


class WeightAverage:
    """An exponential moving average of a net's weights and BatchNorm statistics (``--ema``):
    a copy of the net, moved after each optimiser step a share 1 - d of the way to the net,
    d = min(decay, (1 + n) / (10 + n)) at the n-th update, so the first updates mostly copy
    and the random start is soon forgotten. Counters (BatchNorm's batch count) are copied."""

    def __init__(self, net, decay: float):
        import copy

        self.net = copy.deepcopy(net).eval()
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.decay, self.updates = decay, 0

    def update(self, net) -> None:
        import torch

        self.updates += 1
        keep = min(self.decay, (1 + self.updates) / (10 + self.updates))
        with torch.no_grad():
            for mine, theirs in zip(self.net.state_dict().values(), net.state_dict().values(), strict=True):
                if mine.is_floating_point():
                    mine.lerp_(theirs, 1 - keep)
                else:
                    mine.copy_(theirs)

    def state_dict(self) -> dict:
        return {"net": self.net.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.updates = state["updates"]


def for_re_estimation(net, dropout: bool = False):
    """``net`` (in place) in training mode with every BatchNorm average emptied and set to
    become the plain mean of the batches passed next, dropout on only when ``dropout``."""
    import torch

    net.train()
    for m in net.modules():
        if isinstance(m, torch.nn.Dropout) and not dropout:
            m.eval()
        elif isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.reset_running_stats()
            m.momentum = None  # a cumulative average over the batches passed
    return net


def refreshed(cfg: TrainConfig, net, dev: dict, it: int, device, precision: str):
    """A one-process copy of ``net`` whose BatchNorm averages are the plain mean of the
    statistics of ``cfg.bn_refresh`` training batches (``dev``: task -> device tensors), each
    of ``cfg.batch`` distinct rows of every task, passed as training passes them (one tower
    pass over every task's images) with dropout off; drawn from a stream of their own keyed by
    the seed and iteration ``it``, so training's batches are untouched. Weights are unchanged."""
    import torch

    from pushgrasp.learn.model import MultiTaskNet

    with torch.random.fork_rng(devices=[]):  # its initial weights, overwritten next, must not move training's stream
        copy = MultiTaskNet(net.preset, net.tasks, head_norm=net.head_norm, modality=net.modality)
    copy.load_state_dict(net.state_dict())  # a GlobalBatchNorm's state loads into a plain BatchNorm
    copy = for_re_estimation(for_device(copy, device))
    rng = np.random.default_rng([BN_SALT, cfg.seed, it])
    with torch.no_grad(), autocast(device, precision):
        for _ in range(cfg.bn_refresh):
            b = {t: _batch(a, rng.permutation(len(next(iter(a.values()))))[:cfg.batch], t, None)
                 for t, a in dev.items()}
            joint_losses(copy, b, device)
    return copy.eval()


def resolved_precision(precision: str, device) -> str:
    """fp32 or bf16: what ``precision`` (PRECISIONS) means on ``device``."""
    import torch

    if precision != "auto":
        return precision
    return "bf16" if device.type == "cuda" and torch.cuda.is_bf16_supported() else "fp32"


def autocast(device, precision: str):
    """The context the forward pass runs in: bfloat16 autocast for bf16, nothing for fp32."""
    import torch

    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def for_device(net, device):
    """``net`` on ``device``; on a GPU with channels-last weights, the layout of the images as
    they are stored (NHWC, which ``to_tensor`` hands on without a copy), so convolutions take
    the GPU's fastest kernels. On a CPU nothing else changes."""
    import torch

    net = net.to(device)
    return net.to(memory_format=torch.channels_last) if device.type == "cuda" else net


def train_step(cfg: TrainConfig, loss_of, opt, sched, dev: dict, stats: dict, rng, ranks, it: int,
               cast) -> dict:
    """One iteration: a batch of every task (this rank's share of the global one), the joint
    loss under ``cast`` (``autocast``), one optimiser step; the log row (losses averaged over the ranks)."""
    import torch

    from pushgrasp.learn import augment

    b = {}
    for t in dev:
        idx = rng.integers(0, len(next(iter(dev[t].values()))), cfg.batch)
        g = augment.sample(cfg.batch, rng) if cfg.augment else None
        b[t] = _batch(dev[t], ranks.share(idx), t, None if g is None else ranks.share(g))
    for t, (mean, std) in stats.items():
        b[t]["target"] = (b[t]["target"] - mean) / std
    with cast:
        losses = loss_of(b)
    loss = sum(losses.values())
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    sched.step()
    loss = ranks.mean(loss)
    if not torch.isfinite(loss):
        raise TrainingDiverged(f"the loss became {loss.item()} at iteration {it}; lower --lr")
    return {"iteration": it, "lr": sched.get_last_lr()[0], "loss": loss.item(),
            **{f"loss_{k}": ranks.mean(v).item() for k, v in losses.items()}}


LOGGED = [  # the test (and val_) figures of each row of metrics.csv
    "grasp_error", "grasp_balanced_error", "grasp_auc", "grasp_loss", "push_mse", "push_mse_m",
    "poke_mse", "poke_mse_slope", "poke_mse_intercept"]


class _Log:
    """metrics.csv (and TensorBoard where installed), a row per evaluation."""

    def __init__(self, out: Path, with_val: bool, resumed_at: int = 0):
        columns = ["iteration", "lr", "loss", "loss_grasp", "loss_push", "loss_poke", *LOGGED,
                   *(f"val_{k}" for k in LOGGED if with_val), "seconds"]
        path = out / "metrics.csv"
        kept = []
        if resumed_at and path.is_file():  # the rows up to the state resumed from; later ones are redone
            with open(path, newline="") as f:
                kept = [r for r in csv.DictReader(f) if int(r["iteration"]) <= resumed_at]
        self.file = open(path, "w", newline="")
        self.csv = csv.DictWriter(self.file, fieldnames=columns)
        self.csv.writeheader()
        self.csv.writerows(kept)
        self.board = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.board = SummaryWriter(str(out / "tensorboard"))
        except ImportError:
            pass

    def write(self, row: dict) -> None:
        self.csv.writerow(row)
        self.file.flush()
        if self.board:
            for k, v in row.items():
                if k != "iteration":
                    self.board.add_scalar(k, v, row["iteration"])

    def close(self) -> None:
        self.file.close()
        if self.board:
            self.board.close()


NOT_RESULT_FIELDS = ("out", "threads", "device", "overwrite", "compile")  # what a run's result does not depend on
# Fields added after runs of record were made, with the value those runs had: a run at that
# value is the run it was before, so its folder resumes and its sweep key does not change.
ADDED_FIELDS = {"modality": "rgb", "precision": "auto", "ema": 0.0, "bn_refresh": 0}
STATE = "state.pt"  # the full training state at the last evaluation, while a run is unfinished
RUN_OUTPUTS = ("config.json", "metrics.csv", "metrics.json", "model*.safetensors", "tensorboard", STATE)


def _save_state(out: Path, it: int, net, opt, sched, rng, progress: dict, avg: WeightAverage | None) -> None:
    """Everything the next iterations depend on, written atomically: weights (and their
    average), optimiser and schedule, the data order's and dropout's random states, the
    validation choices so far."""
    import torch

    state = {"iteration": it, "net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
             **({"avg": avg.state_dict()} if avg else {}),
             "rng": json.dumps(rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
             "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
             "progress": json.dumps(progress)}
    tmp = out / f".{STATE}.{os.getpid()}.tmp"
    torch.save(state, tmp)
    os.replace(tmp, out / STATE)


def _load_state(out: Path, net, opt, sched, rng, avg: WeightAverage | None) -> tuple[int, dict]:
    """Restore a run from RUN/state.pt; returns (the iteration it was saved at, progress)."""
    import torch

    state = torch.load(out / STATE, weights_only=True)
    net.load_state_dict(state["net"])
    if avg:
        avg.load_state_dict(state["avg"])
    opt.load_state_dict(state["opt"])
    sched.load_state_dict(state["sched"])
    rng.bit_generator.state = json.loads(state["rng"])
    torch.set_rng_state(state["torch_rng"])
    if state["cuda_rng"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda_rng"])
    return state["iteration"], json.loads(state["progress"])


def _prepare_run_folder(cfg: TrainConfig) -> tuple[Path, bool]:
    """The run folder and whether to resume it: an unfinished run of the same configuration
    (a state.pt and no metrics.json) resumes; otherwise a previous run's outputs are deleted,
    and a run of another configuration is refused unless --overwrite (so a folder never shows
    one run's config beside another's model)."""
    import shutil

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    old_path = out / "config.json"
    if old_path.is_file():
        try:
            old = json.loads(old_path.read_text())
        except json.JSONDecodeError:
            old = {}
        new = json.loads(json.dumps(dataclasses.asdict(cfg)))  # as config.json holds it: tuples as lists
        diff = {k: (old.get(k, ADDED_FIELDS.get(k)), v) for k, v in new.items()
                if k not in NOT_RESULT_FIELDS and old.get(k, ADDED_FIELDS.get(k)) != v}
        if diff and not cfg.overwrite:
            raise ValueError(f"{out} holds a run of another configuration (old, new: {diff}); use another --out "
                             f"or --overwrite to replace it")
        if not diff and (out / STATE).is_file() and not (out / "metrics.json").is_file():
            return out, True
    for pattern in RUN_OUTPUTS:
        for p in out.glob(pattern):
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    return out, False


def _evaluation(cfg: TrainConfig, out: Path, net, norm: dict, test: dict, val: dict, selected: dict,
                it: int, device) -> dict:
    """Test (and validation) figures at iteration ``it``; a task's checkpoint when its
    validation figure improved. Returns the figures for the log row."""
    from pushgrasp.learn import checkpoint

    metrics = evaluate(net, test, norm, device)
    row = dict(metrics)
    if val:
        scores = evaluate(net, val, norm, device)
        row |= {f"val_{k}": v for k, v in scores.items()}
        for task in improved(selected, scores, metrics, it):
            checkpoint.save(out / f"model-{task}.safetensors", net, norm,
                            extra={"counts": cfg.counts, "iteration": it, "selected_by": task})
    return row


def machine(device) -> dict:
    """What, beside the configuration, decides a run's bits: the device, the torch threads, and
    on a CPU its model and the vector instructions torch uses. The math libraries pick their
    kernels by instruction set, and kernels for different sets round differently (for the
    small net's forward pass, oneDNN's AVX2 and AVX-512 paths differ by about 5e-8), so runs
    repeat bit for bit only on CPUs of one kind."""
    import torch

    info = {"resolved_device": str(device), "torch_threads": torch.get_num_threads()}
    if device.type == "cpu":
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:  # not Linux
            cpuinfo = ""
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.splitlines() if ln.startswith("model name")]
        info |= {"cpu": names[0] if names else "unknown", "cpu_capability": torch.backends.cpu.get_cpu_capability()}
    return info


def _start(cfg: TrainConfig, ranks, device, net, opt, sched, rng, precision: str,
           avg: WeightAverage | None) -> tuple:
    """Rank 0 prepares the run folder; every rank learns whether to resume, and from what."""
    out, resume = _prepare_run_folder(cfg) if ranks.main else (Path(cfg.out), False)
    if ranks.main:
        record = dataclasses.asdict(cfg) | machine(device) | {"resolved_precision": precision}
        (out / "config.json").write_text(json.dumps(record, indent=1))
    resume = ranks.broadcast(resume)
    done, progress = _load_state(out, net, opt, sched, rng, avg) if resume else (0, {})
    return out, done, progress


def run(cfg: TrainConfig) -> dict:
    """Train as ``cfg`` says; returns the final test metrics (also in RUN/metrics.json), on
    every rank but 0 of a torchrun an empty dict."""
    import torch
    from tqdm import tqdm

    from pushgrasp.learn import checkpoint, distributed
    from pushgrasp.learn.model import MultiTaskNet

    device = _device(cfg)
    ranks = distributed.setup(device.type == "cuda")
    if cfg.batch % ranks.world:
        raise ValueError(f"--batch {cfg.batch} does not split into {ranks.world} equal shares, one per process")
    train, val, test = load_training_data(cfg)
    truth_train = {t: split_truth(a) for t, a in train.items()}
    truth_test = {t: split_truth(a) for t, a in test.items()}
    for arrays in val.values():
        split_truth(arrays)
    norm = normalisation(train, cfg.augment)
    ceiling = ceilings(train, test, truth_train, truth_test, norm)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    net = for_device(MultiTaskNet(cfg.arch, tuple(train), head_norm=cfg.head_norm, modality=cfg.modality), device)
    precision = resolved_precision(cfg.precision, device)
    if ranks.world > 1:
        distributed.global_batchnorm(net)
    opt, sched = optimiser(cfg, net)
    avg = WeightAverage(net, cfg.ema) if cfg.ema else None
    shown = avg.net if avg else net  # the weights evaluated, chosen and saved
    out, done, progress = _start(cfg, ranks, device, net, opt, sched, rng, precision, avg)
    loss_of = distributed.loss_module(net, device, ranks)
    if cfg.compile:
        loss_of = torch.compile(loss_of)
    # The training data live on the device, and each batch is gathered there: no loader, no
    # copy per step (40K grasp patches are 0.5 GB; on a CPU this changes nothing).
    dev = {task: {k: torch.as_tensor(v).to(device) for k, v in arrays.items()} for task, arrays in train.items()}
    stats = {task: (torch.tensor(n["mean"], device=device), torch.tensor(n["std"], device=device))
             for task, n in norm.items()}
    selected: dict = progress.get("selected", {})  # task -> the iteration its validation figure chose
    figures = progress.get("figures", {})
    log = _Log(out, bool(val), resumed_at=done) if ranks.main else None
    start = time.perf_counter() - progress.get("seconds", 0.0)
    judged = shown  # what the last evaluation scored: with --bn-refresh, shown with re-estimated averages
    bar = tqdm(range(done + 1, cfg.iters + 1), desc="train-mtl", unit="it", initial=done, total=cfg.iters,
               mininterval=0.1 if sys.stderr.isatty() else 30, disable=not ranks.main)
    try:
        for it in bar:
            row = train_step(cfg, loss_of, opt, sched, dev, stats, rng, ranks, it, autocast(device, precision))
            if avg:
                avg.update(net)
            if ranks.main and (it % cfg.eval_every == 0 or it == cfg.iters):
                judged = refreshed(cfg, shown, dev, it, device, precision) if cfg.bn_refresh else shown
                figures = _evaluation(cfg, out, judged, norm, test, val, selected, it, device)
                row |= figures | {"seconds": time.perf_counter() - start}
                log.write(row)
                _save_state(out, it, net, opt, sched, rng, {"selected": selected, "figures": figures,
                                                             "seconds": row["seconds"]}, avg)
            bar.set_postfix({k: f"{v:.3f}" for k, v in row.items() if k.startswith("loss")}, refresh=False)
    finally:
        if log:
            log.close()
    del loss_of  # across ranks it holds the process group, which close must end
    distributed.close(ranks)
    if not ranks.main:
        return {}
    seconds = time.perf_counter() - start
    if cfg.bn_refresh and judged is shown:  # resumed after its last evaluation, so none ran here
        judged = refreshed(cfg, shown, dev, cfg.iters, device, precision)
    checkpoint.save(out / checkpoint.CHECKPOINT, judged, norm,
                    extra={"counts": cfg.counts, "iters": cfg.iters, "seconds": seconds})
    final = figures | ceiling | {"iterations": cfg.iters, "seconds": seconds, "selected": selected,
                                 **{f"{name}_counts": {t: len(next(iter(a.values()))) for t, a in split.items()}
                                    for name, split in (("train", train), ("test", test), ("val", val))}}
    tmp = out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(final, indent=1))
    os.replace(tmp, out / "metrics.json")  # the run is finished once this exists
    (out / STATE).unlink(missing_ok=True)
    return final


def _error(message: str) -> None:
    """Print train-mtl's error in one write, saying which rank when torchrun started several
    (each rank reports its own; they may fail alike or not)."""
    world = os.environ.get("WORLD_SIZE", "1")
    who = f" (rank {os.environ.get('RANK', '?')} of {world})" if world != "1" else ""
    sys.stderr.write(f"train-mtl: error{who}: {message}\n")
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(TrainConfig, prog="train-mtl", description=__doc__.split("\n\n")[0])
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from pushgrasp.dataset.reader import DatasetError

    m = None
    try:
        cfg = build(TrainConfig, a)
        m = run(cfg)
    except (ValueError, FileNotFoundError, DatasetError, TrainingDiverged) as err:
        _error(str(err))
    except OSError as err:  # a full disk, a folder that vanished
        _error(f"{err.strerror or err}: {err.filename or a.out}")
    if m is None:
        # Here, not in the except clauses: the error's traceback, gone by now, held the frames
        # that hold the process group (a torchrun's), whose threads must end before the exit.
        if "torch" in sys.modules:  # else no group was joined, and none is loaded to leave
            from pushgrasp.learn import distributed

            distributed.leave()
        return 2
    if not m:  # a rank of a torchrun other than 0: rank 0 reports
        return 0
    shown = {k: round(v, 4) for k, v in m.items()
             if k in ("grasp_error", "push_mse", "push_mse_ceiling", "push_mse_mean", "poke_mse", "poke_mse_ceiling",
                      "poke_mse_mean")}
    print(f"train-mtl: {m['iterations']} iterations in {m['seconds']:.0f} s; test {shown or '(no test data)'} "
          f"-> {Path(cfg.out) / 'metrics.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

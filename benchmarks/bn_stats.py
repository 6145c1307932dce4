"""Is a grasp model that scores a coin flip held back by its weights or by its BatchNorm statistics?

    $ .venv/bin/python benchmarks/bn_stats.py RUN [RUN ...] [--batches 20]

A reading of trained run folders (``train-mtl --out RUN`` with ``--val-share``); nothing is
trained. Evaluation runs the net in eval mode, where every BatchNorm layer uses the running
averages of batch statistics gathered during training. Those can be wrong in two ways: stale
(the weights moved faster than the averages followed) or shifted (the head's dropout, active
in training and off in evaluation, changes the variance reaching the next layer's BatchNorm).
The same weights are scored with four sets of statistics:

- ``running``: as saved (what train-mtl reports);
- ``re-estimated, dropout on``: averages recomputed over ``--batches`` training batches with the
  weights fixed, dropout active as in training (cures staleness only);
- ``re-estimated, dropout off``: the same with dropout off, as at evaluation (cures both);
- ``batch``: each evaluation batch of 128 normalised by its own statistics, dropout off
  (transductive: a diagnosis, never a model's figure).

For each it prints the grasp AUC on the validation objects and on the test split, and the
share of the grasp head's hidden ReLUs that are zero on every validation patch.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np


def bn_layers(net) -> list:
    import torch

    return [m for m in net.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]


def re_estimated(net, train: dict, batches: int, dropout: bool, seed: int = 0):
    """A copy of ``net`` whose BatchNorm averages are the plain mean of ``batches`` training
    batches' statistics (weights unchanged)."""
    import torch

    from pushgrasp.learn.model import to_tensor
    from pushgrasp.learn.train import for_re_estimation

    net = for_re_estimation(copy.deepcopy(net), dropout)
    rng = np.random.default_rng(seed)
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)  # dropout's masks, when on: the same reading every time
        for _ in range(batches):
            idx = np.sort(rng.choice(len(train["images"]), size=128, replace=False))
            net.grasp(to_tensor(train["images"][idx], "cpu"))
    return net.eval()


def batch_stats(net):
    """A copy of ``net`` that normalises by each batch's own statistics, dropout off."""
    net = copy.deepcopy(net).eval()
    for m in bn_layers(net):
        m.track_running_stats = False
        m.running_mean = m.running_var = None
    return net


def figures(net, val: dict, test: dict) -> tuple[float, float, float]:
    """Validation AUC, test AUC (batches of 128), and the dead share of the head on val patches."""
    import torch

    from pushgrasp.learn.model import to_tensor
    from pushgrasp.learn.train import roc_auc

    def auc(d):  # not train.evaluate: its batches of 512 would change what each batch's own statistics are
        picked = []
        with torch.no_grad():
            for i in range(0, len(d["images"]), 128):
                logits = net.grasp(to_tensor(d["images"][i:i + 128], "cpu")).numpy()
                picked.append(logits[np.arange(len(logits)), d["angle"][i:i + 128]])
        return roc_auc(np.concatenate(picked), d["success"] > 0.5)

    relus = [m for m in net.grasp_head if isinstance(m, torch.nn.ReLU)]
    alive = [None] * len(relus)

    def seen(k):
        def hook(_m, _i, o):
            fired = (o > 0).any(dim=0)
            alive[k] = fired if alive[k] is None else alive[k] | fired
        return hook

    hooks = [m.register_forward_hook(seen(k)) for k, m in enumerate(relus)]
    v = auc(val)
    for h in hooks:
        h.remove()
    dead = float(1 - torch.cat(alive).float().mean())
    return v, auc(test), dead


def main() -> None:
    import torch

    from pushgrasp.learn.checkpoint import load
    from pushgrasp.learn.train import TrainConfig, load_training_data

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--batches", type=int, default=20, help="training batches the averages are re-estimated over")
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    print("| run | statistics | validation AUC | test AUC | dead head units (validation patches) |")
    print("| --- | --- | --- | --- | --- |")
    for run in a.runs:
        cfg = json.loads((run / "config.json").read_text())
        known = {k: v for k, v in cfg.items() if k in TrainConfig.__dataclass_fields__}
        known["data"] = tuple(known["data"])
        c = TrainConfig(**{**known, "out": str(run), "n_push": 0, "n_poke": 0})
        if not c.val_share:
            raise SystemExit(f"{run} was trained without --val-share: there is no validation set to read")
        train, val, test = load_training_data(c)
        net, _ = load(run)
        for name, n in (("running", net),
                        ("re-estimated, dropout on", re_estimated(net, train["grasp"], a.batches, True)),
                        ("re-estimated, dropout off", re_estimated(net, train["grasp"], a.batches, False)),
                        ("batch (transductive)", batch_stats(net))):
            v, t, dead = figures(n, val["grasp"], test["grasp"])
            print(f"| {run.name} | {name} | {v:.3f} | {t:.3f} | {dead:.2f} |", flush=True)


if __name__ == "__main__":
    main()

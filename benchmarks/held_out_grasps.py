"""How well trained grasp heads score the grasps of the objects ``--val-share`` holds out.

    $ .venv/bin/python benchmarks/held_out_grasps.py --data nh20 r20 \
          --runs h1r4/model-grasp.safetensors c1r4/model-grasp.safetensors [--val-share 0.1]

For each folder of ``--data`` on its own, the training-split grasps whose objects
``train-mtl --val-share`` holds out of training (the same objects for every run, chosen by a
hash of their ids), scored by each run's grasp head at the grasp's own angle: one line per
folder and run with the rows, the share that held, and ``train-mtl``'s own test figures on
them (error at 0.5, AUC). A run folder means its final weights (``model.safetensors``); its
``model-grasp.safetensors`` holds the iteration its validation chose, the weights
``evaluate-in-sim`` runs when given that file. A run trained with that share on that folder
chose that iteration on up to ``--val-max`` (1,000) of these rows, so its figures on them lean
a little its way.
"""

from __future__ import annotations

import argparse
import logging


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", nargs="+", required=True, help="folders of grasp shards, each scored on its own")
    p.add_argument("--runs", nargs="+", required=True, help="train-mtl runs or checkpoints with a grasp head")
    p.add_argument("--val-share", type=float, default=0.1, help="the share of objects held out, as train-mtl's")
    p.add_argument("--modality", default="rgb", help="the runs' --modality (rgb or rgbd)")
    args = p.parse_args()
    if not 0 < args.val_share < 1:
        p.error(f"--val-share must be in (0, 1), got {args.val_share}")

    import torch

    from pushgrasp.learn.checkpoint import load
    from pushgrasp.learn.train import TrainConfig, evaluate, load_training_data

    torch.set_num_threads(1)
    logging.getLogger("pushgrasp.learn.train").setLevel(logging.ERROR)  # its notes on test shards are train-mtl's
    nets = {}
    for run in args.runs:
        net, norm = load(run)
        if "grasp" not in net.tasks:
            p.error(f"{run} has no grasp head")
        nets[run] = (net, norm)
    for folder in args.data:
        # train-mtl's own validation rows, every one of them (not its --val-max sample)
        cfg = TrainConfig(data=(folder,), out="", n_grasp=1, modality=args.modality, val_share=args.val_share,
                          val_max=2**62)
        rows = load_training_data(cfg)[1].get("grasp")
        if rows is None:
            print(f"{folder}: no object of its training split falls in the share {args.val_share}")
            continue
        n = len(rows["success"])
        for run, (net, norm) in nets.items():
            m = evaluate(net, {"grasp": rows}, norm, "cpu")
            print(f"{folder}  {run}: {n} grasps, {rows['success'].mean():.1%} held; "
                  f"error {m['grasp_error']:.3f}, AUC {m['grasp_auc']:.3f}")


if __name__ == "__main__":
    main()

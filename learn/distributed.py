"""Training on several processes with torchrun: one global batch, split between the ranks.

    $ torchrun --nproc-per-node 2 -m pushgrasp.learn.train --data data --n-grasp 5000 --out runs/g

``train-mtl`` reads torchrun's RANK, WORLD_SIZE and LOCAL_RANK. Every rank draws the same
global batch of every task (the data order's generator is seeded alike) and trains on its
share of it; DistributedDataParallel averages the gradients, and BatchNorm's statistics are
taken over the whole global batch (``GlobalBatchNorm``, which also runs on CPU, where torch's
SyncBatchNorm does not). So the losses and the gradient mean what they mean in one process,
up to float rounding and to dropout, whose masks each rank draws for its own share. Only rank
0 evaluates and writes the run folder. gloo on CPU, NCCL on GPUs.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import torch
from torch import nn


@dataclasses.dataclass(frozen=True)
class Ranks:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """Whether this process writes the run folder and evaluates."""
        return self.rank == 0

    def share(self, global_batch: np.ndarray) -> np.ndarray:
        """This rank's part of a global batch (its first axis split into ``world`` equal parts)."""
        if self.world == 1:
            return global_batch
        return np.split(global_batch, self.world)[self.rank]

    def mean(self, value: torch.Tensor) -> torch.Tensor:
        """The mean over the ranks of a per-rank figure (a loss, for the log)."""
        if self.world == 1:
            return value
        value = value.detach().clone()
        torch.distributed.all_reduce(value)
        return value / self.world

    def broadcast(self, obj):
        """Rank 0's ``obj`` on every rank."""
        if self.world == 1:
            return obj
        box = [obj]
        torch.distributed.broadcast_object_list(box, src=0)
        return box[0]


def setup(use_cuda: bool) -> Ranks:
    """The ranks torchrun started (a single process without it); joins the process group."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return Ranks()
    ranks = Ranks(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    if not torch.distributed.is_initialized():
        # Imported first, not later by the optimiser or DistributedDataParallel: in torch 2.13,
        # once torch._dynamo is imported after the group is joined, destroy_process_group no
        # longer ends the group's threads, which then run into the interpreter's shutdown,
        # where a rank now and then aborted ("terminate called without an active exception").
        from torch import _dynamo  # noqa: F401

        torch.distributed.init_process_group("nccl" if use_cuda else "gloo")
    return ranks


def close(ranks: Ranks) -> None:
    """Leave the process group once every rank is done with it (they meet at a barrier first).
    With nothing left holding the group (``setup``; the loss module deleted first), its threads
    end here, before the interpreter shuts down."""
    if ranks.world > 1 and torch.distributed.is_initialized():
        torch.distributed.barrier()
        leave()


def leave() -> None:
    """Leave the process group, if this process joined one, without the barrier ``close``
    waits at: for a rank that stops on an error, so that the group's threads end before the
    interpreter shuts down, whatever the other ranks are doing."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


class GlobalBatchNorm(nn.modules.batchnorm._BatchNorm):
    """BatchNorm over the union of every rank's batch: per-channel sums and sums of squares
    summed over the ranks by a differentiable all-reduce. Same parameters and buffers as
    BatchNorm1d/2d, so its state loads into a one-process network."""

    def _check_input_dim(self, x: torch.Tensor) -> None:
        if x.dim() < 2:
            raise ValueError(f"expected at least 2D input, got {x.dim()}D")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return nn.functional.batch_norm(x, self.running_mean, self.running_var, self.weight, self.bias,
                                            False, 0.0, self.eps)
        dims = [0, *range(2, x.dim())]
        c = x.shape[1]
        shape = [1, c] + [1] * (x.dim() - 2)
        count = torch.full((1,), x.numel() / c, dtype=x.dtype, device=x.device)
        total = _sum_over_ranks(torch.cat([x.sum(dims), count]))
        n = total[c]
        mean = total[:c] / n
        centred = x - mean.view(shape)  # two passes, as BatchNorm's own, for its precision
        var = _sum_over_ranks((centred * centred).sum(dims)) / n
        with torch.no_grad():
            self.num_batches_tracked += 1
            self.running_mean.mul_(1 - self.momentum).add_(self.momentum * mean)
            self.running_var.mul_(1 - self.momentum).add_(self.momentum * var * n / (n - 1))
        x_hat = centred / torch.sqrt(var.view(shape) + self.eps)
        return x_hat * self.weight.view(shape) + self.bias.view(shape)


def _sum_over_ranks(t: torch.Tensor) -> torch.Tensor:
    """The sum of ``t`` over the ranks, differentiable (its gradient is summed back)."""
    import warnings

    from torch.distributed.nn.functional import all_reduce

    with warnings.catch_warnings():  # its suggested successor does not carry gradients
        warnings.simplefilter("ignore", FutureWarning)
        return all_reduce(t)


def global_batchnorm(module: nn.Module) -> nn.Module:
    """``module`` with every BatchNorm1d/2d replaced by a GlobalBatchNorm holding its state."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm1d | nn.BatchNorm2d):
            new = GlobalBatchNorm(child.num_features, child.eps, child.momentum, child.affine,
                                  child.track_running_stats)
            new.load_state_dict(child.state_dict())
            setattr(module, name, new.to(child.weight.device))
        else:
            global_batchnorm(child)
    return module


class JointLoss(nn.Module):
    """The joint loss of a batch as a module, so that DistributedDataParallel can wrap it."""

    def __init__(self, net: nn.Module, device):
        super().__init__()
        self.net, self.device = net, device

    def forward(self, batch: dict) -> dict:
        from pushgrasp.learn.train import joint_losses

        return joint_losses(self.net, batch, self.device)


def loss_module(net: nn.Module, device, ranks: Ranks) -> nn.Module:
    """The joint loss of ``net``: wrapped in DistributedDataParallel across several ranks
    (``net``'s BatchNorm layers made global first, before an optimiser holds its parameters)."""
    module = JointLoss(net, device)
    if ranks.world == 1:
        return module
    ids = [ranks.local_rank] if torch.device(device).type == "cuda" else None
    return nn.parallel.DistributedDataParallel(module, device_ids=ids)

"""The multitask ConvNet of the paper: shared conv1-3, grasp / push (siamese) / poke heads.

    >>> net = MultiTaskNet("small", tasks=("grasp", "push"))
    >>> net.grasp(patches)                     # (B, 18) logits, patches (B, 3, 64, 64) float
    >>> net.push(image_begin, image_end)       # (B, 5)
    >>> MultiTaskNet("small", modality="rgbd")  # inputs (B, 4, 64, 64): RGB and the height seen

Strides and pooling (the paper gives none): conv1 has stride 2 and each of conv1 and conv2
is followed by 2x2 max pooling; every conv is 'same'-padded. A 64x64 input then gives
conv1 32x32 -> pool 16x16 -> conv2 16x16 -> pool 8x8 -> conv3 8x8. Every kernel count and
size of the paper is kept in the ``paper`` preset; ``small`` keeps the structure and kernel
sizes with narrower layers, for CPUs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn

from pushgrasp.dataset.schema import MODALITIES

TASKS = ("grasp", "push", "poke")


@dataclasses.dataclass(frozen=True)
class Preset:
    conv: tuple[int, int, int]  # kernels of conv1, conv2, conv3 (sizes 11, 11, 5)
    grasp_fc: int  # the two hidden fc layers of the grasp head
    push_conv: int  # pu_conv1 kernels (size 5)
    push_fc: int
    poke_fc: int


PRESETS = {
    "paper": Preset(conv=(96, 256, 128), grasp_fc=512, push_conv=128, push_fc=128, poke_fc=128),
    "small": Preset(conv=(16, 32, 32), grasp_fc=64, push_conv=16, push_fc=32, poke_fc=32),
}
N_ANGLES = 18
FEATURE_HW = 8  # conv3 output side for 64x64 input


def _conv(cin: int, cout: int, k: int, stride: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


def _hidden(cin: int, cout: int, norm: bool) -> list[nn.Module]:
    """A head's hidden fc layer: Linear, then BatchNorm1d when ``norm`` (not in the paper)."""
    return [nn.Linear(cin, cout)] + ([nn.BatchNorm1d(cout)] if norm else [])


class MultiTaskNet(nn.Module):
    """Args: preset: 'paper' or 'small'. tasks: which heads exist (a subset of TASKS).
    head_norm: BatchNorm1d after each hidden fc layer of the heads (not in the paper: the
    paper's heads have none, and their ReLUs die in the first optimiser steps,
    docs/results.md "Leaving the plateau"). modality: 'rgb' (the paper's input) or 'rgbd' (a
    fourth input channel: the height seen, ``with_height``)."""

    def __init__(self, preset: str, tasks: tuple[str, ...] = TASKS, head_norm: bool = False,
                 modality: str = "rgb"):
        super().__init__()
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
        bad = [t for t in tasks if t not in TASKS]
        if bad or not tasks:
            raise ValueError(f"tasks must be a non-empty subset of {TASKS}, got {tasks}")
        if modality not in MODALITIES:
            raise ValueError(f"unknown modality {modality!r}; choose one of {', '.join(MODALITIES)}")
        self.preset, self.tasks = preset, tuple(t for t in TASKS if t in tasks)
        self.head_norm, self.modality = head_norm, modality
        p = PRESETS[preset]
        c1, c2, c3 = p.conv
        self.tower = nn.Sequential(
            *_conv(MODALITIES[modality], c1, 11, stride=2), nn.MaxPool2d(2),
            *_conv(c1, c2, 11), nn.MaxPool2d(2),
            *_conv(c2, c3, 5),
        )
        flat = c3 * FEATURE_HW * FEATURE_HW
        if "grasp" in self.tasks:
            self.grasp_head = nn.Sequential(
                nn.Flatten(), *_hidden(flat, p.grasp_fc, head_norm), nn.Dropout(0.5), nn.ReLU(inplace=True),
                *_hidden(p.grasp_fc, p.grasp_fc, head_norm), nn.Dropout(0.5), nn.ReLU(inplace=True),
                nn.Linear(p.grasp_fc, N_ANGLES))
        if "push" in self.tasks:
            self.push_conv = nn.Sequential(*_conv(c3, p.push_conv, 5))
            self.push_head = nn.Sequential(
                nn.Flatten(), *_hidden(2 * p.push_conv * FEATURE_HW * FEATURE_HW, p.push_fc, head_norm),
                nn.Dropout(0.5), nn.ReLU(inplace=True), nn.Linear(p.push_fc, 5))
        if "poke" in self.tasks:
            self.poke_head = nn.Sequential(
                nn.Flatten(), *_hidden(flat, p.poke_fc, head_norm), nn.ReLU(inplace=True),
                *_hidden(p.poke_fc, p.poke_fc, head_norm), nn.ReLU(inplace=True), nn.Linear(p.poke_fc, 2))

    def features(self, images: torch.Tensor) -> torch.Tensor:
        """(B, C, 64, 64) float images in [0, 1] (C: 3, or 4 with the height) -> (B, c3, 8, 8)
        shared features."""
        return self.tower(images)

    def _need(self, task: str) -> None:
        if task not in self.tasks:
            raise ValueError(f"this model has no {task} head (it was trained on {', '.join(self.tasks)})")

    def grasp_from(self, feats: torch.Tensor) -> torch.Tensor:
        return self.grasp_head(feats)

    def push_from(self, f_begin: torch.Tensor, f_end: torch.Tensor) -> torch.Tensor:
        return self.push_head(torch.cat([self.push_conv(f_begin), self.push_conv(f_end)], dim=1))

    def poke_from(self, feats: torch.Tensor) -> torch.Tensor:
        return self.poke_head(feats)

    def grasp(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, 3, 64, 64) -> (B, 18) logits of success at 0, 10, ..., 170 deg."""
        self._need("grasp")
        return self.grasp_from(self.features(patches))

    def push(self, begin: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
        """(B, 3, 64, 64) x 2 -> (B, 5) normalised action."""
        self._need("push")
        return self.push_from(self.features(begin), self.features(end))

    def poke(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, 64, 64) -> (B, 2) normalised (slope, intercept)."""
        self._need("poke")
        return self.poke_from(self.features(images))


def grasp_loss(logits: torch.Tensor, angle_index: torch.Tensor, success: torch.Tensor) -> torch.Tensor:
    """Sigmoid cross-entropy on the attempted angle's output only. logits (B, 18)."""
    picked = logits.gather(1, angle_index.long().view(-1, 1)).squeeze(1)
    return nn.functional.binary_cross_entropy_with_logits(picked, success.float())


def euclidean_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of half the squared Euclidean distance (Caffe's EuclideanLoss)."""
    return 0.5 * ((pred - target) ** 2).sum(dim=1).mean()


def with_height(images: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """uint8 (B, 64, 64, 3) images and (B, 64, 64) heights (mm) -> (B, 64, 64, 4), the input
    of an rgbd network: a height of 255 mm reads as 1, as a full colour channel does."""
    return np.concatenate([images, heights[..., None]], axis=-1)


def to_tensor(images, device) -> torch.Tensor:
    """uint8 (B, 64, 64, C) array -> float (B, C, 64, 64) in [0, 1] on ``device``."""
    t = torch.as_tensor(images, device=device)
    return t.permute(0, 3, 1, 2).float().div_(255.0)

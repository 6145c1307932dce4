"""Privileged predictors: how much of the push and poke labels any image model could explain.

    >>> from pushgrasp.learn.ceilings import push_ceiling, poke_ceiling
    >>> push_ceiling(train_truth, train_target, test_truth, test_target, norm)["push_mse_ceiling"]

Both read simulator truth that no image model sees, fit on the training rows of a run and
score on its test rows, in the same normalised units as the ConvNet's figures:

- push: a ridge regression of the action (in the window's frame) on the object's true
  motion (its position before and after in the window, the change of its yaw, its extent),
  with every product of two of those features.
- poke: the mean response of the training pokes of the same material.

Beside them, the mean predictor (the training mean, what a model that learnt nothing
answers) gives the other end of the scale.
"""

from __future__ import annotations

import numpy as np

RIDGE = 1e-3  # ridge penalty on standardised features
FEATURE_CLIP = 1e-6  # std floor when standardising


def _yaw(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def motion_features(pose_before: np.ndarray, pose_after: np.ndarray, centre: np.ndarray,
                    extent: np.ndarray) -> np.ndarray:
    """(N, F) features of the object's true motion: positions (m) before and after in the
    push window's frame, the displacement, its length and direction, the yaw change (sin,
    cos), the extent (m), and every pairwise product of these."""
    p0 = pose_before[:, :2] - centre
    p1 = pose_after[:, :2] - centre
    d = p1 - p0
    length = np.linalg.norm(d, axis=1, keepdims=True)
    direction = d / np.maximum(length, 1e-4)
    turn = (_yaw(pose_after[:, 3:]) - _yaw(pose_before[:, 3:]))[:, None]
    base = np.hstack([p0, p1, d, length, direction, np.sin(turn), np.cos(turn) - 1, extent[:, None],
                      extent[:, None] * direction])
    i, j = np.triu_indices(base.shape[1])
    return np.hstack([base, base[:, i] * base[:, j]])


def _ridge(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray) -> np.ndarray:
    mu, sd = x_train.mean(0), np.maximum(x_train.std(0), FEATURE_CLIP)
    a, b = (x_train - mu) / sd, (x_test - mu) / sd
    a1, b1 = np.c_[a, np.ones(len(a))], np.c_[b, np.ones(len(b))]
    reg = RIDGE * len(a) * np.eye(a1.shape[1])
    reg[-1, -1] = 0.0  # the intercept is not penalised
    w = np.linalg.solve(a1.T @ a1 + reg, a1.T @ y_train)
    return b1 @ w


def push_ceiling(train_truth: dict, train_target: np.ndarray, test_truth: dict, test_target: np.ndarray,
                 norm: dict) -> dict:
    """The motion regression's and the mean predictor's test MSE, normalised and in m².

    ``*_truth``: ``pose_before``, ``pose_after`` (N, 7), ``centre`` (N, 2), ``extent`` (N,);
    ``*_target``: (N, 5) actions in the window's frame, m; ``norm``: the run's push mean and std.
    """
    mean, std = np.array(norm["mean"]), np.array(norm["std"])
    feats = [motion_features(t["pose_before"], t["pose_after"], t["centre"], t["extent"])
             for t in (train_truth, test_truth)]
    pred_n = _ridge(feats[0], (train_target - mean) / std, feats[1])
    target_n = (test_target - mean) / std
    pred = pred_n * std + mean
    return {"push_mse_ceiling": float(((pred_n - target_n) ** 2).mean()),
            "push_mse_ceiling_m": float(((pred - test_target) ** 2).mean()),
            "push_mse_mean": float((target_n ** 2).mean()),
            "push_mse_mean_m": float(((mean - test_target) ** 2).mean())}


def poke_ceiling(train_material: np.ndarray, train_target: np.ndarray, test_material: np.ndarray,
                 test_target: np.ndarray, norm: dict) -> dict:
    """The per-material mean's and the mean predictor's test MSE, normalised, and each
    component's MSE in its own units for the ceiling ((N/mm)² for the slope, N² for the
    intercept). A material the training rows lack is predicted by the training mean."""
    mean, std = np.array(norm["mean"]), np.array(norm["std"])
    by_material = {m: train_target[train_material == m].mean(0) for m in np.unique(train_material)}
    pred = np.array([by_material.get(m, mean) for m in test_material]).reshape(test_target.shape)
    err = (pred - test_target) ** 2
    return {"poke_mse_ceiling": float((err / std**2).mean()),
            "poke_mse_ceiling_slope": float(err[:, 0].mean()),
            "poke_mse_ceiling_intercept": float(err[:, 1].mean()),
            "poke_mse_mean": float((((test_target - mean) / std) ** 2).mean())}

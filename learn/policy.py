"""The model policies of the registry (``pushgrasp.episodes.policies``): a trained network
choosing a grasp or a push from what the overhead camera sees.

    >>> chooser = make("grasp", "model", net=net)       # GraspChooser
    >>> action = chooser(obs, rng)                       # GraspAction, with its probability

The chooser samples ``candidates`` points on the object's image region (as collection
samples its one random point), crops the 64x64 patch around each, scores the 18 angles of
every patch with the grasp head, and returns the best (point, angle). With ``axes`` it also
scores the points of the silhouette's two principal axes (``axis_points``): its centroid,
where the heuristic grasps, and points at fixed fractions of the spread along each axis, so
that the heuristic's grasp is always among the model's choices.

With ``ensemble`` (more networks with grasp heads, e.g. trained on the same grasps from other
seeds) each (point, angle) is scored by the mean predicted success of all of them, as the
logit of that mean (``mean_success_logit``); each network reads the patches its own modality
asks for.

With ``veto`` (a probability) the chooser grasps where the heuristic does (the silhouette's
centroid, across its short axis) unless the network predicts that grasp succeeds less often
than ``veto``; then it takes its own best candidate, the same one it takes without ``veto``. The
network only vetoes the heuristic's grasp, so each episode is the heuristic's or the
network's own.

With ``near_axis`` (K angle steps) the network chooses only among the angles within K steps
(K x 10 degrees) of the heuristic's, across the silhouette's short axis; its points are drawn
and scored as without it.

With ``symmetries`` the score of each (patch, angle) is the mean logit over the eight
quarter turns and mirror images of the patch, each read at the angle that the transform
maps the grasp to (``learn.augment``). A top-down grasp's outcome does not change when the
whole scene is turned or mirrored, so the eight are eight views of one question; their mean
has less of the noise that an argmax over 1,152 scores otherwise picks out.
"""

from __future__ import annotations

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.episodes.policies import GraspAction, PushAction, centroid_grasp
from pushgrasp.episodes.scene import (
    PUSH_HEIGHT,
    PUSH_REACH,
    PUSH_Z_MAX,
    Observation,
    crop_height,
    principal_axes,
    push_window_center,
    samples_on_mask,
)

CANDIDATES = 64  # grasp points scored per choice (x 18 angles each)
AXIS_STEPS = (-1.5, -1.0, -0.5, 0.5, 1.0, 1.5)  # axis points, in standard deviations of the silhouette


def grasp_logits(net, patches: np.ndarray, device, symmetries: bool = False) -> np.ndarray:
    """(K, 18) grasp logits of uint8 patches (K, 64, 64, C); with ``symmetries``, the mean over the 8."""
    import torch

    from pushgrasp.learn import augment
    from pushgrasp.learn.model import to_tensor

    x = torch.as_tensor(patches)
    transforms = augment.ALL if symmetries else [(0, 0)]
    views = torch.cat([augment.images(x, np.tile(g, (len(x), 1))) for g in transforms])
    with torch.no_grad():  # one forward pass over every view; eval-mode BatchNorm keeps them apart
        out = net.grasp(to_tensor(views.numpy(), device)).cpu().numpy().reshape(len(transforms), len(x), -1)
    angle = torch.arange(S.N_ANGLES)
    # the grasp at angle a of the patch is the grasp at angle a' of the transformed patch
    moved = [augment.angles(angle, np.tile(g, (S.N_ANGLES, 1))).numpy() for g in transforms]
    return np.mean([o[:, m] for o, m in zip(out, moved, strict=True)], axis=0)


def success_probability(logit: float) -> float:
    """The predicted success of a grasp logit."""
    return float(1 / (1 + np.exp(-logit)))


def mean_success_logit(logits: np.ndarray) -> np.ndarray:
    """(M, ...) logits of M models -> (...) the logit of their mean predicted success, computed
    in log space (a mean of probabilities near 1 would round to 1 and tie)."""
    log_p = -np.logaddexp(0.0, -logits)  # log sigmoid(l)
    log_q = -np.logaddexp(0.0, logits)  # log (1 - sigmoid(l))
    m = np.log(len(logits))
    return (np.logaddexp.reduce(log_p, axis=0) - m) - (np.logaddexp.reduce(log_q, axis=0) - m)


def network_images(net, camera, rgb: np.ndarray, height: np.ndarray, points: np.ndarray, size: float) -> np.ndarray:
    """(K, 64, 64, C) uint8: the windows of ``size`` m centred on ``points`` (K, 2) of one frame,
    as ``net`` reads them (C = 4 for an rgbd network: the height seen, as collection stores it)."""
    from pushgrasp.learn.model import with_height

    images = np.stack([camera.crop(rgb, xy, size, S.IMAGE_SIZE) for xy in points])
    if net.modality == "rgb":
        return images
    return with_height(images, np.stack([crop_height(camera, height, xy, size) for xy in points]))


def axis_points(obs: Observation) -> np.ndarray:
    """(1 + 2 len(AXIS_STEPS), 2) table xy (m): the silhouette's centroid and the points ``AXIS_STEPS`` standard
    deviations from it along its major and its minor axis (not always on the silhouette: a
    ring's centroid is in its hole)."""
    centre, var, vecs = principal_axes(obs)
    steps = np.array(AXIS_STEPS)[:, None]
    along = [centre + steps * np.sqrt(max(var[i], 0.0)) * vecs[:, i] for i in (1, 0)]
    return np.vstack([centre[None], *along])


class GraspChooser:
    """Policy (observation, rng) -> the GraspAction with the highest predicted success."""

    def __init__(self, net, device="cpu", candidates: int = CANDIDATES, symmetries: bool = False,
                 axes: bool = False, ensemble: tuple = (), veto: float = 0.0, near_axis: int | None = None):
        if not 0.0 <= veto < 1.0:
            raise ValueError(f"veto is a predicted success in [0, 1), got {veto}")
        if near_axis is not None and not 0 <= near_axis < S.N_ANGLES // 2:
            raise ValueError(f"near_axis is a number of angle steps in [0, {S.N_ANGLES // 2}) "
                             f"({S.N_ANGLES // 2} or more is every angle: leave it out), got {near_axis}")
        for n in (net, *ensemble):
            if "grasp" not in n.tasks:
                raise ValueError(f"the checkpoint has no grasp head (it has {', '.join(n.tasks)})")
        self.net, self.device, self.candidates, self.symmetries = net, device, candidates, symmetries
        self.axes, self.ensemble, self.veto, self.near_axis = axes, tuple(ensemble), veto, near_axis

    def scores(self, obs: Observation, points: np.ndarray) -> np.ndarray:
        """(K, 18) grasp logits of the K table ``points``: the network's, or with an ensemble
        the logit of every network's mean predicted success."""
        logits, patches = [], {}  # patches of each modality, cropped once
        for net in (self.net, *self.ensemble):
            if net.modality not in patches:
                patches[net.modality] = network_images(net, obs.camera, obs.rgb, obs.height, points, S.PATCH_SIZE)
            logits.append(grasp_logits(net, patches[net.modality], self.device, self.symmetries))
        return logits[0] if len(logits) == 1 else mean_success_logit(np.stack(logits))

    def __call__(self, obs: Observation, rng: np.random.Generator) -> GraspAction:
        cands = np.array([xy for xy, _ in samples_on_mask(obs, rng, self.candidates)])
        if self.veto:  # after the draws, so a vetoed grasp gives way to the model's own choice
            centroid = centroid_grasp(obs)
            p = success_probability(self.scores(obs, centroid.xy[None])[0, centroid.angle_index])
            if p >= self.veto:
                return GraspAction(centroid.xy, centroid.angle_index, p)
        if self.axes:  # after the draws, so the sampled points are the same with and without
            cands = np.vstack([cands, axis_points(obs)])
        scores = self.scores(obs, cands)
        if self.near_axis is not None:
            turn = np.abs(np.arange(S.N_ANGLES) - centroid_grasp(obs).angle_index)
            scores = np.where(np.minimum(turn, S.N_ANGLES - turn) <= self.near_axis, scores, -np.inf)
        k, a = np.unravel_index(int(np.argmax(scores)), scores.shape)
        return GraspAction(cands[k], int(a), success_probability(scores[k, a]))


def grasp_model(net=None, checkpoint: str | None = None, device="cpu", candidates: int = CANDIDATES,
                symmetries: bool = False, axes: bool = False, threads: int = 0,
                ensemble: tuple = (), veto: float = 0.0, near_axis: int | None = None) -> GraspChooser:
    """The registry's grasp "model" policy, from a network or a train-mtl run (or its
    checkpoint file); ``threads`` > 0 sets torch's CPU threads first. ``ensemble``: more models
    whose predicted success is averaged with its own, networks beside ``net`` or runs and
    checkpoint files beside ``checkpoint``. ``veto``: grasp as the heuristic does unless the
    models predict its grasp succeeds less often than that. ``near_axis``: choose only among
    the angles within that many steps of the heuristic's. Its ``fingerprint`` is the first 24
    hex digits of the SHA-256 of the checkpoint's bytes (of every checkpoint's in turn, with an
    ensemble; None for networks given directly)."""
    fingerprint = None
    if net is None:
        import hashlib

        import torch

        from pushgrasp.learn.checkpoint import checkpoint_path, load

        if threads:
            torch.set_num_threads(threads)
        h = hashlib.sha256()
        for path in (checkpoint, *ensemble):
            h.update(checkpoint_path(path).read_bytes())
        net, ensemble = load(checkpoint)[0], tuple(load(path)[0] for path in ensemble)
        fingerprint = h.hexdigest()[:24]
    chooser = GraspChooser(net, device, candidates, symmetries, axes, ensemble, veto, near_axis)
    chooser.fingerprint = fingerprint
    return chooser


class PushModel:
    """Policy (observation with its goal, rng) -> the push the push head predicts, in the
    window collection would have framed the two images in, clipped to the reach."""

    def __init__(self, net, norm: dict, device="cpu"):
        if "push" not in net.tasks:
            raise ValueError(f"the checkpoint has no push head (it has {', '.join(net.tasks)})")
        self.net, self.device = net, device
        self.mean, self.std = np.array(norm["push"]["mean"]), np.array(norm["push"]["std"])

    def __call__(self, obs: Observation, rng: np.random.Generator) -> PushAction:
        import torch

        from pushgrasp.learn.model import to_tensor

        centre = push_window_center(obs.camera, obs.height, obs.goal_height)  # as in collection
        begin = network_images(self.net, obs.camera, obs.rgb, obs.height, centre[None], S.PUSH_WINDOW)
        end = network_images(self.net, obs.camera, obs.goal_rgb, obs.goal_height, centre[None], S.PUSH_WINDOW)
        with torch.no_grad():
            pred = self.net.push(to_tensor(begin, self.device), to_tensor(end, self.device))
        a = pred.cpu().numpy()[0] * self.std + self.mean + np.array([*centre, *centre, 0])
        a[:4] = np.clip(a[:4], -PUSH_REACH, PUSH_REACH)
        a[4] = float(np.clip(a[4], PUSH_HEIGHT[0], PUSH_Z_MAX))
        return PushAction(a[:2], a[2:4], float(a[4]))

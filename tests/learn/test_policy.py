import dataclasses

import numpy as np
import pytest
import torch

from pushgrasp.learn import augment, policy
from pushgrasp.learn.model import MultiTaskNet, to_tensor
from pushgrasp.learn.policy import AXIS_STEPS, GraspChooser, axis_points, grasp_logits, mean_success_logit


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return MultiTaskNet("small", ("grasp",)).eval()


def test_plain_logits_are_the_grasp_head(net):
    patches = np.random.default_rng(0).integers(0, 256, (5, 64, 64, 3), dtype=np.uint8)
    with torch.no_grad():
        direct = net.grasp(to_tensor(patches, "cpu")).numpy()
    np.testing.assert_allclose(grasp_logits(net, patches, "cpu"), direct, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("g", augment.ALL[1:])
def test_symmetric_score_follows_the_grasp_through_each_transform(net, g):
    """The mean over the 8 views of a patch, read at angle a, equals the mean over the 8 views
    of the transformed patch, read where the transform takes angle a. An untrained network is
    not symmetric itself, so this holds only if every view is read at the right angle."""
    patches = np.random.default_rng(1).integers(0, 256, (3, 64, 64, 3), dtype=np.uint8)
    moved = augment.images(torch.as_tensor(patches), np.tile(g, (3, 1))).numpy()
    a = np.arange(18)
    a_moved = augment.angles(torch.as_tensor(a), np.tile(g, (18, 1))).numpy()
    plain, turned = grasp_logits(net, patches, "cpu"), grasp_logits(net, moved, "cpu")
    assert np.abs(plain - turned[:, a_moved]).max() > 1e-3  # the network alone is not symmetric
    sym, sym_moved = grasp_logits(net, patches, "cpu", True), grasp_logits(net, moved, "cpu", True)
    np.testing.assert_allclose(sym, sym_moved[:, a_moved], rtol=1e-4, atol=1e-5)


def test_chooser_needs_a_grasp_head():
    with pytest.raises(ValueError, match="no grasp head"):
        GraspChooser(MultiTaskNet("small", ("push",)))


def test_axis_points_lie_on_the_silhouettes_axes(bar):
    obs = bar
    pts = axis_points(obs)
    centre = obs.camera.pixel_to_table(np.array([[80.0, 60.0]]))[0]
    np.testing.assert_allclose(pts[0], centre, atol=1e-9)  # the heuristic's grasp point
    major, minor = pts[1:1 + len(AXIS_STEPS)], pts[1 + len(AXIS_STEPS):]
    np.testing.assert_allclose(major[:, 1], centre[1], atol=1e-9)  # along the bar (table x)
    np.testing.assert_allclose(minor[:, 0], centre[0], atol=1e-9)  # across it
    sd_long, sd_short = 100 / np.sqrt(12) / 200, 20 / np.sqrt(12) / 200  # m: a uniform bar's spread at 200 px/m
    np.testing.assert_allclose(np.sort(np.abs(major[:, 0] - centre[0])), np.sort(np.abs(AXIS_STEPS)) * sd_long,
                               rtol=1e-3)
    np.testing.assert_allclose(np.sort(np.abs(minor[:, 1] - centre[1])), np.sort(np.abs(AXIS_STEPS)) * sd_short,
                               rtol=2e-2)


def test_axes_add_the_axis_points_and_keep_the_drawn_ones(net, bar, monkeypatch):
    obs = bar
    seen = []
    real = policy.grasp_logits

    def recording(net, patches, device, symmetries=False):
        seen.append(len(patches))
        return real(net, patches, device, symmetries)

    monkeypatch.setattr(policy, "grasp_logits", recording)
    GraspChooser(net, candidates=8)(obs, np.random.default_rng(3))
    drawn = np.random.default_rng(3)
    GraspChooser(net, candidates=8, axes=True)(obs, drawn)
    assert seen == [8, 8 + 1 + 2 * len(AXIS_STEPS)]
    plain = np.random.default_rng(3)
    policy.samples_on_mask(obs, plain, 8)
    assert drawn.random() == plain.random()  # the axis points draw nothing from the episode's stream


def test_mean_success_logit_is_the_logit_of_the_mean_probability():
    logits = np.array([[-2.0, 0.0, 3.0], [1.0, 0.5, -4.0]])
    p = (1 / (1 + np.exp(-logits))).mean(axis=0)
    np.testing.assert_allclose(mean_success_logit(logits), np.log(p / (1 - p)), rtol=1e-12)
    np.testing.assert_allclose(mean_success_logit(logits[:1]), logits[0], rtol=1e-12, atol=1e-12)


def test_mean_success_logit_keeps_the_order_where_probabilities_round_to_one():
    logits = np.array([[40.0, 50.0], [45.0, 45.0]])  # every probability is 1.0 in float64
    assert (1 / (1 + np.exp(-logits))).mean(axis=0)[0] == (1 / (1 + np.exp(-logits))).mean(axis=0)[1]
    s = mean_success_logit(logits)
    assert np.isfinite(s).all() and s[0] < s[1]  # the mean failure of the second is smaller


def test_an_ensemble_scores_by_its_members_mean_success(net, bar):
    torch.manual_seed(1)
    other = MultiTaskNet("small", ("grasp",)).eval()
    points = axis_points(bar)
    alone, second = GraspChooser(net).scores(bar, points), GraspChooser(other).scores(bar, points)
    assert np.abs(alone - second).max() > 1e-3  # two different models
    both = GraspChooser(net, ensemble=(other,)).scores(bar, points)
    np.testing.assert_allclose(both, mean_success_logit(np.stack([alone, second])), rtol=1e-6)
    twice = GraspChooser(net, ensemble=(net,)).scores(bar, points)
    np.testing.assert_allclose(twice, alone, rtol=1e-5, atol=1e-6)  # one model's mean with itself is itself


def test_each_member_reads_its_own_modality(net, bar):
    torch.manual_seed(2)
    rgbd = MultiTaskNet("small", ("grasp",), modality="rgbd").eval()
    points = axis_points(bar)
    both = GraspChooser(net, ensemble=(rgbd,)).scores(bar, points)
    parts = [GraspChooser(n).scores(bar, points) for n in (net, rgbd)]
    np.testing.assert_allclose(both, mean_success_logit(np.stack(parts)), rtol=1e-6)


def test_every_member_needs_a_grasp_head(net):
    with pytest.raises(ValueError, match="no grasp head"):
        GraspChooser(net, ensemble=(MultiTaskNet("small", ("push",)),))


@pytest.fixture
def textured(bar):
    """The bar, its frame noise so that every window reads differently."""
    rgb = np.random.default_rng(4).integers(0, 256, bar.rgb.shape, dtype=np.uint8)
    return dataclasses.replace(bar, rgb=rgb)


def test_a_veto_keeps_the_heuristics_grasp_unless_the_model_scores_it_below(net, textured):
    from pushgrasp.episodes.policies import centroid_grasp

    heuristic = centroid_grasp(textured)
    logit = GraspChooser(net).scores(textured, heuristic.xy[None])[0, heuristic.angle_index]
    p = float(1 / (1 + np.exp(-logit)))
    kept = GraspChooser(net, candidates=8, veto=p)(textured, np.random.default_rng(5))
    np.testing.assert_array_equal(kept.xy, heuristic.xy)
    assert kept.angle_index == heuristic.angle_index and kept.probability == pytest.approx(p)
    vetoed = GraspChooser(net, candidates=8, veto=float(np.nextafter(p, 1.0)))(textured, np.random.default_rng(5))
    own = GraspChooser(net, candidates=8)(textured, np.random.default_rng(5))
    np.testing.assert_array_equal(vetoed.xy, own.xy)  # the model's own choice, from the same draws
    assert (vetoed.angle_index, vetoed.probability) == (own.angle_index, own.probability)
    assert not np.array_equal(own.xy, heuristic.xy)


@pytest.mark.parametrize("veto", [-0.1, 1.0])
def test_a_veto_is_a_probability_below_one(net, veto):
    with pytest.raises(ValueError, match="veto"):
        GraspChooser(net, veto=veto)


def _turn(a: int, b: int) -> int:
    """Steps between two grasp angles (a grasp at 0 and at 180 degrees is one grasp)."""
    d = abs(a - b) % 18
    return min(d, 18 - d)


def test_near_axis_chooses_the_best_of_the_angles_near_the_heuristics(net, textured):
    from pushgrasp.episodes.policies import centroid_grasp

    axis = centroid_grasp(textured).angle_index
    own = GraspChooser(net, candidates=8)(textured, np.random.default_rng(5))
    assert _turn(own.angle_index, axis) > 1  # the model alone turns away from the short axis here
    drawn = np.random.default_rng(5)
    near = GraspChooser(net, candidates=8, near_axis=1)(textured, drawn)
    assert _turn(near.angle_index, axis) <= 1
    plain = np.random.default_rng(5)
    cands = np.array([xy for xy, _ in policy.samples_on_mask(textured, plain, 8)])
    assert drawn.random() == plain.random()  # the same draws as without it
    scores = GraspChooser(net).scores(textured, cands)
    allowed = [a for a in range(18) if _turn(a, axis) <= 1]
    k, j = np.unravel_index(np.argmax(scores[:, allowed]), (len(cands), len(allowed)))
    np.testing.assert_array_equal(near.xy, cands[k])  # the best of the allowed grasps, over every point
    assert near.angle_index == allowed[j] and near.probability < own.probability
    wide = GraspChooser(net, candidates=8, near_axis=_turn(own.angle_index, axis))(textured, np.random.default_rng(5))
    assert (wide.angle_index, wide.probability) == (own.angle_index, own.probability)  # allowed: the same choice


@pytest.mark.parametrize("near_axis", [-1, 9])
def test_near_axis_is_a_step_count_below_half_a_turn(net, near_axis):
    with pytest.raises(ValueError, match="near_axis"):
        GraspChooser(net, near_axis=near_axis)

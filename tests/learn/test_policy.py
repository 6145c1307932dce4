import numpy as np
import pytest
import torch

from pushgrasp.learn import augment
from pushgrasp.learn.model import MultiTaskNet, to_tensor
from pushgrasp.learn.policy import GraspChooser, grasp_logits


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

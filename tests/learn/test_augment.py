"""The symmetry transforms move labels exactly as they move the pixels."""

import math

import cv2
import numpy as np
import pytest
import torch

from pushgrasp.learn import augment as A

SIZE = 64
C = (SIZE - 1) / 2  # the image centre in pixel coordinates


def _grasp_image(index: int) -> np.ndarray:
    """A line through the centre along the fingers' closing axis at angle index, drawn as the
    camera maps the table: image right = +x, image up = +y."""
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    th = math.radians(10 * index)
    du, dv = 28 * math.cos(th), -28 * math.sin(th)
    cv2.line(img, (round(C - du), round(C - dv)), (round(C + du), round(C + dv)), (255, 255, 255), 3)
    return img


def _point_image(xy) -> np.ndarray:
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    img[round(C - xy[1]), round(C + xy[0])] = 255
    return img


@pytest.mark.parametrize("g", A.ALL)
@pytest.mark.parametrize("index", [0, 3, 9, 14])
def test_grasp_angle_follows_the_image(g, index):
    batch = torch.as_tensor(_grasp_image(index)[None])
    gg = np.array([g])
    img, a = A.grasp(batch, torch.tensor([index]), gg)
    seen = img[0].numpy() > 0
    # The angle whose drawing best matches the transformed image is the transformed label.
    overlap = [(seen & (_grasp_image(k) > 0)).sum() for k in range(A.N_ANGLES)]
    assert int(np.argmax(overlap)) == int(a[0])


@pytest.mark.parametrize("g", A.ALL)
def test_push_points_follow_the_image(g):
    xy = np.array([[11.5, -6.5], [-20.5, 3.5]])  # window-frame points, in pixels here
    gg = np.array([g, g])
    images = torch.as_tensor(np.stack([_point_image(p) for p in xy]))
    out_img = A.images(images, gg)
    out_xy = A.points(torch.as_tensor(xy), gg).numpy()
    for img, p in zip(out_img.numpy(), out_xy, strict=True):
        assert img[round(C - p[1]), round(C + p[0])].max() == 255


def test_identity_and_action_height():
    x = torch.randint(0, 255, (3, SIZE, SIZE, 3), dtype=torch.uint8)
    g = np.zeros((3, 2), int)
    assert torch.equal(A.images(x, g), x)
    act = torch.randn(3, 5)
    out = A.action(act, np.array([[1, 0], [2, 1], [3, 1]]))
    assert torch.equal(out[:, 4], act[:, 4])
    # a quarter turn keeps lengths
    assert torch.allclose(out[:, :2].norm(dim=1), act[:, :2].norm(dim=1))

"""Observations with a known answer, for the model policies' tests."""

import numpy as np
import pytest

from pushgrasp.envs.camera import Camera
from pushgrasp.episodes.scene import Observation


def overhead(height: np.ndarray) -> Observation:
    """An observation from a camera 1 m above the table looking straight down (5 mm a pixel),
    the frame black and ``height`` (m) what it sees."""
    h, w = height.shape
    cam = Camera(K=np.array([[200.0, 0, w / 2], [0, 200.0, h / 2], [0, 0, 1]]), R=np.eye(3),
                 t=np.array([0.0, 0.0, 1.0]), width=w, height=h)
    return Observation(rgb=np.zeros((h, w, 3), np.uint8), height=height, camera=cam)


@pytest.fixture
def bar() -> Observation:
    height = np.zeros((120, 160))
    height[50:70, 30:130] = 0.05  # a bar 100 px long along the image's x, 20 px wide, 50 mm high
    return overhead(height)

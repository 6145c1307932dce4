import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

import envs  # noqa: E402,F401  (before mujoco loads anywhere)
from tests.helpers import box_object  # noqa: E402


@pytest.fixture(scope="session")
def box(tmp_path_factory):
    return box_object(tmp_path_factory.mktemp("box"))

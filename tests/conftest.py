import pytest

import pushgrasp

pushgrasp.headless()  # the tests render offscreen, as the commands do; before mujoco loads

from tests.helpers import box_object  # noqa: E402


@pytest.fixture(scope="session")
def box(tmp_path_factory):
    return box_object(tmp_path_factory.mktemp("box"))

import numpy as np
import pytest

from pushgrasp.episodes import policies as P


def test_each_policy_draws_from_its_own_stream_whatever_the_others():
    """The evaluation streams are fixed per name: reordering or dropping baselines changes none."""
    a = P.stream(123, "grasp", "random").integers(1 << 30, size=4)
    P.stream(123, "grasp", "heuristic").integers(1 << 30, size=4)
    b = P.stream(123, "grasp", "random").integers(1 << 30, size=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, P.stream(123, "grasp", "model").integers(1 << 30, size=4))


def test_built_in_streams_keep_their_numbers():
    """Figures evaluated before the registry keep their draws: model 0, random 1, heuristic 2
    (grasp, the positions they had in the default --baselines); push random 2."""
    assert [P._REGISTRY["grasp"][n].stream for n in ("model", "random", "heuristic")] == [0, 1, 2]
    assert P._REGISTRY["push"]["random"].stream == 2


def test_unknown_and_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="unknown grasp policy 'best'.*random"):
        P.make("grasp", "best")
    with pytest.raises(ValueError, match="already registered"):
        P.register("grasp", "random", P.random_grasp, 9)
    with pytest.raises(ValueError, match="already registered"):
        P.register("grasp", "other", P.random_grasp, 1)


def test_heuristic_grasps_a_box_at_its_centre_across_its_short_side(box):
    from pushgrasp.envs.workcell import Workcell
    from pushgrasp.episodes.scene import observe

    cell = Workcell(box)
    obs = observe(cell, np.random.default_rng(0))
    action = P.make("grasp", "heuristic")(obs, np.random.default_rng(0))
    pose = cell.object_pose()
    assert np.linalg.norm(action.xy - pose[:2]) < 0.005
    from pushgrasp.envs.primitives import yaw_of

    short_side = np.degrees(yaw_of(pose[3:])) % 180  # the box's 4 cm side lies along its local x
    diff = abs((action.angle_index * 10 - short_side + 90) % 180 - 90)
    assert diff < 8  # half of a 10 deg step, and the silhouette's pixels

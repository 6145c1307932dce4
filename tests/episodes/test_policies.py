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


def test_near_heuristic_grasps_stay_on_the_object_near_the_centroid_grasp(box):
    """Its points lie on the object's image region, spread about the centroid by about NEAR_SPREAD;
    its angles are the heuristic's turned by every whole step in [-NEAR_TURN, NEAR_TURN] and no more;
    the same generator gives the same grasps."""
    from pushgrasp.envs.workcell import Workcell
    from pushgrasp.episodes.scene import observe

    obs = observe(Workcell(box), np.random.default_rng(0))
    centre = P.centroid_grasp(obs)
    policy = P.make("grasp", "near-heuristic")
    rng = np.random.default_rng(1)
    grasps = [policy(obs, rng) for _ in range(400)]
    again = np.random.default_rng(1)
    assert all(np.array_equal(g.xy, policy(obs, again).xy) for g in grasps[:20])
    uv = np.array([g.pixel for g in grasps])
    assert obs.mask[uv[:, 1].astype(int), uv[:, 0].astype(int)].all()
    np.testing.assert_allclose(obs.camera.table_to_pixel(np.array([g.xy for g in grasps])), uv, atol=1e-6)
    offsets = np.array([g.xy for g in grasps]) - centre.xy
    assert 0.5 * P.NEAR_SPREAD < offsets.std() < 1.5 * P.NEAR_SPREAD
    turns = {(g.angle_index - centre.angle_index + 9) % P.S.N_ANGLES - 9 for g in grasps}
    assert turns == set(range(-P.NEAR_TURN, P.NEAR_TURN + 1))


def test_near_heuristic_falls_back_to_the_centroid_when_no_draw_lands_on_the_object(box):
    from pushgrasp.envs.workcell import Workcell
    from pushgrasp.episodes.scene import observe

    obs = observe(Workcell(box), np.random.default_rng(0))
    far = P.make("grasp", "near-heuristic", spread=10.0)(obs, np.random.default_rng(2))
    np.testing.assert_array_equal(far.xy, P.centroid_grasp(obs).xy)
    assert far.pixel is None

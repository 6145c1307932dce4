import dm_env
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pushgrasp  # noqa: F401  (registers the environments)

IDS = ["pushgrasp/Grasp-v0", "pushgrasp/Push-v0", "pushgrasp/Poke-v0"]


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # actions are metres, radians
@pytest.mark.parametrize("env_id", IDS)
def test_passes_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_episode(env_id):
    runs = []
    for _ in range(2):
        env = gymnasium.make(env_id)
        obs, info = env.reset(seed=11)
        action = env.action_space.sample() * 0  # the table's centre: reachable in every task
        runs.append((obs, info, env.step(action)))
        env.close()
    (obs_a, info_a, step_a), (obs_b, info_b, step_b) = runs
    assert info_a == info_b
    for k in obs_a:
        np.testing.assert_array_equal(obs_a[k], obs_b[k])
    # The observations repeat bit for bit; a push's outcome to within 1e-12 m between two
    # environments built one after the other (rarely not to the last bit: not pinned down).
    assert abs(step_a[1] - step_b[1]) < 1e-9 and step_a[2] is True
    np.testing.assert_array_equal(step_a[0]["image"], step_b[0]["image"])


def test_a_grasp_across_the_box_is_rewarded_and_a_miss_is_not(box):
    """A 4 x 6 cm box: the fingers closing along its short side at its centre hold it."""
    from pushgrasp.envs.primitives import yaw_of
    from pushgrasp.episodes.environments import GraspEnv

    env = GraspEnv()
    env.objects = (box,)
    env.reset(seed=0)
    pose = env.cell.object_pose()
    held = env.step([pose[0], pose[1], yaw_of(pose[3:]) % np.pi])
    assert held[1] == 1.0 and held[4]["reason"] == "held"
    env.reset(seed=0)
    away = pose[0] - 0.1 * np.sign(pose[0])  # 10 cm beside the box, toward the table's centre
    miss = env.step([away, pose[1], 0.0])
    assert miss[1] == 0.0 and miss[4]["reason"] == "closed on nothing"


def test_dm_env_face():
    from pushgrasp.episodes.environments import DmEnv

    env = DmEnv("grasp", seed=3)
    first = env.reset()
    assert first.step_type == dm_env.StepType.FIRST and first.reward is None
    for k, spec in env.observation_spec().items():
        spec.validate(first.observation[k])
    last = env.step(np.zeros(3, np.float32))
    assert last.step_type == dm_env.StepType.LAST and last.reward in (0.0, 1.0) and last.discount == 0.0
    env.reward_spec().validate(last.reward)
    assert env.step(np.zeros(3, np.float32)).step_type == dm_env.StepType.FIRST  # a new episode
    env.action_spec().validate(np.zeros(3, np.float32))


@pytest.mark.parametrize("task", ["grasp", "push", "poke"])
def test_registered_policies_act_in_the_environments(box, task):
    """The baselines of collection and evaluation, as actions of the environment's space."""
    from pushgrasp.episodes.environments import ENVIRONMENTS

    env = ENVIRONMENTS[task]()
    env.objects = (box,)
    env.reset(seed=1)
    action = env.policy_action("heuristic" if task == "grasp" else "random", seed=2)
    assert env.action_space.contains(action)
    reward = env.step(action)[1]
    if task == "grasp":
        assert reward == 1.0  # the centroid grasp across a box's short side holds it
    if task == "poke":
        assert reward == 1.0  # a random poke point on a box's flat top can be pressed


def test_an_episode_is_one_step():
    env = gymnasium.make("pushgrasp/Grasp-v0").unwrapped
    env.reset(seed=4)
    env.step(np.zeros(3, np.float32))
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(3, np.float32))

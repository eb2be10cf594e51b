"""The joint-torque FetchReach environment."""

import gymnasium as gym
import numpy as np
import pytest

import lrprl.envs.fetch_reach_joint as frj


@pytest.fixture
def env():
    e = gym.make("lrprl/FetchReachJoint-v0")
    yield e
    e.close()


def test_model_has_seven_torque_actuators_and_no_mocap(env):
    m = env.unwrapped.model
    assert m.nu == 7 and m.nq == 7 and m.nmocap == 0 and m.neq == 0
    assert (m.actuator_gear[:, 0] == frj.GEAR).all()
    assert [m.joint(m.actuator_trnid[a, 0]).name for a in range(7)] == [
        frj.joint_name(j) for j in frj.ARM_JOINTS
    ]


def test_reward_is_minus_distance_and_success_flag(env):
    env.reset(seed=0)
    u = env.unwrapped
    for _ in range(5):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        d = np.linalg.norm(u.data.site_xpos[u.grip_site] - u.goal)
        assert reward == pytest.approx(-d) and info["distance"] == pytest.approx(d)
        assert info["is_success"] == (d < frj.SUCCESS_DISTANCE)
    u.goal = u.grip_position + np.array([0.04, 0.0, 0.0])
    assert u._info()["is_success"]
    u.goal = u.grip_position + np.array([0.0, 0.06, 0.0])
    assert not u._info()["is_success"]


def test_goal_is_sampled_around_the_initial_grip(env):
    obs, _ = env.reset(seed=1)
    offset = obs[14:] - env.unwrapped.grip_position
    assert (np.abs(offset) <= frj.GOAL_RANGE).all() and np.abs(offset).max() > 0


def test_seeded_resets_are_reproducible(env):
    a, _ = env.reset(seed=7)
    other = gym.make("lrprl/FetchReachJoint-v0")
    b, _ = other.reset(seed=7)
    c, _ = other.reset(seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_torques_move_the_arm_and_episodes_last_fifty_steps(env):
    obs0, _ = env.reset(seed=0)
    grip0 = env.unwrapped.grip_position
    for t in range(frj.MAX_EPISODE_STEPS):
        action = np.zeros(7)
        action[0] = 1.0  # shoulder pan only
        obs, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        if t == 4:
            assert obs[1] > 0.1 and obs[0] - obs0[0] > 0.05  # shoulder pan turns positively
    assert truncated and t == 49
    assert np.linalg.norm(env.unwrapped.grip_position - grip0) > 0.05


def test_gravity_compensation_holds_the_arm():
    free, held = frj.FetchReachJointEnv(False), frj.FetchReachJointEnv(True)
    drops = []
    for e in (free, held):
        e.reset(seed=0)
        z0 = e.grip_position[2]
        for _ in range(10):
            e.step(np.zeros(7))
        drops.append(z0 - e.grip_position[2])
    assert drops[0] > 0.05 and abs(drops[1]) < 0.01

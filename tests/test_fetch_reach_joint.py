"""The joint-torque FetchReach environment."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import lrprl.envs.fetch_reach_joint as frj
from lrprl.envs import make_env

pytestmark = pytest.mark.fast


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


def test_reset_observation_is_the_authors_tucked_pose(env):
    pose = np.array([frj.INITIAL_QPOS[j] for j in frj.ARM_JOINTS])
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[0:14:2], pose)  # q per joint
        np.testing.assert_array_equal(obs[1:14:2], np.zeros(7))  # q̇ per joint
        # the grip over the table, where the stock Fetch task starts it
        np.testing.assert_allclose(env.unwrapped.grip_position, [1.342, 0.749, 0.535], atol=2e-3)


def table_top(model, data):
    """(x range, y range, top z) of the table box, read off the model."""
    geom = next(g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("table0").id)
    (cx, cy, cz), (hx, hy, hz) = data.geom_xpos[geom], model.geom_size[geom]
    return (cx - hx, cx + hx), (cy - hy, cy + hy), cz + hz


def reach(u, target, iterations=200):
    """Damped-least-squares inverse kinematics of the grip site from the start pose, within the
    joint limits, collisions ignored: the grip position it reaches (a kinematic reachability test)."""
    m, d = u.model, mujoco.MjData(u.model)
    d.qpos[:] = u.init_qpos
    jac = np.zeros((3, m.nv))
    lo, hi = m.jnt_range[u.joint_ids].T
    limited = m.jnt_limited[u.joint_ids].astype(bool)
    for _ in range(iterations):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # mj_jacSite reads the com-based quantities
        err = target - d.site_xpos[u.grip_site]
        if np.linalg.norm(err) < 1e-4:
            break
        mujoco.mj_jacSite(m, d, jac, None, u.grip_site)
        J = jac[:, u.qvel_adr]
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err)
        q = d.qpos[u.qpos_adr] + step
        d.qpos[u.qpos_adr] = np.where(limited, np.clip(q, lo, hi), q)
    mujoco.mj_kinematics(m, d)
    return d.site_xpos[u.grip_site].copy()


def test_every_goal_lies_over_the_table_and_is_reachable(env):
    """1000 resets: each goal's (x, y) is over the table, its height within the goal range of the
    start grip (at most 1.6 cm below the table top: grip z 0.535 − 0.15), and the arm can put
    the grip within the success distance of it from a point at least 2 cm above the table."""
    u = env.unwrapped
    env.reset(seed=0)
    (x0, x1), (y0, y1), top = table_top(u.model, u.data)
    goals = np.array([env.reset(seed=s)[0][14:] for s in range(1000)])
    assert (goals[:, 0] > x0).all() and (goals[:, 0] < x1).all()
    assert (goals[:, 1] > y0).all() and (goals[:, 1] < y1).all()
    assert goals[:, 2].min() > top - 0.02 and goals[:, 2].max() < top + 0.3
    misses = []
    for g in goals:
        target = np.array([g[0], g[1], max(g[2], top + 0.02)])
        if np.linalg.norm(reach(u, target) - g) >= frj.SUCCESS_DISTANCE:
            misses.append(g)
    assert not misses, f"{len(misses)} unreachable goals, e.g. {misses[:3]}"


@pytest.mark.parametrize("joint", frj.ARM_JOINTS)
def test_a_locked_joint_stays_at_its_reset_angle_under_maximal_torques(joint):
    k = frj.ARM_JOINTS.index(joint)
    u = make_env("fetch_reach", block=[joint]).base_env._env.unwrapped
    u.reset(seed=0)
    q0 = frj.INITIAL_QPOS[joint]
    rng = np.random.default_rng(k)
    worst = 0.0
    for _ in range(1000):
        u.step(rng.choice([-1.0, 1.0], 7))  # full torque on every joint, the locked one included
        worst = max(worst, abs(u.data.qpos[u.qpos_adr[k]] - q0))
    assert worst < 1e-3


def test_the_authors_lock_snaps_the_tucked_elbow_to_zero():
    u = make_env("fetch_reach", block=["elbow_flex"], block_mode="lock_at_zero").base_env._env.unwrapped
    u.reset(seed=0)
    for _ in range(5):
        u.step(np.zeros(7))
    assert abs(u.data.qpos[u.qpos_adr[3]]) < 1e-3 < frj.INITIAL_QPOS["elbow_flex"]

"""Entity specs resolved against the real MuJoCo models."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import CRAWLER, ROBOTS

from lrprl.envs import ROBOTS as REGISTRY
from lrprl.envs import entity_graph, make_env, make_gym, robot_spec
from lrprl.envs.entities import resolve
from lrprl.envs.fetch_reach_joint import ARM_JOINTS
from lrprl.envs.robots import Robot

pytestmark = pytest.mark.fast


@pytest.mark.parametrize("robot", ROBOTS)
def test_every_observation_index_belongs_to_exactly_one_entity(robot):
    g = entity_graph(robot)
    owners = np.zeros(g.obs_dim, dtype=int)
    for ix in g.obs_indices.values():
        owners[list(ix)] += 1
    assert (owners == 1).all()


def test_walker_indices_match_the_model_joint_addresses():
    env = gym.make("Walker2d-v5")
    model, g = env.unwrapped.model, entity_graph("walker2d")
    nq = model.nq
    for entity, joint in [("thigh", "thigh_joint"), ("leg_left", "leg_left_joint"), ("foot", "foot_joint")]:
        j = model.joint(joint)
        assert g.obs_indices[entity] == (j.qposadr[0] - 1, nq - 1 + j.dofadr[0])
    assert g.obs_indices["torso"] == (0, 1, 8, 9, 10)  # rootz, rooty, then the 3 root velocities
    # the flat observation really holds those values
    obs, _ = env.reset(seed=3)
    assert obs[g.obs_indices["leg"][0]] == pytest.approx(
        env.unwrapped.data.qpos[model.joint("leg_joint").qposadr[0]]
    )


def test_walker_graph_is_the_body_tree():
    g = entity_graph("walker2d")
    assert g.entities == ("torso", "thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left")
    assert g.action_names == ("thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left")
    assert len(g.nodes) == 8 and len(g.senders) == 7
    edges = {(g.nodes[s], g.nodes[r]) for s, r in zip(g.senders, g.receivers)}
    assert ("torso", "world") in edges and ("foot_left", "leg_left") in edges and ("thigh", "torso") in edges
    assert g.edge_dim == 5 and (g.edge_index[1:, 2:] == -1).all()  # joints padded to the root's width


def test_fetch_reach_entities_are_goal_and_the_seven_joints():
    g = entity_graph("fetch_reach")
    assert g.entities == (*ARM_JOINTS, "goal")
    assert g.action_names == ARM_JOINTS
    assert g.obs_indices["goal"] == g.global_index == (14, 15, 16)
    assert g.obs_indices["elbow_flex"] == (6, 7)
    # a chain: each joint's link hangs from the previous one
    assert all(g.receivers[k] == g.senders[k - 1] for k in range(1, 7))


@pytest.mark.parametrize(
    "kwargs, valid",
    [
        (dict(env="walker3d"), "walker2d"),
        (dict(env="walker3d"), "Ant-v5"),
        (dict(env="CartPole-v1"), "not a MuJoCo env"),
        (dict(env="gym"), "env=gym takes the env's gymnasium id"),
        (dict(env="lrprl_test_robots:Jointless-v0"), "has no joints in its MuJoCo model"),
        (dict(env="lrprl_test_robots:Unactuated-v0"), "has no actuators in its MuJoCo model"),
        (dict(env="no_such_package:Arm-v0"), "cannot import 'no_such_package'"),
        (dict(env="ant", block=["torso"]), "hip_1"),
        (dict(env="walker2d", occlude=["tail"]), "thigh_left"),
        (dict(env="walker2d", block=["torso"]), "foot_left"),  # torso is an entity but no joint
        (dict(env="fetch_reach", block=["gripper"]), "wrist_roll"),
        (dict(env="fetch_reach", obs="pixels"), "graph"),
        (dict(env="fetch_reach", block=["elbow_flex"], block_mode="glue"), "zero_torque"),
    ],
)
def test_bad_names_raise_with_the_valid_list(kwargs, valid):
    with pytest.raises(ValueError, match=valid):
        make_env(**kwargs)


def test_robot_spec_accepts_gym_ids():
    assert robot_spec("Walker2d-v5").name == "walker2d"
    assert robot_spec("lrprl/FetchReachJoint-v0").name == "fetch_reach"


def test_stock_fetch_reach_constructs_on_the_pinned_mujoco():
    import gymnasium_robotics  # noqa: F401

    env = gym.make("FetchReach-v4")
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (10,)
    env.close()


def test_walker_with_rootx_observes_the_authors_18_dims():
    g = entity_graph("walker2d", include_rootx=True)
    assert g.obs_dim == 18 and g.obs_indices["torso"] == (0, 1, 2, 9, 10, 11)  # x, z, θ, ẋ, ż, θ̇
    assert g.edge_dim == 6 and g.obs_indices["thigh"] == (3, 12)
    env = make_env("walker2d", obs="graph", include_rootx=True, seed=0)
    td = env.rollout(10)
    model = env.base_env._env.unwrapped
    assert td["graph", "edges"].shape == (10, 7, 6)
    # the torso edge's first feature is the absolute forward position, the env's qpos[0]
    assert td["next", "graph", "edges"][-1, 0, 0].item() == pytest.approx(model.data.qpos[0], abs=1e-6)
    assert entity_graph("walker2d").obs_dim == 17  # the default is unchanged
    with pytest.raises(ValueError, match="include_rootx applies to walker2d, hopper, half_cheetah, ant only"):
        make_env("fetch_reach", include_rootx=True)
    with pytest.raises(ValueError, match="gravity_compensation applies to fetch_reach only"):
        make_env("ant", gravity_compensation=True)


@pytest.mark.parametrize("robot", ROBOTS)
def test_each_entity_observes_exactly_its_joints_state_index_by_index(robot):
    """After random steps, the flat observation at each entity's indices is the simulator's
    qpos/qvel of the joints its link carries (and nothing else is observed)."""
    env = make_env(robot, seed=0)
    g, u = env.entity_graph, env.base_env._env.unwrapped
    obs = env.rollout(7)["next", "observation"][-1].double().numpy()
    model, data = u.model, u.data
    layout = robot_spec(robot).layout_of(env.base_env._env)
    for entity, body in zip(g.edge_entities, g.edge_bodies):
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
        expect = {}
        for j in joints:
            nq, nv = {0: (7, 6), 1: (4, 3)}.get(int(model.jnt_type[j]), (1, 1))
            for d in range(nq):
                if (i := layout.qpos(int(model.jnt_qposadr[j]) + d)) is not None:
                    expect[i] = data.qpos[model.jnt_qposadr[j] + d]
            for d in range(nv):
                expect[layout.qvel(int(model.jnt_dofadr[j]) + d)] = data.qvel[model.jnt_dofadr[j] + d]
        assert sorted(expect) == list(g.obs_indices[entity]), entity
        for i, value in expect.items():  # (Walker2d observes its velocities clipped to ±10)
            clipped = np.clip(value, -10, 10) if robot == "walker2d" else value
            assert obs[i] == pytest.approx(clipped, abs=1e-5), (entity, i)
    assert set(g.action_names) <= set(g.edge_entities)


def test_the_new_robots_graphs():
    """Nodes, edges and features as docs/robots.md lists them."""
    hopper, cheetah, ant = (entity_graph(r) for r in ("hopper", "half_cheetah", "ant"))
    assert hopper.entities == ("torso", "thigh", "leg", "foot") and hopper.obs_dim == 11
    assert (hopper.n_nodes, len(hopper.senders), hopper.edge_dim) == (5, 4, 5)
    assert cheetah.action_names == ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
    assert (cheetah.n_nodes, len(cheetah.senders), cheetah.edge_dim) == (8, 7, 5)
    # Ant: entities named after their hinges (its ankle bodies have no name), the torso's free
    # joint observed without x, y: z + quaternion + 6 velocities
    assert ant.entities == ("torso", *(f"{p}_{k}" for k in range(1, 5) for p in ("hip", "ankle")))
    assert ant.obs_indices["torso"] == (0, 1, 2, 3, 4, 13, 14, 15, 16, 17, 18)
    assert ant.action_names[:2] == ("hip_4", "ankle_4")  # the model's actuator order
    edges = {(ant.nodes[s], ant.nodes[r]) for s, r in zip(ant.senders, ant.receivers)}
    assert ("aux_1", "torso") in edges and ("ankle_1", "aux_1") in edges  # the jointless leg body skipped
    assert (ant.n_nodes, len(ant.senders), ant.edge_dim) == (10, 9, 11)


def test_ant_contact_forces_belong_to_the_bodies_they_act_on():
    """With gymnasium's cfrc_ext in the observation (6 per body), each body's forces join the
    entity of the link it moves with; the entities still partition the 105 dims."""
    robot = Robot("ant_contacts", "Ant-v5", naming="joint")
    env = make_gym("ant")
    assert env.observation_space.shape == (27,)
    g = resolve(robot, gym.make("Ant-v5"))
    assert g.obs_dim == 105
    # torso: 11 joint dims + its own forces and those of the 4 jointless leg bodies fixed to it
    assert len(g.obs_indices["torso"]) == 11 + 5 * 6
    assert g.obs_indices["ankle_1"] == (6, 20, *range(27 + 3 * 6, 27 + 4 * 6))  # body 4's forces


def test_a_registry_robot_by_its_id_and_as_an_unknown_env_get_one_graph():
    """The generic path (layout auto: gymnasium's observation_structure) on Hopper-v5 gives the
    registry's graph."""
    generic = resolve(Robot("Hopper-v5", "Hopper-v5", layout="auto"), make_gym("hopper"))
    registered = entity_graph("hopper")
    assert generic.obs_indices == registered.obs_indices and generic.senders == registered.senders


def test_the_users_robot_observes_the_simulator_state():
    g = entity_graph(CRAWLER)
    assert g.entities == ("torso", "front_thigh", "front_shin", "back_thigh", "back_shin")
    assert g.obs_dim == 7 + 7 and g.obs_indices["torso"] == (0, 1, 2, 7, 8, 9)
    assert g.robot == CRAWLER and len(REGISTRY) >= 5

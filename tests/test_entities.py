"""Entity specs resolved against the real MuJoCo models."""

import gymnasium as gym
import numpy as np
import pytest

from lrprl.envs import entity_graph, make_env, robot_spec
from lrprl.envs.fetch_reach_joint import ARM_JOINTS

pytestmark = pytest.mark.fast


@pytest.mark.parametrize("robot", ["walker2d", "fetch_reach"])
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


def test_graph_order_is_deterministic():
    entity_graph.cache_clear()
    a = entity_graph("walker2d")
    entity_graph.cache_clear()
    b = entity_graph("walker2d")
    assert a.nodes == b.nodes and a.senders == b.senders and (a.edge_index == b.edge_index).all()


@pytest.mark.parametrize(
    "kwargs, valid",
    [
        (dict(env="walker3d"), "walker2d"),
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
    with pytest.raises(ValueError, match="include_rootx applies to walker2d only"):
        make_env("fetch_reach", include_rootx=True)

"""Graph, occlusion and blocking transforms on the real environments."""

import pytest
import torch
from helpers import ROBOTS
from torchrl.envs.utils import check_env_specs

from lrprl.envs import EnvOptions, entity_graph, make_env
from lrprl.envs.factory import batch_envs
from lrprl.envs.transforms import ToGraph

pytestmark = pytest.mark.fast


def _rollout(env, actions):
    env.set_seed(0)
    td = env.reset()
    out = [td["observation"]]
    for a in actions:
        td["action"] = a
        td = env.step(td)["next"]
        out.append(td["observation"])
    return torch.stack(out)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("obs", ["flat", "graph"])
def test_specs_hold_and_reset_and_step_have_the_same_keys(robot, obs):
    env = make_env(robot, obs=obs, occlude=[entity_graph(robot).entities[1]], seed=0)
    check_env_specs(env)
    reset = env.reset()
    step = env.rand_step(reset.clone())["next"]
    reset_keys = set(reset.keys(True, True)) - {"action"}
    assert reset_keys <= set(step.keys(True, True)) | {"done", "terminated", "truncated"}
    if obs == "graph":
        assert ("graph", "edges") in reset_keys and ("graph", "edges") in set(step.keys(True, True))


@pytest.mark.parametrize("robot", ROBOTS)
def test_graph_shapes_and_values(robot):
    g = entity_graph(robot)
    env = make_env(robot, obs="graph", seed=1)
    td = env.rollout(4)
    edges, x = td["graph", "edges"], td["observation"]
    assert edges.shape == (4, len(g.senders), g.edge_dim)
    assert td["graph", "nodes"].shape == (4, g.n_nodes, 0)
    assert td["graph", "globals"].shape == (4, len(g.global_index))
    for k, row in enumerate(g.edge_index):
        for f, i in enumerate(row):
            expected = x[:, i] if i >= 0 else torch.zeros(4)
            assert torch.equal(edges[:, k, f], expected)


def test_to_graph_is_batched_over_any_leading_dims():
    g = entity_graph("fetch_reach")
    x = torch.randn(5, 3, g.obs_dim)
    edges, nodes, globals_ = ToGraph(g).graph_of(x)
    assert edges.shape == (5, 3, 7, 2) and nodes.shape == (5, 3, 8, 0)
    assert torch.equal(globals_, x[..., 14:])
    assert torch.equal(edges[..., 3, :], x[..., 6:8])


EVERY_ENTITY = [(r, e) for r in ROBOTS for e in entity_graph(r).entities]
EVERY_JOINT = [(r, j) for r in ROBOTS for j in entity_graph(r).action_names]


@pytest.mark.parametrize("robot, entity", EVERY_ENTITY)
def test_occlusion_removes_exactly_the_entity_dims(robot, entity):
    g = entity_graph(robot)
    actions = torch.rand(6, len(g.action_names)) * 2 - 1
    full = _rollout(make_env(robot), actions)
    occluded = _rollout(make_env(robot, occlude=[entity]), actions)
    kept = [i for i in range(g.obs_dim) if i not in g.obs_indices[entity]]
    assert occluded.shape[-1] == g.obs_dim - len(g.obs_indices[entity])
    torch.testing.assert_close(occluded, full[:, kept])


def test_occluded_graph_drops_the_edge_or_the_goal():
    env = make_env("walker2d", obs="graph", occlude=["thigh"])
    assert env.entity_graph.edge_entities == ("torso", "leg", "foot", "thigh_left", "leg_left", "foot_left")
    assert env.reset()["graph", "edges"].shape == (6, 5)
    env = make_env("fetch_reach", obs="graph", occlude=["goal"])
    assert env.reset()["graph", "globals"].shape == (0,)


@pytest.mark.parametrize("robot, joint", EVERY_JOINT)
def test_a_locked_joint_holds_under_maximal_torques_while_the_others_move(robot, joint):
    """Every joint of every robot: bang-bang ±1 on every actuator (alternate signs, flipped every
    5 steps) for 150 steps, resets included; from the 4th step of each episode on (a reset pose
    off the lock snaps onto it) the locked joint stays within 0.03 rad, and free joints move."""
    env = make_env(robot, block=[joint], block_mode="lock", seed=0)
    g, n = env.entity_graph, len(env.entity_graph.action_names)
    flip = torch.tensor([1.0 if (t // 5) % 2 == 0 else -1.0 for t in range(150)])
    actions = flip[:, None] * torch.where(torch.arange(n) % 2 == 0, 1.0, -1.0)
    td, kept = env.reset(), []
    for a in actions:
        td["action"] = a
        step, td = env.step_and_maybe_reset(td)
        if step["next", "step_count"].item() > 3:
            kept.append(step["next", "observation"])
    obs = torch.stack(kept)
    q = {j: obs[:, g.obs_indices[j][0]] for j in g.action_names}
    span = {j: (v.max() - v.min()).item() for j, v in q.items()}
    assert span[joint] < 0.03, span
    assert sorted(span.values())[-2] > 0.1, span  # the free joints do move


def test_zero_torque_sends_zero_to_the_simulator_and_keeps_the_action():
    env = make_env("fetch_reach", block=["elbow_flex", "wrist_roll"], block_mode="zero_torque", seed=0)
    td = env.reset()
    td["action"] = torch.ones(7)
    td = env.step(td)
    ctrl = env.base_env._env.unwrapped.data.ctrl
    assert list(ctrl) == [0.5, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0]
    assert torch.equal(td["action"], torch.ones(7))  # the stored action is the policy's


def test_walker_zero_torque_reaches_mujoco_ctrl():
    env = make_env("walker2d", block=["foot"], block_mode="zero_torque", seed=0)
    td = env.reset()
    td["action"] = -torch.ones(6)
    env.step(td)
    assert env.base_env._env.unwrapped.data.ctrl[2] == 0.0
    assert (env.base_env._env.unwrapped.data.ctrl[[0, 1, 3, 4, 5]] == -1.0).all()


MEMBERS = {  # a pack's members: different occlusions of one size, locked and zero-torque joints
    "fetch_reach": [
        {"occlude": ["shoulder_pan"], "block": ["shoulder_lift"]},
        {"occlude": ["elbow_flex"]},
        {"occlude": ["wrist_roll"], "block": ["elbow_flex"], "block_mode": "zero_torque"},
    ],
    "walker2d": [{}, {"block": ["foot"], "block_mode": "zero_torque"}, {"block": ["thigh_left"]}],
}


@pytest.mark.parametrize("robot", ["fetch_reach", "walker2d"])
def test_a_batched_env_steps_each_row_exactly_as_its_lone_env(robot):
    """Same seeds and actions: every key of every step (resets included) of row k equals env k alone."""
    kwargs = [{"env": robot, **m} for m in MEMBERS[robot]]
    lone, members = [make_env(**kw) for kw in kwargs], [make_env(**kw) for kw in kwargs]
    batched = batch_envs(members, [EnvOptions.of(**kw) for kw in kwargs])
    for k, (a, b) in enumerate(zip(lone, members)):
        a.set_seed(10 + k), b.set_seed(10 + k)
    tds, btd = [e.reset() for e in lone], batched.reset()
    g = torch.Generator().manual_seed(0)
    dones = 0
    for _ in range(120 if robot == "fetch_reach" else 300):
        actions = torch.rand(len(lone), *lone[0].action_spec.shape, generator=g) * 2 - 1
        steps = []
        for k, env in enumerate(lone):
            tds[k]["action"] = actions[k]
            step, tds[k] = env.step_and_maybe_reset(tds[k])
            steps.append(step)
        btd["action"] = actions
        bstep, btd = batched.step_and_maybe_reset(btd)
        assert (torch.stack(steps) == bstep).all()
        dones += int(bstep["next", "done"].sum())
    assert dones >= 2  # resets were part of it


def test_a_batched_env_refuses_members_of_other_shapes_or_robots():
    with pytest.raises(ValueError, match="shape"):
        kwargs = [{"env": "walker2d", "occlude": ["foot"]}, {"env": "walker2d", "occlude": ["torso"]}]
        batch_envs([make_env(**kw) for kw in kwargs], [EnvOptions.of(**kw) for kw in kwargs])
    with pytest.raises(ValueError, match="differ"):
        kwargs = [{"env": "walker2d"}, {"env": "walker2d", "max_episode_steps": 200}]
        batch_envs([make_env(**kw) for kw in kwargs], [EnvOptions.of(**kw) for kw in kwargs])


def test_env_options_check_every_name_once_and_say_which_are_valid():
    """EnvOptions: the names checked when built (no torch), canonical tuples kept; what the factory builds."""
    from lrprl.envs import EnvOptions

    opts = EnvOptions("walker2d", obs="graph", occlude=["foot"], block=["thigh"], block_mode="zero_torque")
    assert opts.occlude == ("foot",) and opts.block == ("thigh",) and hash(opts) == hash(EnvOptions.of(opts))
    for fields, message in (
        ({"occlude": ["tail"]}, "valid: torso"),
        ({"block": ["torso"]}, "valid: thigh"),
        ({"obs": "pixels"}, "valid: flat, graph"),
        ({"block_mode": "glue"}, "valid: lock"),
        ({"gravity_compensation": True}, "gravity_compensation applies to fetch_reach only"),
    ):
        with pytest.raises(ValueError, match=message):
            EnvOptions("walker2d", **fields)
    env = make_env(opts, seed=0)
    assert (
        "foot" not in env.entity_graph.entities
        and env.entity_graph.entities == opts.graph.without(("foot",)).entities
    )

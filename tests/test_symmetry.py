"""The body graph's automorphisms, and the symmetry each network has under them (lrprl.nets.symmetry)."""

import pytest
import torch
from helpers import ROBOTS
from test_lrp import states

from lrprl.envs import entity_graph
from lrprl.envs.transforms import ToGraph
from lrprl.lrp import LRP, Epsilon
from lrprl.nets.builders import GNPolicy, GNQValue, MLPPolicy
from lrprl.nets.symmetry import automorphisms

pytestmark = pytest.mark.fast
GN = [dict(block=b, hidden=h) for b in ("simplified", "full") for h in ((12, 10), (12, 10, 8))]


def test_the_automorphisms_of_the_registry_robots():
    walker = entity_graph("walker2d")
    found = automorphisms(walker)
    assert len(found) == 2 and found[0].is_identity
    swap = {"thigh": "thigh_left", "leg": "leg_left", "foot": "foot_left"}
    assert found[1].entity_names(walker) == swap | {v: k for k, v in swap.items()}
    assert [
        len(automorphisms(entity_graph(r))) for r in ("fetch_reach", "hopper", "half_cheetah", "ant")
    ] == [
        1,
        1,
        2,
        24,
    ]


@pytest.mark.parametrize("robot", ROBOTS)
def test_each_automorphism_maps_the_graph_onto_itself(robot):
    g = entity_graph(robot)
    for a in automorphisms(g):
        edges = {(s, r) for s, r in zip(g.senders, g.receivers)}
        assert {(a.nodes[s], a.nodes[r]) for s, r in edges} == edges
        for k, t in enumerate(a.edges):
            assert (g.senders[t], g.receivers[t]) == (a.nodes[g.senders[k]], a.nodes[g.receivers[k]])
            assert ((g.edge_index[k] >= 0) == (g.edge_index[t] >= 0)).all()
        assert sorted(a.actions) == list(range(len(g.action_names)))
        for i, j in enumerate(a.actions):  # action i moves with its joint's link
            assert (
                g.edge_entities.index(g.action_names[j]) == a.edges[g.edge_entities.index(g.action_names[i])]
            )


def gn_inputs(graph, obs):
    return ToGraph(graph).graph_of(obs)


def random_policy(policy):
    torch.manual_seed(0)
    policy = policy.double()
    with torch.no_grad():
        for p in policy.parameters():
            p.normal_(0, 0.5)
    return policy


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("options", GN, ids=lambda o: f"{o['block']}-{len(o['hidden'])}")
def test_the_papers_global_readout_is_invariant_and_a_joint_readout_equivariant(robot, options):
    g = entity_graph(robot)
    obs = states(robot, "gn")["observation"]
    invariant = random_policy(GNPolicy(g, len(g.action_names), **options))
    equivariant = random_policy(GNPolicy(g, len(g.action_names), readout="joint", **options))
    broken = random_policy(GNPolicy(g, len(g.action_names), readout="joint", identity=True, **options))
    mlp = random_policy(MLPPolicy(g.obs_dim, len(g.action_names), mlp=(16, 16)))
    critic = random_policy(GNQValue(g, len(g.action_names), **options))
    action = torch.rand(obs.shape[0], len(g.action_names), dtype=obs.dtype) * 2 - 1
    for a in automorphisms(g)[1:]:
        moved = a.observation(obs, g)
        torch.testing.assert_close(
            a.edge_features(gn_inputs(g, obs)[0]), gn_inputs(g, moved)[0], rtol=0, atol=0
        )
        loc, loc_moved = invariant(*gn_inputs(g, obs))[0], invariant(*gn_inputs(g, moved))[0]
        torch.testing.assert_close(loc_moved, loc, rtol=1e-12, atol=1e-12)  # μ(σs) = μ(s)
        loc, loc_moved = equivariant(*gn_inputs(g, obs))[0], equivariant(*gn_inputs(g, moved))[0]
        torch.testing.assert_close(loc_moved, a.actions_of(loc), rtol=1e-12, atol=1e-12)  # μ(σs) = σμ(s)
        assert (loc_moved - loc).abs().max() > 1e-3  # (and not invariant)
        for net in (broken, lambda o: mlp(o)):
            out = net(*gn_inputs(g, obs)) if net is broken else net(obs)
            out_moved = net(*gn_inputs(g, moved)) if net is broken else net(moved)
            assert (out_moved[0] - a.actions_of(out[0])).abs().max() > 1e-3  # no symmetry left
        q, q_moved = critic(*gn_inputs(g, obs), action), critic(*gn_inputs(g, moved), action)
        torch.testing.assert_close(q_moved, q, rtol=1e-12, atol=1e-12)  # Q(σs, a) = Q(s, a): the wrong one
    if len(automorphisms(g)) == 1:
        pytest.skip(f"{robot}'s body graph has no symmetry")


@pytest.mark.parametrize("robot", ["walker2d", "ant"])
@pytest.mark.parametrize("readout", ["global", "joint"])
def test_lrp_inherits_the_symmetry(robot, readout):
    """``R(σs)[σ_a a, σe] = R(s)[a, e]`` (σ_a the identity for the invariant global readout): over
    a state and its mirror image the paper's GN gives one action the same relevance to both legs."""
    g = entity_graph(robot)
    td = states(robot, "gn")
    policy = random_policy(GNPolicy(g, len(g.action_names), hidden=(12, 10), block="full", readout=readout))
    lrp = LRP(policy, g, Epsilon(1e-9))
    column = {e: i for i, e in enumerate(g.entities)}
    for a in automorphisms(g)[1:]:
        moved = td.clone()
        moved["graph", "edges"] = a.edge_features(td["graph", "edges"])
        r, r_moved = lrp(td).entities, lrp(moved).entities  # [B, h, C]
        entity_map = [
            column[g.edge_entities[a.edges[g.edge_entities.index(e)]]] if e in g.edge_entities else column[e]
            for e in g.entities
        ]
        actions = list(range(len(g.action_names))) if readout == "global" else list(a.actions)
        expected = torch.zeros_like(r)
        for i, ti in enumerate(actions):
            for c, tc in enumerate(entity_map):
                expected[:, ti, tc] = r[:, i, c]
        torch.testing.assert_close(r_moved, expected, rtol=1e-9, atol=1e-12)

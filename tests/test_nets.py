"""GN block and the SAC actor/critic modules."""

import pytest
import torch
from helpers import ROBOTS

from lrprl.envs import make_env
from lrprl.nets import GraphNetwork, MeanAggregation, build_actor_critic

pytestmark = pytest.mark.fast


def test_mean_aggregation_is_a_segment_mean():
    agg = MeanAggregation(n_items=4, n_segments=3, segments=[0, 0, 2, 0])
    x = torch.randn(5, 4, 2)
    y = agg(x)
    torch.testing.assert_close(y[:, 0], x[:, [0, 1, 3]].mean(1))
    torch.testing.assert_close(y[:, 1], torch.zeros(5, 2))  # no member: zero mean
    torch.testing.assert_close(y[:, 2], x[:, 2])
    torch.testing.assert_close(MeanAggregation(4)(x).squeeze(-2), x.mean(-2))


def test_gn_output_is_invariant_to_a_consistent_relabelling_of_nodes_and_edges():
    torch.manual_seed(0)
    senders, receivers, n_nodes = [1, 2, 3, 4, 5], [0, 1, 2, 1, 4], 6
    net = GraphNetwork(
        senders,
        receivers,
        n_nodes,
        edge_dim=3,
        node_dim=2,
        global_dim=4,
        heads={"a": 5, "b": 2},
        hidden=(16, 8),
    )
    node_perm = torch.randperm(n_nodes)  # new label of old node i is position of i in perm
    new_label = torch.argsort(node_perm)
    edge_perm = torch.randperm(len(senders))
    s2 = [int(new_label[senders[k]]) for k in edge_perm]
    r2 = [int(new_label[receivers[k]]) for k in edge_perm]
    relabelled = GraphNetwork(
        s2, r2, n_nodes, edge_dim=3, node_dim=2, global_dim=4, heads={"a": 5, "b": 2}, hidden=(16, 8)
    )
    for name, p in net.named_parameters():
        relabelled.get_parameter(name).data.copy_(p.data)
    edges, nodes, globals_ = torch.randn(7, 5, 3), torch.randn(7, n_nodes, 2), torch.randn(7, 4)
    out = net(edges, nodes, globals_)
    out2 = relabelled(edges[:, edge_perm], nodes[:, node_perm], globals_)
    for a, b in zip(out, out2):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    # and the topology matters: wiring edges differently changes the output
    rewired = GraphNetwork([1, 2, 3, 4, 5], [0, 0, 0, 0, 0], n_nodes, 3, 2, 4, {"a": 5, "b": 2}, (16, 8))
    for name, p in net.named_parameters():
        rewired.get_parameter(name).data.copy_(p.data)
    assert not torch.allclose(rewired(edges, nodes, globals_)[0], out[0])


def test_every_gn_submodule_is_called_once_per_forward():
    net = GraphNetwork([1, 2], [0, 1], 3, 2, 0, 3, {"loc": 4, "log_std": 4}, hidden=(8, 4))
    calls = {}
    for name, m in net.named_modules():
        if name:
            m.register_forward_hook(
                lambda mod, i, o, name=name: calls.__setitem__(name, calls.get(name, 0) + 1)
            )
    net(torch.randn(2, 2), torch.randn(3, 0), torch.randn(3))
    assert calls and max(calls.values()) == 1


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_actor_and_critic_shapes(robot, net):
    env = make_env(robot, obs="graph" if net == "gn" else "flat", seed=0)
    actor, qvalue = build_actor_critic(net, env.entity_graph, env.action_spec, hidden=(16, 8), mlp=(32, 32))
    td = env.rollout(4, actor)
    n_actions = len(env.entity_graph.action_names)
    assert td["action"].shape == (4, n_actions) and td["loc"].shape == (4, n_actions)
    assert (td["action"].abs() <= 1).all()
    assert ((td["scale"] >= torch.tensor(-20.0).exp()) & (td["scale"] <= torch.tensor(2.0).exp())).all()
    assert qvalue(td)["state_action_value"].shape == (4, 1)
    batch = env.rollout(3).expand(5, 3)  # arbitrary leading dims
    assert qvalue(actor(batch))["state_action_value"].shape == (5, 3, 1)


def test_the_papers_gn_keeps_the_state_of_earlier_checkpoints():
    """The paper's GN (every variant option at its default) holds exactly the tensors of lrprl
    0.2's — Linear weights and biases, the aggregations' constants — so a run checkpointed before
    the variants existed resumes (its stacked state has these keys and no others)."""
    from tensordict import TensorDict

    from lrprl.envs import entity_graph
    from lrprl.nets.builders import GNPolicy, GNQValue

    g = entity_graph("walker2d")
    for net in (GNPolicy(g, 6, (64, 32)), GNQValue(g, 6, (64, 32))):
        names = {k[-1] for k in TensorDict.from_module(net).keys(True, True)}
        assert names == {"weight", "bias", "segment", "share"}
    full = GNPolicy(g, 6, (64, 32), block="full", readout="joint", identity=True)
    names = {k[-1] for k in TensorDict.from_module(full).keys(True, True)}
    assert {"senders", "receivers", "identity", "output_edges"} <= names

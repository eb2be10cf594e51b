"""The LRP engine: conservation, exactness, agreement with independent implementations, hooks."""

import pytest
import torch
from helpers import ROBOTS, sequential_rollouts
from torch import nn

from lrprl.envs import EnvOptions, entity_graph, make_env
from lrprl.lrp import LRP, AlphaBeta, Epsilon, ZPlus, algorithm1, entity_importance, heatmap, joint_importance
from lrprl.lrp.algorithm import average, episode_summary, rollout_states
from lrprl.nets import build_actor_critic
from lrprl.nets.builders import GNPolicy, MLPPolicy

pytestmark = pytest.mark.fast


def states(robot, net, n=16, seed=0):
    """Real visited states (random actions), with the keys the policy reads."""
    env = make_env(robot, obs="graph" if net == "gn" else "flat", seed=seed)
    td = env.rollout(n, break_when_any_done=False)
    return td.apply(lambda x: x.double() if x.is_floating_point() else x)


def policy(robot, net, bias=True, seed=0):
    g = entity_graph(robot)
    h = len(g.action_names)
    p = GNPolicy(g, h, hidden=(24, 12)) if net == "gn" else MLPPolicy(g.obs_dim, h, mlp=(32, 32))
    return randomised(p, bias, seed)


def randomised(module, bias=True, seed=0, weight=0.5, bias_scale=0.2):
    """``module`` in float64 with every Linear drawn anew (seeded): N(0, weight²) weights, and
    N(0, bias_scale²) biases or none (``bias=False``: zero)."""
    torch.manual_seed(seed)
    module = module.double()
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.Linear):
                m.weight.normal_(0, weight)
                if m.bias is not None:
                    m.bias.normal_(0, bias_scale) if bias else m.bias.zero_()
    return module


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_conservation_without_and_with_biases(robot, net):
    td = states(robot, net)
    for bias in (False, True):
        p = policy(robot, net, bias)
        ex = LRP(p, entity_graph(robot), Epsilon(1e-12))(td)
        total = ex.entities.sum(-1)
        if not bias:
            torch.testing.assert_close(total, ex.output, rtol=1e-6, atol=1e-12)
            assert ex.absorbed.abs().max() < 1e-8
        else:
            assert (total - ex.output).abs().max() > 1e-3  # biases do take relevance
            torch.testing.assert_close(total + ex.absorbed, ex.output, rtol=1e-6, atol=1e-10)
        spread = LRP(p, entity_graph(robot), Epsilon(1e-12, bias="spread"))(td)
        torch.testing.assert_close(
            spread.entities.sum(-1) + spread.absorbed, spread.output, rtol=1e-6, atol=1e-10
        )


def test_a_linear_policy_gives_w_times_x():
    g = entity_graph("walker2d")
    p = MLPPolicy(g.obs_dim, 6, mlp=()).double()  # a = W x + b (the mean half of one Linear)
    td = states("walker2d", "mlp", n=5)
    ex = LRP(p, g, Epsilon(0.0))(td)
    w = p.mlp[0].weight[:6]  # [h, obs]
    x = td["observation"]
    expected = w.unsqueeze(1) * x.unsqueeze(0)  # R[i, t, j] = W_ij x_tj
    torch.testing.assert_close(ex.inputs["observation"], expected, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(ex.absorbed, p.mlp[0].bias[:6].expand(5, 6), rtol=1e-12, atol=1e-12)


def explicit_linear(rule, x, w, b, r):
    """The textbook rules with every z_ij materialised: x [B, in], w [out, in], r [h, B, out]."""
    z_ij = x[:, None, :] * w[None]  # [B, out, in]
    if isinstance(rule, Epsilon):
        z = z_ij.sum(-1) + b
        z = z + rule.epsilon * torch.where(z >= 0, 1.0, -1.0).double()
        return torch.einsum("boi,hbo->hbi", z_ij / z[..., None], r)
    zp, zn = z_ij.clamp(min=0), z_ij.clamp(max=0)
    dp = zp.sum(-1) + b.clamp(min=0) + rule.epsilon
    dn = zn.sum(-1) + b.clamp(max=0) - rule.epsilon
    return torch.einsum("boi,hbo->hbi", rule.alpha * zp / dp[..., None] - rule.beta * zn / dn[..., None], r)


@pytest.mark.parametrize(
    "rule", [Epsilon(1e-9), Epsilon(0.3), AlphaBeta(2.0, 1.0), AlphaBeta(1.5, 0.5), ZPlus()]
)
def test_each_rule_matches_its_explicit_matrix_form(rule):
    torch.manual_seed(1)
    x, w, b, r = (
        torch.randn(7, 5).double(),
        torch.randn(4, 5).double(),
        torch.randn(4).double(),
        torch.randn(3, 7, 4).double(),
    )
    got, _ = rule.linear(x, w, b, r)
    torch.testing.assert_close(got, explicit_linear(rule, x, w, b, r), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("rule", [Epsilon(1e-9), AlphaBeta(2.0, 1.0), ZPlus()])
def test_engine_matches_an_explicit_layer_by_layer_mlp(rule):
    p = policy("walker2d", "mlp")
    td = states("walker2d", "mlp")
    ex = LRP(p, entity_graph("walker2d"), rule)(td)
    linears = [m for m in p.mlp if isinstance(m, nn.Linear)]
    acts = [td["observation"]]
    for m in linears[:-1]:
        acts.append(torch.relu(m(acts[-1])))
    loc = linears[-1](acts[-1])[..., :6]
    r = torch.cat([torch.diag_embed(loc).movedim(-2, 0), torch.zeros(6, 16, 6).double()], -1)
    for m, a in zip(reversed(linears), reversed(acts)):
        r = explicit_linear(rule, a, m.weight, m.bias, r)
    torch.testing.assert_close(ex.inputs["observation"], r, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_lrp0_equals_gradient_times_input_for_relu_nets(robot, net):
    """With ε → 0 and absorbed biases, LRP through ReLU layers, linear aggregations and cat is
    exactly gradient × input (an independent implementation: plain autograd, h backward passes)."""
    p = policy(robot, net)
    td = states(robot, net)
    ex = LRP(p, entity_graph(robot), Epsilon(0.0))(td)
    assert_gradient_times_input(ex, p, td, net, rtol=1e-12, atol=1e-13)


def assert_gradient_times_input(ex, p, td, net, rtol, atol):
    """``ex.inputs`` (relevance of each action, ``[h, B, …]``) is ``x ⊙ ∂μ_i/∂x`` for every
    action i: plain autograd, h backward passes."""
    keys = [("graph", "edges"), ("graph", "nodes"), ("graph", "globals")] if net == "gn" else ["observation"]
    inputs = [td[k].clone().requires_grad_(True) for k in keys]
    loc, _ = p(*inputs)
    for i in range(loc.shape[-1]):
        grads = torch.autograd.grad(loc[..., i].sum(), inputs, retain_graph=True, allow_unused=True)
        for name, x, g in zip(ex.inputs, inputs, grads):
            expected = x * g if g is not None else torch.zeros_like(x)
            torch.testing.assert_close(ex.inputs[name][i], expected.detach(), rtol=rtol, atol=atol)


@pytest.mark.parametrize("robot", ROBOTS)
def test_entities_with_different_inputs_get_different_relevance(robot):
    """A uniform split at an aggregation would give several entities identical relevance."""
    p = policy(robot, "gn")
    td = states(robot, "gn", n=4)
    td["graph", "edges"] = td["graph", "edges"] + torch.rand_like(td["graph", "edges"])  # all distinct
    ex = LRP(p, entity_graph(robot), Epsilon())(td)
    per_entity = ex.entities.sum(-2)  # [B, C]
    for row in per_entity:
        assert len(set(row.round(decimals=10).tolist())) == len(row)


def test_hooks_leave_the_actor_unchanged():
    env = make_env("fetch_reach", obs="graph", seed=0)
    actor, _ = build_actor_critic("gn", env.entity_graph, env.action_spec, hidden=(16, 8))
    td = env.rollout(6)

    def output_and_grads():
        actor.zero_grad()
        out = actor.module[0](td.clone())
        (out["loc"].sum() + out["scale"].sum()).backward()
        return out["loc"].detach(), [q.grad.clone() for q in actor.parameters()]

    before = output_and_grads()
    ex = LRP(actor, env.entity_graph)(td)
    assert ex.entities.shape == (6, 7, 8)
    after = output_and_grads()
    torch.testing.assert_close(before[0], after[0], rtol=0, atol=0)
    for a, b in zip(before[1], after[1]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert all(not m._forward_hooks for m in actor.modules())


def test_algorithm1_scores_and_sign_convention():
    env = make_env("fetch_reach", obs="graph", seed=0)
    actor, _ = build_actor_critic("gn", env.entity_graph, env.action_spec, hidden=(16, 8))
    kwargs = dict(env="fetch_reach", obs="graph")
    st, graph = rollout_states(EnvOptions.of(**kwargs), 0, actor, episodes=2, max_steps=30)
    assert st.shape[0] == 60 and graph.entities == env.entity_graph.entities  # 2 episodes of 30 steps
    r = algorithm1(actor, graph, rollout_states(EnvOptions.of(**kwargs), 0, actor, episodes=1)[0])
    assert r.shape == (7, 8)
    per_step = LRP(actor, env.entity_graph)(st).entities
    torch.testing.assert_close(average(per_step), per_step.mean(0))
    assert (average(per_step, "abs") >= average(per_step).abs() - 1e-7).all()
    h = heatmap(r)
    torch.testing.assert_close(h.amax(-1), torch.ones(7))
    assert entity_importance(r).max() == 1 and joint_importance(r).max() == 1
    torch.testing.assert_close(entity_importance(r), r.mean(0).abs() / r.mean(0).abs().max())
    with pytest.raises(ValueError, match="signed, abs"):
        average(per_step, "squared")


@pytest.mark.parametrize(
    "kwargs,net",
    [
        (dict(env="fetch_reach", obs="graph", gravity_compensation=True), "gn"),
        (dict(env="walker2d", occlude=["thigh"], block=["foot"]), "mlp"),
    ],
)
def test_the_batched_episodes_are_the_lone_envs_episodes_one_after_another(kwargs, net):
    """Algorithm 1's N episodes run side by side are the N a lone env seeded alike runs in turn
    (TorchRL's ``env.rollout``, the oracle): the same starts (goals, reset noise), the same
    lengths (Walker2d's falls), the same states and actions, in episode order. Float64: a batch
    of N rounds like a batch of 1 to ~1e-16, which the closed loop keeps far below the check."""
    env = make_env(**kwargs, seed=11)
    actor, _ = build_actor_critic(net, env.entity_graph, env.action_spec, hidden=(32, 16))
    actor = actor.double()
    lone = sequential_rollouts(env, actor, 4, max_steps=200)
    batched, _ = rollout_states(EnvOptions.of(**kwargs), 11, actor, 4, max_steps=200)
    ends = lambda td: td["next", "done"].reshape(-1).nonzero().flatten().tolist()  # noqa: E731
    assert ends(batched) == ends(lone)
    lengths = set(torch.diff(torch.tensor([-1, *ends(lone)])).tolist())
    assert lengths == {50} if kwargs["env"] == "fetch_reach" else len(lengths) > 1  # Walker2d falls
    for key in [k for k in lone.keys(True, True) if lone.get(k).is_floating_point()]:
        torch.testing.assert_close(batched.get(key), lone.get(key), rtol=1e-9, atol=1e-9, msg=str(key))
    assert torch.equal(batched["step_count"], lone["step_count"])
    summary = episode_summary(batched)  # each episode's length and return, as the lone env's ended
    starts = [0, *[e + 1 for e in ends(lone)[:-1]]]
    assert summary["episode_lengths"] == [e + 1 - a for a, e in zip(starts, ends(lone))]
    returns = [float(lone["next", "reward"][a : e + 1].double().sum()) for a, e in zip(starts, ends(lone))]
    assert summary["episode_returns"] == pytest.approx(returns, rel=1e-6)
    limit = sum(bool(lone["next", "truncated"].reshape(-1)[e]) for e in ends(lone))
    assert summary["episodes_at_time_limit"] == limit == (4 if kwargs["env"] == "fetch_reach" else limit)


def test_chunked_explanations_equal_one_pass():
    p = policy("fetch_reach", "gn")
    td = states("fetch_reach", "gn", n=10).reshape(2, 5)
    whole = LRP(p, entity_graph("fetch_reach"), chunk_size=1000)(td)
    chunked = LRP(p, entity_graph("fetch_reach"), chunk_size=3)(td)
    assert whole.entities.shape == (2, 5, 7, 8) and whole.inputs["edges"].shape == (7, 2, 5, 7, 2)
    torch.testing.assert_close(whole.entities, chunked.entities)
    torch.testing.assert_close(whole.absorbed, chunked.absorbed)
    torch.testing.assert_close(whole.inputs["globals"], chunked.inputs["globals"])


def test_mean_aggregation_is_exact_in_float64():
    from lrprl.nets.gn import MeanAggregation

    agg = MeanAggregation(7).double()
    assert agg.weight[0, 0].item() == 1 / 7 and agg.share.dtype == torch.float64
    x = torch.randn(3, 7, 4, dtype=torch.float64)
    torch.testing.assert_close(agg(x).squeeze(-2), x.mean(-2), rtol=1e-15, atol=1e-15)
    ragged = MeanAggregation(5, 3, [0, 0, 2, 2, 2]).double()
    assert ragged.weight[2, 2].item() == 1 / 3 and ragged.weight[1].abs().sum() == 0


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_spread_biases_conserve_relevance_exactly_even_at_reset_states(robot, net):
    """Reset states have many exact zeros (velocities, dead units): spreading by the structural
    mask (padding, means of nothing), not by ``x != 0``, leaves nothing absorbed."""
    env = make_env(robot, obs="graph" if net == "gn" else "flat", seed=0)
    resets = torch.stack([env.reset() for _ in range(8)])
    for td in (resets, states(robot, net).exclude("next")):
        td = td.apply(lambda x: x.double() if x.is_floating_point() else x)
        ex = LRP(policy(robot, net), entity_graph(robot), Epsilon(1e-12, bias="spread"))(td)
        scale = ex.output.abs().max()
        assert (ex.entities.sum(-1) - ex.output).abs().max() < 1e-12 * scale
        assert ex.absorbed.abs().max() < 1e-12 * scale
        pad = torch.as_tensor(entity_graph(robot).edge_index < 0)
        if net == "gn" and pad.any():  # the edge padding (Walker2d's joints) still gets nothing
            assert ex.inputs["edges"][..., pad].abs().max() == 0


@pytest.mark.parametrize("track", [True, False])
def test_an_empty_batch_gives_empty_results(track):
    td = states("fetch_reach", "gn")[:0]
    ex = LRP(policy("fetch_reach", "gn"), entity_graph("fetch_reach"), track_absorbed=track)(td)
    assert ex.entities.shape == (0, 7, 8) and ex.output.shape == (0, 7)
    assert (ex.absorbed is None) != track and (not track or ex.absorbed.shape == (0, 7))


def test_relevance_can_start_at_the_executed_action():
    p, td = policy("walker2d", "gn"), states("walker2d", "gn")
    at_mean = LRP(p, entity_graph("walker2d"))(td)
    at_action = LRP(p, entity_graph("walker2d"), seed_at="action")(td)
    torch.testing.assert_close(at_action.output, torch.tanh(at_mean.output))
    # ε-LRP is linear in the seed: each action's relevance scales by tanh(μ)/μ
    ratio = (at_action.output / at_mean.output).unsqueeze(-1)
    torch.testing.assert_close(at_action.entities, at_mean.entities * ratio)
    with pytest.raises(ValueError, match="mean, action"):
        LRP(p, entity_graph("walker2d"), seed_at="tanh")

"""Attribution methods side by side (lrprl.explain.attribution) and the reference-aware LRP, with captum
as the oracle: LRP-0 is captum's gradient × input, the reference-aware LRP is captum's DeepLIFT
(rescale) and conserves μ(x) − μ(x̄); Shapley sampling is efficient; an input the policy never
reads gets nothing from any method."""

import captum.attr as ca
import pytest
import torch
from helpers import ROBOTS
from test_lrp import policy, states
from torch import nn

from lrprl.apps.schemas import Method
from lrprl.envs import entity_graph
from lrprl.explain.attribution import METHODS, FlatPolicy, attribute, per_entity
from lrprl.lrp import LRP, AlphaBeta, Epsilon

pytestmark = pytest.mark.fast


def case(robot, net):
    p, g = policy(robot, net), entity_graph(robot)
    obs = states(robot, net)["observation"]
    return p, g, obs, obs.mean(0)


def test_the_apps_method_names_are_the_modules():
    assert tuple(m.name for m in Method) == METHODS


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
@pytest.mark.parametrize("seed_at", ["mean", "action"])
def test_reference_lrp_conserves_the_change_from_the_reference(robot, net, seed_at):
    """``Σ_inputs R_i = f(x) − f(x̄)`` per action, exactly (ε = 0), on real states."""
    p, g, obs, ref = case(robot, net)
    f = FlatPolicy(p, g)
    ex = LRP(p, g, Epsilon(0.0), seed_at=seed_at, reference=f.inputs(ref))(f.inputs(obs))
    out = f(obs) if seed_at == "mean" else torch.tanh(f(obs))
    out_ref = f(ref[None]) if seed_at == "mean" else torch.tanh(f(ref[None]))
    torch.testing.assert_close(ex.output, (out - out_ref).detach(), rtol=0, atol=1e-13)
    torch.testing.assert_close(ex.entities.sum(-1), ex.output, rtol=1e-10, atol=1e-12)
    assert ex.entities.abs().max() > 1e-3  # not conserved by being zero


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_reference_lrp_is_captum_deeplift_and_lrp0_is_captum_gradient_x_input(robot, net):
    p, g, obs, ref = case(robot, net)
    f = FlatPolicy(p, g)
    reference = attribute("lrp_reference", p, g, obs, ref)
    zero = LRP(p, g, Epsilon(0.0))(f.inputs(obs)).entities
    for i in range(len(g.action_names)):
        deeplift = ca.DeepLift(f).attribute(obs, baselines=ref.expand_as(obs), target=i)
        torch.testing.assert_close(reference[:, i], per_entity(deeplift, g), rtol=1e-9, atol=1e-11)
        gxi = ca.InputXGradient(f).attribute(obs, target=i)
        torch.testing.assert_close(zero[:, i], per_entity(gxi, g), rtol=1e-9, atol=1e-11)


def test_the_reference_is_where_the_relevance_is_measured_from():
    """At the reference itself every input gets zero relevance; against zero LRP-0 does not."""
    p, g, obs, _ = case("fetch_reach", "mlp")
    at_self = attribute("lrp_reference", p, g, obs[:4], obs[2])
    assert at_self[2].abs().max() == 0 and at_self[0].abs().max() > 0


def test_a_reference_needs_the_epsilon_rule():
    p, g, obs, ref = case("fetch_reach", "mlp")
    with pytest.raises(ValueError, match="ε-rule"):
        LRP(p, g, AlphaBeta(), reference=FlatPolicy(p, g).inputs(ref))


@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_shapley_sampling_is_efficient_over_the_entities(net):
    """Every sampled permutation's contributions sum to f(x) − f(x̄) (captum sums them in float32),
    and the samples are the same on every call."""
    p, g, obs, ref = case("fetch_reach", net)
    f = FlatPolicy(p, g)
    phi = attribute("shapley_sampling", p, g, obs[:6], ref)
    torch.testing.assert_close(phi.sum(-1), (f(obs[:6]) - f(ref[None])).detach(), rtol=1e-5, atol=1e-5)
    assert torch.equal(phi, attribute("shapley_sampling", p, g, obs[:6], ref))


def test_an_input_the_policy_never_reads_gets_nothing_from_every_method():
    """The goal's first-layer weights zeroed: each method gives the goal exactly 0 (a method that
    spread relevance by position, or by value alone, would not)."""
    p, g, obs, ref = case("fetch_reach", "mlp")
    first = next(m for m in p.modules() if isinstance(m, nn.Linear))
    goal = list(g.obs_indices["goal"])
    with torch.no_grad():
        first.weight[:, goal] = 0
    c = g.entities.index("goal")
    for method in METHODS:
        r = attribute(method, p, g, obs[:8], ref)
        assert r.shape == (8, len(g.action_names), len(g.entities)), method
        assert r[..., c].abs().max() < 1e-12, method
        assert r.abs().max() > 1e-6, method

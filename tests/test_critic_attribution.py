"""What the agent's future depends on: the critic-based methods (lrprl.explain.attribution.CRITIC_METHODS)."""

import pytest
import test_lrp as lrp_test
import torch
from tensordict import TensorDict
from test_lrp import states

from lrprl.envs import entity_graph
from lrprl.explain.attribution import StateValue, attribute, critic_advantage
from lrprl.lrp import LRP, Epsilon
from lrprl.nets.builders import GNPolicy, GNQValue, MLPPolicy, MLPQValue

pytestmark = pytest.mark.fast


def randomised(module, bias=True, seed=0):
    return lrp_test.randomised(module, bias, seed, weight=0.4, bias_scale=0.1)


def test_lrp_of_the_value_follows_both_paths_by_hand():
    """Actor μ = W s (one Linear, bias-free), critic Q = [s, a] · [u, v]: LRP-0 gives entity dim
    i the critic's direct share u_i s_i plus its share of the action's, (W_ji s_i / μ_j) v_j a_j
    (the tanh passes relevance), and the sum over dims is V exactly."""
    g = entity_graph("walker2d")
    actor = randomised(MLPPolicy(g.obs_dim, 6, mlp=()), bias=False)  # [μ, log σ] = W s
    critic = randomised(MLPQValue(g.obs_dim, 6, mlp=()), bias=False)  # Q = [s, a] · w
    s = states("walker2d", "mlp", n=5)["observation"]
    value = StateValue(actor, critic, g)
    r = LRP(value, g, Epsilon(0.0))(TensorDict({"observation": s}, [5]))
    w_mu, w_q = actor.mlp[0].weight[:6], critic.mlp[0].weight[0]
    u, v = w_q[: g.obs_dim], w_q[g.obs_dim :]
    mu = s @ w_mu.T
    a = torch.tanh(mu)
    expected = u * s + ((w_mu * s[:, None, :]) / mu[..., None] * (v * a)[..., None]).sum(1)
    torch.testing.assert_close(r.inputs["observation"][0], expected, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(r.entities.sum(-1)[:, 0], value(s)[:, 0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("robot", ["walker2d", "fetch_reach"])
@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_lrp_of_the_value_conserves_through_gn_and_mlp_critics(robot, net):
    g = entity_graph(robot)
    h = len(g.action_names)
    if net == "gn":
        actor, critic = (
            GNPolicy(g, h, (12, 8), block="full"),
            GNQValue(g, h, (12, 8), block="full", mlp=(16,)),
        )
    else:
        actor, critic = MLPPolicy(g.obs_dim, h, (16, 16)), MLPQValue(g.obs_dim, h, (16, 16))
    actor, critic = randomised(actor, bias=False), randomised(critic, bias=False, seed=1)
    s = states(robot, "gn")["observation"]
    reference = torch.zeros_like(s[0])
    r = attribute("lrp_value", actor, g, s, reference, critics=(critic, critic))
    value = StateValue(actor, critic, g)(s)[:, 0]  # (ε = 1e-9 absorbs ~1e-8 where a neuron is near 0)
    torch.testing.assert_close(r.sum(-1)[:, 0], value, rtol=1e-6, atol=1e-7)
    ig = attribute("integrated_gradients_value", actor, g, s, reference, critics=(critic, critic))
    assert ig.shape == r.shape == (s.shape[0], 1, len(g.entities))


def test_the_advantage_loss_is_zero_for_an_entity_the_actor_ignores_and_the_critics_min_else():
    g = entity_graph("walker2d")
    actor = randomised(MLPPolicy(g.obs_dim, 6, (16, 16)))
    with torch.no_grad():  # the actor reads nothing of the left foot
        actor.mlp[0].weight[:, list(g.obs_indices["foot_left"])] = 0
    q1, q2 = (
        randomised(MLPQValue(g.obs_dim, 6, (16,)), seed=1),
        randomised(MLPQValue(g.obs_dim, 6, (16,)), seed=2),
    )
    s = states("walker2d", "mlp")["observation"]
    reference = s.mean(0)
    adv = critic_advantage(actor, (q1, q2), g, s, reference)[:, 0]  # [B, C]
    column = list(g.entities)
    assert adv[:, column.index("foot_left")].abs().max() == 0
    thigh = s.clone()
    thigh[:, list(g.obs_indices["thigh"])] = reference[list(g.obs_indices["thigh"])]
    with torch.no_grad():
        act, moved = torch.tanh(actor(s)[0]), torch.tanh(actor(thigh)[0])
        expected = torch.minimum(q1(s, act), q2(s, act)) - torch.minimum(q1(s, moved), q2(s, moved))
    torch.testing.assert_close(adv[:, column.index("thigh")], expected[:, 0], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="needs the agent's critics"):
        attribute("critic_advantage", actor, g, s, reference)

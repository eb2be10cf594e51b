"""The module-following LRP engine against the hand-written engine it replaced (the oracle:
``tests/oracle_lrp.py``, which walks the paper's GN and the MLP by their submodule names), and
through every GN variant, which no hand-written backward covers."""

import itertools
from pathlib import Path

import pytest
import torch
from helpers import ROBOTS
from oracle_lrp import OracleLRP
from test_lrp import assert_gradient_times_input, policy, randomised, states
from torch import nn

from lrprl.envs import entity_graph
from lrprl.explain.relevance import load_policy
from lrprl.lrp import LRP, AlphaBeta, Epsilon, ZPlus
from lrprl.nets.builders import GNPolicy

pytestmark = pytest.mark.fast
RESULTS = Path(__file__).parents[1] / "docs" / "results"
RULES = [
    Epsilon(1e-9),
    Epsilon(0.25),
    Epsilon(1e-9, bias="spread"),
    AlphaBeta(2.0, 1.0),
    ZPlus(),
    ZPlus("spread"),
]


def same(new, old, conserving=True):
    """Equal relevance; equal absorbed relevance for the ε-rule, where what the inputs did not
    receive is the biases' and ε's shares (αβ is not conserving even without biases: the new
    engine's ``absorbed`` is ``output − Σ R``, the oracle's the bias shares alone)."""
    for name in old.inputs:
        torch.testing.assert_close(new.inputs[name], old.inputs[name], rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(new.entities, old.entities, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(new.output, old.output, rtol=0, atol=0)
    if conserving:
        torch.testing.assert_close(new.absorbed, old.absorbed, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("robot", ["walker2d", "fetch_reach"])
@pytest.mark.parametrize("net", ["gn", "mlp"])
@pytest.mark.parametrize("rule", RULES, ids=repr)
def test_the_engine_gives_the_oracles_numbers(robot, net, rule):
    p, td, g = policy(robot, net), states(robot, net), entity_graph(robot)
    for seed_at in ("mean", "action"):
        new, old = LRP(p, g, rule, seed_at=seed_at)(td), OracleLRP(p, g, rule, seed_at=seed_at)(td)
        same(new, old, conserving=isinstance(rule, Epsilon))


@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_the_engine_gives_the_oracles_numbers_against_a_reference(net):
    p, td, g = policy("fetch_reach", net), states("fetch_reach", net), entity_graph("fetch_reach")
    reference = td[3]
    same(
        LRP(p, g, Epsilon(1e-9), reference=reference)(td),
        OracleLRP(p, g, Epsilon(1e-9), reference=reference)(td),
    )


@pytest.mark.parametrize(
    "agents", ["fetch_reach_recipe/gn/seed0", "walker2d_recipe/gn64/seed0", "walker2d_recipe/mlp256/seed2"]
)
def test_the_engine_gives_the_oracles_numbers_on_committed_agents(agents):
    actor, config, _ = load_policy(RESULTS / agents)
    actor = actor.double()
    robot = config["env"]["name"]
    net = config["net"]["kind"]
    td, g = states(robot, net, n=32), entity_graph(robot)
    same(LRP(actor, g)(td), OracleLRP(actor, g)(td))


VARIANTS = [
    dict(block=b, readout=r, identity=i, hidden=h)
    for (b, r, i), h in itertools.product(
        itertools.product(["simplified", "full"], ["global", "joint"], [False, True]), [(12,), (12, 10, 8)]
    )
]


def variant(robot, bias=True, seed=0, **options):
    g = entity_graph(robot)
    return randomised(GNPolicy(g, len(g.action_names), **options), bias, seed)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("options", VARIANTS, ids=lambda o: "-".join(map(str, o.values())))
def test_lrp0_is_gradient_times_input_through_every_gn_variant(robot, options):
    """Bias-free, ε → 0: relevance of action i = x ⊙ ∂μ_i/∂x, with relevance of action i seeded at
    its own head (a joint readout's own joint's edge) and sent back through φe's end nodes and
    globals; conserved per action, for every block, depth, readout and identity feature."""
    p, td, g = variant(robot, bias=False, **options), states(robot, "gn"), entity_graph(robot)
    ex = LRP(p, g, Epsilon(0.0))(td)
    assert_gradient_times_input(ex, p, td, "gn", rtol=1e-10, atol=1e-12)
    constant = ex.absorbed  # the identity one-hot is a constant input: what it gets is absorbed
    if not options["identity"]:
        torch.testing.assert_close(ex.entities.sum(-1), ex.output, rtol=1e-9, atol=1e-12)
        assert constant.abs().max() < 1e-9
    torch.testing.assert_close(ex.entities.sum(-1) + ex.absorbed, ex.output, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("options", VARIANTS, ids=lambda o: "-".join(map(str, o.values())))
def test_spread_biases_conserve_relevance_through_every_gn_variant(options):
    p, td, g = variant("fetch_reach", **options), states("fetch_reach", "gn"), entity_graph("fetch_reach")
    ex = LRP(p, g, Epsilon(1e-12, bias="spread"))(td)
    if not options["identity"]:  # (the identity's share stays with it, a constant's)
        torch.testing.assert_close(ex.entities.sum(-1), ex.output, rtol=1e-8, atol=1e-10)
    assert (ex.inputs["edges"][..., torch.as_tensor(g.edge_index < 0)] == 0).all()  # padding gets none


def test_a_module_without_a_rule_is_refused_in_one_line():
    g = entity_graph("walker2d")
    net = nn.Sequential(nn.Linear(g.obs_dim, 8), nn.LayerNorm(8), nn.Linear(8, 6))
    with pytest.raises(TypeError, match=r"no LRP rule for module '1' of type LayerNorm"):
        LRP(net, g)


def test_a_functional_op_outside_the_modules_is_refused():
    class Summing(nn.Module):
        def __init__(self):
            super().__init__()
            self.linear = nn.Linear(17, 6)

        def forward(self, x):
            return self.linear(x) * 2.0

    g = entity_graph("walker2d")
    with pytest.raises(TypeError, match="depends on Mul outside any module with an LRP rule"):
        LRP(Summing().double(), g)(states("walker2d", "mlp"))


def test_a_module_called_twice_gets_a_rule_per_call():
    """The pitfall of recording hooks (a second call overwrites the first's input) is gone: each
    call has its own rule; ``f(f(x))`` with a bias-free linear f is W² x, relevance W²_ij x_j."""

    class Twice(nn.Module):
        def __init__(self):
            super().__init__()
            self.linear = nn.Linear(17, 17, bias=False)

        def forward(self, x):
            return self.linear(self.linear(x))[..., :6]

    torch.manual_seed(0)
    net = Twice().double()
    td = states("walker2d", "mlp", n=4)
    ex = LRP(net, entity_graph("walker2d"), Epsilon(0.0))(td)
    w2 = (net.linear.weight @ net.linear.weight)[:6]
    torch.testing.assert_close(
        ex.inputs["observation"], w2[:, None, :] * td["observation"][None], rtol=1e-10, atol=1e-12
    )

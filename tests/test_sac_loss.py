"""The member-axis SAC loss against TorchRL's SACLoss, its oracle."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SACLoss, SoftUpdate

from lrprl.envs import make_env
from lrprl.nets.builders import build_actor_critic, obs_keys
from lrprl.sac.loss import METRICS, StackedSACLoss
from lrprl.sac.member_state import export_policy, member_state

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")


def nets(env, net):
    actor, q1 = build_actor_critic(net, env.entity_graph, env.action_spec, (16, 8), (32, 32))
    q2 = build_actor_critic(net, env.entity_graph, env.action_spec, (16, 8), (32, 32))[1]
    return actor, q1, q2


def into_sacloss(ref: SACLoss, q1, q2) -> None:
    """Our twin critics (and targets) into SACLoss's stacked ``[2, …]`` critic parameters."""
    for twin, q in enumerate((q1, q2)):
        ours = {".".join(k): v for k, v in TensorDict.from_module(q.module).items(True, True)}
        for key, t in ref.qvalue_network_params.items(True, True):
            name = ".".join(key)
            (match,) = [n for n in ours if name.endswith("." + n)]
            t.data[twin].copy_(ours[match])
            ref.target_qvalue_network_params.get(key).data[twin].copy_(ours[match])


@pytest.mark.parametrize("net,members", [("mlp", 2), ("gn", 2), ("gn", 1)])
def test_the_stacked_loss_is_torchrls_sacloss(net, members):
    """Same batch, same draws: member 0's losses equal SACLoss's at each of 3 Adam + SoftUpdate
    steps, and afterwards its parameters, targets, temperature and Adam moments do too; member 1
    (other nets, other data) does not disturb it. A lone member (``members=1``: the GN policy
    without vmap, lrprl.sac.member_axis) is SACLoss too."""
    torch.manual_seed(0)
    env = make_env("walker2d", obs="graph" if net == "gn" else "flat")
    (actor, q1, q2), (other, o1, o2) = nets(env, net), nets(env, net)
    policy = [a.module[0].module for a in (actor, other)]
    twins = [(q1.module, q2.module), (o1.module, o2.module)]
    loss = StackedSACLoss(policy[:members], twins[:members], obs_keys(net), target_entropy=-6)
    loss.make_value_estimator(gamma=0.99)
    target, optimizer = (
        SoftUpdate(loss, tau=0.005),
        torch.optim.Adam(loss.parameters(), lr=3e-4, foreach=True),
    )
    ref = SACLoss(actor, q1, num_qvalue_nets=2, loss_function="l2", target_entropy="auto", delay_qvalue=True)
    ref.make_value_estimator(gamma=0.99)
    into_sacloss(ref, q1, q2)
    ref_target, ref_optimizer = SoftUpdate(ref, tau=0.005), torch.optim.Adam(ref.parameters(), lr=3e-4)
    data = env.rollout(300, break_when_any_done=False)
    for step in range(3):
        torch.manual_seed(100 + step)
        batch = data[torch.randint(0, 300, (32,))]
        state = torch.get_rng_state()
        expected = ref(batch.clone())
        torch.set_rng_state(state)  # the draws SACLoss made, in its order: ε' (for a'), then ε
        mine = batch.clone().set(("next", "noise"), torch.empty(batch["action"].shape).normal_())
        mine["noise"] = torch.empty(batch["action"].shape).normal_()
        theirs = data[torch.randint(0, 300, (32,))].clone()
        theirs["noise"], theirs["next", "noise"] = (
            torch.randn_like(mine["noise"]),
            torch.randn_like(mine["noise"]),
        )
        out = loss(torch.stack([mine, theirs][:members]))
        for key in METRICS:
            assert out[key][0].item() == pytest.approx(expected[key].item(), rel=1e-6, abs=1e-6), key
        (expected["loss_actor"] + expected["loss_qvalue"] + expected["loss_alpha"]).backward()
        ref_optimizer.step(), ref_optimizer.zero_grad(), ref_target.step()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).sum().backward()
        optimizer.step(), optimizer.zero_grad(), target.step()
    export_policy(loss, 0, policy[1])  # member 0's policy, into a lone network
    for name, value in policy[1].state_dict().items():
        torch.testing.assert_close(
            value, ref.actor_network_params.flatten_keys(".")[f"module.0.module.{name}"]
        )
    mine = member_state(loss, optimizer, 0)["sac"]
    for ours, theirs in (
        ("qvalue_network_params", "qvalue_network_params"),
        ("target_qvalue_network_params",) * 2,
    ):
        params = getattr(ref, theirs).flatten_keys(".")
        for key in params.keys():
            name = key.removeprefix("module.")
            torch.testing.assert_close(mine[f"{ours}.{name}"], params[key], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(mine["log_alpha"], ref.log_alpha.data)
    # Adam's moments, parameter by parameter (SACLoss's names less its module prefixes are ours)
    ref_moments = {
        name.replace("module.0.module.", "").replace("module.", ""): ref_optimizer.state[p]
        for name, p in ref.named_parameters()
    }
    ours = member_state(loss, optimizer, 0)["optimizer"]
    names = [name for name, _ in loss.named_parameters()]
    assert sorted(names) == sorted(ref_moments) and len(ours) == len(names)
    for i, name in enumerate(names):
        for key in ("exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(
                ours[i][key],
                ref_moments[name][key].reshape(ours[i][key].shape),
                rtol=1e-4,
                atol=1e-8,
                msg=lambda m, name=name, key=key: f"{name} {key}: {m}",
            )
        assert ours[i]["step"].item() == ref_moments[name]["step"].item() == 3


def test_bf16_autocast_stays_close_to_fp32():
    torch.manual_seed(0)
    env = make_env("walker2d", obs="graph")
    actor, q1, q2 = nets(env, "gn")
    batch = env.rollout(64, break_when_any_done=False)
    batch["noise"], batch["next", "noise"] = (
        torch.randn(batch["action"].shape),
        torch.randn(batch["action"].shape),
    )
    out = {}
    for precision in ("fp32", "bf16"):
        loss = StackedSACLoss(
            [actor.module[0].module],
            [(q1.module, q2.module)],
            obs_keys("gn"),
            target_entropy=-6,
            precision=precision,
        )
        out[precision] = loss(torch.stack([batch]))
    for key in ("loss_actor", "loss_qvalue"):
        assert out["bf16"][key].item() != out["fp32"][key].item()  # it did compute in bf16
        assert out["bf16"][key].item() == pytest.approx(out["fp32"][key].item(), rel=0.05, abs=0.05)

"""SAC really learns: on FetchReachJoint with gravity compensation (the easy setting), a few
thousand frames of MLP-SAC beat a uniformly random policy on the deterministic evaluation."""

import torch
from helpers import config, train_run

from lrprl.envs import make_env
from lrprl.sac import EVAL_SEED_OFFSET


def test_eval_return_rises_above_a_random_policy(tmp_path):
    cfg = config(
        "env=fetch_reach",
        "env.gravity_compensation=true",
        "net=mlp",
        "net.mlp_hidden=[256,256]",
        "sac.batch_size=256",
        "budget.total_frames=3000",
        "budget.init_random_frames=500",
        "budget.eval_every=500",
        "budget.eval_episodes=10",
        "budget.final_k=3",
        "budget.checkpoint_every=0",
    )
    result = train_run(cfg, tmp_path)
    env = make_env("fetch_reach", gravity_compensation=True, seed=EVAL_SEED_OFFSET)
    random_return = sum(env.rollout(100)["next", "reward"].sum().item() for _ in range(20)) / 20
    curve = [e["return"] for e in result["eval_curve"]]
    assert result["final_performance"] > random_return + 1.0, (random_return, curve)
    assert result["final_performance"] > curve[0], curve  # better than the untrained policy
    assert torch.isfinite(torch.tensor(curve)).all()

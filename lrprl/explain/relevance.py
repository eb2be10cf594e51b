"""Phase one, second half: explain trained policies with LRP (Algorithm 1) and aggregate seeds.

For every run directory: load the final policy (its checkpoint, or its ``actor.pt``), run ``episodes``
deterministic episodes in the run's own environment (ablations included), explain every visited
state, average (Algorithm 1). Across runs (seeds) the matrices are averaged; the heatmap and the
importances of that mean are reported, with the per-seed values beside them.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import torch

from lrprl.analysis.heatmap_reading import count_readings, read_heatmap
from lrprl.envs import EnvOptions, make_env
from lrprl.explain.relevance_files import write
from lrprl.lrp import make_rule
from lrprl.lrp.algorithm import (
    RELEVANCE_TOPIC,
    algorithm1,
    episode_summary,
    relevance_message,
    rollout_states,
    scores,
)
from lrprl.nets.builders import build_actor, build_qvalue, net_options
from lrprl.runs import checkpoint
from lrprl.runs.finding import done_runs, policy_problem
from lrprl.runs.mcap_log import rewrite_log
from lrprl.runs.run import CHECKPOINTS, CRITIC, LOG, POLICY, RESULT, read_result

EXPLAIN_SEED_OFFSET = 2_000_029


def load_policy(run_dir: Path, device="cpu"):
    """``(actor, config, frames)`` of a trained run, from its newest readable checkpoint, or where
    it has none from its ``actor.pt`` (a done run's final policy; a committed study ships only
    that and ``result.json``); builds only the actor (and one env for its specs)."""
    result = read_result(run_dir)
    if result is None or "config" not in result:
        raise ValueError(
            f"{run_dir}: no readable {RESULT}" if result is None else f"{run_dir / RESULT} has no config"
        )
    config = result["config"]
    ckpt = checkpoint.latest(Path(run_dir) / CHECKPOINTS)
    problem = policy_problem(run_dir) if ckpt is None else None
    if problem:
        raise checkpoint.CheckpointError(problem)
    env = make_env(EnvOptions.of_config(config))
    net = config["net"]
    actor = build_actor(net["kind"], env.entity_graph, env.action_spec, **net_options(net))
    env.close()
    if ckpt is None:
        path = Path(run_dir) / POLICY
        try:
            actor.load_state_dict(torch.load(path, weights_only=True))
        except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as e:
            size = path.stat().st_size
            raise checkpoint.CheckpointError(
                f"{path} is unreadable ({size} bytes: truncated, or not a policy of this run): {e}"
            ) from None
        return actor.to(device), config, int(result["frames"])
    saved = checkpoint.load_state(ckpt)
    if "actor" in saved:
        actor.load_state_dict(saved["actor"])
    elif "loss" in saved:  # lrprl 0.1: TorchRL SACLoss's state, the actor's under this prefix
        prefix = "actor_network_params."
        actor.load_state_dict(
            {k.removeprefix(prefix): v for k, v in saved["loss"].items() if k.startswith(prefix)}
        )
    else:
        raise checkpoint.CheckpointError(f"checkpoint {ckpt} holds no policy")
    return actor.to(device), config, int(ckpt.name)


def load_critics(run_dir: Path, device="cpu"):
    """``(Q₁, Q₂, config)``: a trained run's twin critics (TensorDictModules writing
    ``state_action_value``), from its ``critic.pt`` (weights only), or where it has none from its
    newest checkpoint; a ``CheckpointError`` for a run that kept neither (runs made before lrprl
    kept its critics ship ``actor.pt`` alone)."""
    from lrprl.sac.member_state import critic_state

    result = read_result(run_dir)
    if result is None:
        raise ValueError(f"{run_dir}: no readable {RESULT}")
    config = result["config"]
    path = Path(run_dir) / CRITIC
    if path.is_file():
        try:
            state = torch.load(path, weights_only=True)
        except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as e:
            raise checkpoint.CheckpointError(
                f"{path} is unreadable ({path.stat().st_size} bytes): {e}"
            ) from None
    else:
        ckpt = checkpoint.latest(Path(run_dir) / CHECKPOINTS)
        if ckpt is None:
            raise checkpoint.CheckpointError(
                f"{run_dir}: no {CRITIC} and no checkpoint (a run that kept only its actor)"
            )
        state = critic_state(checkpoint.load_state(ckpt)["sac"])
    env = make_env(EnvOptions.of_config(config))
    net = config["net"]
    critics = [build_qvalue(net["kind"], env.entity_graph, env.action_spec, **net_options(net)) for _ in "12"]
    env.close()
    for q, name in zip(critics, ("q1", "q2")):
        q.module.load_state_dict(state[name])
    return critics[0].to(device), critics[1].to(device), config


def policies(runs, agents=(), robot: str | None = None, skipped: list | None = None):
    """The policies to analyse: every done run's under ``runs`` (:func:`load_policy`), then every
    agent of ``agents`` trained elsewhere on ``robot`` (:func:`lrprl.explain.agents.load_agent`), as
    ``(source, actor, config, frames, about)``; one that cannot load goes to ``skipped`` with
    the reason (the others go on). ``about`` is ``{}`` for a run, what the agent is for an agent."""
    from lrprl.explain.agents import load_agent

    skipped = [] if skipped is None else skipped
    for run_dir in done_runs(runs, skipped) if runs else ():
        try:
            actor, config, frames = load_policy(run_dir)
        except (ValueError, checkpoint.CheckpointError) as e:
            skipped.append({"run_dir": str(run_dir), "reason": str(e)})
            continue
        yield str(run_dir), actor, config, frames, {}
    for spec in agents:
        try:
            actor, config, about = load_agent(spec, robot)
        except ValueError as e:
            skipped.append({"run_dir": spec, "reason": str(e)})
            continue
        yield spec, actor, config, None, {"agent": spec, **about}


def described(source: str, config: dict, frames, about: dict) -> dict:
    """What a result records of the policy it is of: its run (or agent), seed, frames, env, net."""
    head = {"agent": source} if about else {"run_dir": source}
    net = about.get("kind", config["net"]["kind"])
    return head | {"seed": config["seed"], "frames": frames, "env": config["env"]["name"], "net": net} | about


def explain_policy(actor, config, episodes, rule, sign: str = "signed", seed_at: str = "mean"):
    """Algorithm 1 on one policy in its run config's env: ``(R [h, C], info)``.

    The policy is explained in float64, its rollouts included (:func:`rollout_states`): in
    float32 the episodes, and so the relevance, move by up to ~1 % between CPUs (other matmul
    kernels: another summation order, amplified by the closed loop); in float64 they agree to
    ~1e-12 (``MKL_CBWR`` forces the other paths on one machine; tests/test_committed_agents.py)."""
    actor = actor.double()
    states, graph = rollout_states(
        EnvOptions.of_config(config), config["seed"] + EXPLAIN_SEED_OFFSET, actor, episodes
    )
    r = algorithm1(actor, graph, states, rule, sign, seed_at)
    return r, {
        "steps": int(states.shape[0]),
        "actions": list(graph.action_names),
        "entities": list(graph.entities),
    } | episode_summary(states)


def log_relevance(run_dir: Path, message: dict) -> None:
    """Add a ``/relevance`` message to a finished run log (rewritten crash-safely)."""
    writer, _ = rewrite_log(Path(run_dir) / LOG)
    writer.log(RELEVANCE_TOPIC, message)
    writer.close()


def during_training(config: dict):
    """The ``on_eval`` callbacks of a run config: with ``explain_during_training``, Algorithm 1
    on each evaluation's states with the configured rule (``explain.*``), logged to ``/relevance``;
    the importances also go into the evaluation's entry of the eval curve (``result.json``)."""
    if not config.get("explain_during_training"):
        return []
    settings = config["explain"]
    rule = dict(settings["rule"])
    rule = make_rule(rule.pop("name"), **rule)

    def log_relevance_of(frames, states, actor, graph, writer):
        r = algorithm1(actor, graph, states, rule, settings["sign"], settings["seed_at"])
        message = relevance_message(r, frames, graph.action_names, graph.entities, source="training")
        writer.log(RELEVANCE_TOPIC, message)
        return {k: message[k] for k in ("entity_importance", "joint_importance")}  # into the eval curve

    return [log_relevance_of]


def explain(
    runs,
    out: Path,
    episodes: int = 20,
    rule=None,
    sign: str = "signed",
    log_to_runs: bool = True,
    seed_at: str = "mean",
    agents=(),
    env: str | None = None,
    seed_norm: str = "none",
) -> dict:
    """Explain every run found under ``runs`` and every agent of ``agents`` (trained elsewhere,
    on the robot ``env``: :mod:`lrprl.explain.agents`); write relevance.json/.npz and the figures in
    ``out``. ``seed_norm``: how the seeds' matrices are pooled (:func:`pooled`)."""
    rule = rule or make_rule("epsilon")
    matrices, infos, skipped = _explain_runs(runs, episodes, rule, sign, seed_at, log_to_runs, agents, env)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)  # only once there is something to write
    report = _relevance_report(matrices, infos, skipped, seed_norm)
    report.update(
        rule=vars(rule) | {"name": type(rule).__name__}, sign=sign, seed_at=seed_at, episodes=episodes
    )
    write(out, report, torch.stack(matrices))
    return report


def _explain_runs(runs, episodes, rule, sign, seed_at, log_to_runs, agents=(), env=None):
    """Algorithm 1 on every done run and every agent: ``(matrices, infos, skipped)``; skipped
    runs say why."""
    matrices, infos, skipped = [], [], []
    for run_dir, actor, config, frames, about in policies(runs, agents, env, skipped):
        r, info = explain_policy(actor, config, episodes, rule, sign, seed_at)
        info = described(run_dir, config, frames, about) | info
        if infos and (info["actions"], info["entities"]) != (infos[0]["actions"], infos[0]["entities"]):
            skipped.append(
                {"run_dir": str(run_dir), "reason": "different actions/entities from the first run"}
            )
            continue
        matrices.append(r)
        infos.append(info)
        if log_to_runs and "agent" not in info:
            message = relevance_message(
                r,
                info["frames"],
                info["actions"],
                info["entities"],
                episodes=episodes,
                source="lrprl-explain",
            )
            log_relevance(run_dir, message)
    if not matrices:
        raise ValueError(f"no explainable run under {list(map(str, runs)) + list(agents)}: {skipped}")
    return matrices, infos, skipped


def pooled(matrices: list[torch.Tensor], seed_norm: str = "none") -> torch.Tensor:
    """The seeds' ``[h, C]`` matrices pooled: their mean (``none``: the paper's, where a seed
    whose relevance is larger in scale weighs more), or the mean of each scaled to
    ``max |R| = 1`` (``max``: every seed weighs the same; the heatmap and importances are
    max-normalised afterwards either way)."""
    if seed_norm not in ("none", "max"):
        raise ValueError(f"unknown seed_norm {seed_norm!r}; valid: none, max")
    stack = torch.stack(matrices)
    if seed_norm == "max":
        scale = stack.abs().amax((1, 2), keepdim=True)
        stack = stack / torch.where(scale > 0, scale, torch.ones_like(scale))
    return stack.mean(0)


def repool(report: dict, seed_norm: str) -> dict:
    """A ``relevance.json``'s seeds pooled again (:func:`pooled`) from its per-run matrices: the
    same explanation, no episode run again."""
    scored = ("relevance", "entity_importance", "joint_importance")
    matrices = [torch.tensor(r["relevance"], dtype=torch.float64) for r in report["per_run"]]
    infos = [{k: v for k, v in r.items() if k not in scored} for r in report["per_run"]]
    kept = {k: report[k] for k in ("rule", "sign", "seed_at", "episodes") if k in report}
    return _relevance_report(matrices, infos, report["skipped"], seed_norm) | kept


def _relevance_report(matrices, infos, skipped, seed_norm: str = "none") -> dict:
    """``relevance.json``: the pooled matrix (:func:`pooled`), its scores and reading, each
    seed's own, and how many seeds show each reading (``seed_agreement``, :func:`count_readings`)."""
    mean = pooled(matrices, seed_norm)
    views = scores(mean)
    own = [scores(m) for m in matrices]
    actions, entities = infos[0]["actions"], infos[0]["entities"]
    return {
        "env": infos[0]["env"],
        "net": infos[0]["net"],
        "actions": actions,
        "entities": entities,
        "relevance": mean.tolist(),
        **views,
        "reading": read_heatmap(views["heatmap"], actions, entities),
        "seed_agreement": count_readings(
            [v["heatmap"] for v in own],
            [v["entity_importance"] for v in own],
            [v["joint_importance"] for v in own],
            actions,
            entities,
        ),
        "per_run": [
            info | {"relevance": m.tolist()} | {k: v for k, v in views_m.items() if k != "heatmap"}
            for info, m, views_m in zip(infos, matrices, own)
        ],
        "skipped": skipped,
        "seed_norm": seed_norm,
    }

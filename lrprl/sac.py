"""Phase one of the paper: Soft Actor-Critic with GN (or MLP) function approximators.

TorchRL ``SACLoss`` (Haarnoja et al. 2018b, automatic temperature), twin Q, no value net::

    J_Q(θ_i) = E[(Q_θi(s, a) − y)²],   y = r + γ (1 − d) (min_j Q_θ̄j(s', a') − α log π(a'|s')),  a' ~ π(·|s')
    J_π(ψ)   = E[α log π(ã|s) − min_i Q_θi(s, ã)],                                            ã ~ π(·|s)
    J(α)     = −E[log α · (log π(ã|s) + H̄)],  H̄ = −|A|
    θ̄_i ← τ θ_i + (1 − τ) θ̄_i                                                          (SoftUpdate)

One Adam step on the three losses per update, ``utd`` updates per collected frame after
``init_random_frames`` uniformly random frames. Evaluation: ``eval_episodes`` episodes of the
deterministic policy ``a = tanh(μ(s))``. See :func:`train` for the files a run writes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SACLoss, SoftUpdate
from tqdm import tqdm

from lrprl import checkpoint
from lrprl.config import parse_setting
from lrprl.envs import make_env, validate
from lrprl.logging import MCAPLogger, McapWriter, read_log, write_log
from lrprl.lrp import LRP
from lrprl.lrp.algorithm import RELEVANCE_TOPIC, average, relevance_message, rollout_states
from lrprl.nets import build_actor_critic

RESULT = "result.json"
LOG = "run.mcap"
CHECKPOINTS = "checkpoints"
EVAL_SEED_OFFSET = 1_000_003


class DivergedError(FloatingPointError):
    pass


class RunDirConflict(RuntimeError):
    pass


def plain_config(cfg) -> dict:
    """The resolved config as plain JSON-able data (enums as their names)."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True, enum_to_str=True, throw_on_missing=True)
    return dict(cfg)


def config_hash(config: dict) -> str:
    """sha256 of the config minus fields that do not change the result (progress bar)."""
    relevant = {k: v for k, v in config.items() if k not in ("progress",)}
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


def setting_of(config: dict) -> str:
    """The canonical setting name of a run (``standard``, ``occlude:torso``, ``block:foot``)."""
    kind, names = ablation_of(config)
    return "standard" if kind == "none" else f"{kind}:{'+'.join(names)}"


def ablation_of(config: dict) -> tuple[str, list[str]]:
    """(kind, names) of a run: from ``setting`` when given, else from the ``ablation`` group."""
    if config.get("setting"):
        if config["ablation"]["kind"] != "none":
            raise ValueError("give either setting=... or ablation=..., not both")
        return parse_setting(config["setting"])
    ablation = config["ablation"]
    kind = ablation["kind"]
    return kind, list(
        ablation["entities"] if kind == "occlude" else ablation["joints"] if kind == "block" else []
    )


def env_kwargs(config: dict) -> dict:
    """Arguments of :func:`lrprl.envs.make_env` for a run config; checks every name first."""
    ablation, env = config["ablation"], config["env"]
    kind, names = ablation_of(config)
    occlude = names if kind == "occlude" else []
    block = names if kind == "block" else []
    if kind == "occlude" and not occlude:
        raise ValueError("ablation=occlude needs ablation.entities=[...]")
    if kind == "block" and not block:
        raise ValueError("ablation=block needs ablation.joints=[...]")
    kwargs = dict(
        env=env["name"],
        obs="graph" if config["net"]["kind"] == "gn" else "flat",
        occlude=occlude,
        block=block,
        block_mode=ablation["mode"],
        max_episode_steps=env["max_episode_steps"],
        gravity_compensation=env["gravity_compensation"],
        include_rootx=env["include_rootx"],
    )
    validate(kwargs["env"], kwargs["obs"], occlude, block, kwargs["block_mode"], kwargs["include_rootx"])
    return kwargs


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def build(config: dict, device: torch.device):
    """Envs, actor, critic, loss, target updater, optimiser and replay buffer of a run."""
    kwargs = env_kwargs(config)
    env, eval_env = make_env(**kwargs, device=device), make_env(**kwargs, device=device)
    net, sac = config["net"], config["sac"]
    actor, qvalue = build_actor_critic(
        net["kind"], env.entity_graph, env.action_spec, tuple(net["gn_hidden"]), tuple(net["mlp_hidden"])
    )
    loss = SACLoss(
        actor.to(device),
        qvalue.to(device),
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=sac["alpha_init"],
        target_entropy="auto",
        delay_qvalue=True,
    )
    loss.make_value_estimator(gamma=sac["gamma"])
    target = SoftUpdate(loss, tau=sac["tau"])
    optimizer = torch.optim.Adam(
        [
            {"params": list(loss.actor_network_params.flatten_keys().values())},
            {"params": list(loss.qvalue_network_params.flatten_keys().values())},
            {"params": [loss.log_alpha]},
        ],
        lr=sac["lr"],
    )
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(sac["buffer_size"], device=device), batch_size=sac["batch_size"]
    )
    return env, eval_env, actor, loss, target, optimizer, buffer


def update(loss: SACLoss, target: SoftUpdate, optimizer, batch: TensorDictBase) -> TensorDictBase:
    """One SAC gradient step on a sampled batch; raises :class:`DivergedError` on a non-finite loss."""
    out = loss(batch)
    total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
    if not torch.isfinite(total):
        raise DivergedError(
            f"non-finite SAC loss: {out.select('loss_actor', 'loss_qvalue', 'loss_alpha').to_dict()}"
        )
    optimizer.zero_grad(set_to_none=True)
    total.backward()
    optimizer.step()
    target.step()
    return out.detach()


@torch.no_grad()
def evaluate(env, actor, episodes: int) -> tuple[dict, TensorDictBase]:
    """Mean return, length and final-step success of ``episodes`` deterministic episodes, and
    the visited states (for explaining the policy during training)."""
    states = rollout_states(env, actor, episodes)
    done = states["next", "done"].squeeze(-1)
    returns = states["next", "episode_reward"][done].squeeze(-1)
    out = {"return": returns.mean().item(), "length": states.shape[0] / episodes}
    if ("next", "is_success") in states.keys(True):
        out["success"] = states["next", "is_success"][done].float().mean().item()
    return out, states


def read_result(run_dir: Path) -> dict | None:
    try:
        return json.loads((Path(run_dir) / RESULT).read_text())
    except (OSError, ValueError):
        return None


def _write_result(run_dir: Path, result: dict) -> None:
    tmp = run_dir / (RESULT + ".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, run_dir / RESULT)


def _open_log(run_dir: Path, metadata: dict, resume_frames: int | None) -> McapWriter:
    """A fresh log, or — when resuming — the old log's messages up to the checkpoint, then new ones."""
    path, prev = run_dir / LOG, run_dir / ("prev-" + LOG)
    if resume_frames is None or not (path.exists() or prev.exists()):
        return McapWriter(path, metadata)
    if not prev.exists():  # (if it exists, an earlier resume was killed while copying: use it)
        os.replace(path, prev)
    old = read_log(prev)
    kept = [m for m in old.messages if m[2].get("frame", 0) <= resume_frames]
    old.metadata.update(metadata)
    writer = write_log(path, old, kept)
    writer.log(
        "/resume",
        {
            "frame": resume_frames,
            "previous_log": old.error or "complete",
            "dropped": len(old.messages) - len(kept),
        },
    )
    writer.flush()
    prev.unlink()
    return writer


def train(cfg, run_dir) -> dict:
    """Train one agent in ``run_dir``; resume from its last checkpoint if there is one.

    Writes ``run.mcap`` (topics ``/train``, ``/episode``, ``/eval``, ``/perf``, ``/resume``; the
    resolved config as metadata ``config``), ``result.json`` (status done|diverged|failed, final
    performance = mean eval return of the last ``final_k`` evaluations, the eval curve, config
    hash) and ``checkpoints/``. A run whose ``result.json`` is ``done`` for the same config is not
    trained again.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config = plain_config(cfg)
    chash = config_hash(config)
    previous = read_result(run_dir)
    if previous and previous.get("config_hash") not in (None, chash):
        raise RunDirConflict(
            f"{run_dir} already holds a run with a different config (hash {previous['config_hash']} != {chash}); "
            "refusing to mix them. Use another run directory, e.g. for a sweep over other keys "
            "hydra.sweep.subdir='${hydra.job.override_dirname}'"
        )
    if previous and previous.get("status") == "done":
        return previous
    budget, sac = config["budget"], config["sac"]
    env_kwargs(config)  # a bad name is a clear error before anything is written
    progress = {"frames": 0, "episodes": 0, "updates": 0, "evals": []}
    result = {"status": "running", "config_hash": chash, "config": config}
    graph_only = [k for k in ("observation",) if config["net"]["kind"] == "gn"]
    collector = writer = None
    try:
        if config["torch_threads"]:
            torch.set_num_threads(config["torch_threads"])
        device = resolve_device(config["device"])
        torch.manual_seed(config["seed"])
        env, eval_env, actor, loss, target, optimizer, buffer = build(config, device)
        restored = checkpoint.restore(run_dir / CHECKPOINTS, buffer)
        if restored is not None:
            _, state, skipped = restored
            loss.load_state_dict(state["loss"])
            optimizer.load_state_dict(state["optimizer"])
            torch.set_rng_state(state["torch_rng"])
            progress = state["progress"]
        frames = progress["frames"]
        env.set_seed(config["seed"] + frames)
        eval_env.set_seed(config["seed"] + EVAL_SEED_OFFSET + frames)
        metadata = {"config": {"json": json.dumps(config), "yaml": OmegaConf.to_yaml(config), "hash": chash}}
        writer = _open_log(run_dir, metadata, frames if restored is not None else None)
        if restored is not None and skipped:
            writer.log("/resume", {"frame": frames, "skipped_checkpoints": skipped})
        logger = MCAPLogger(writer)
        remaining = budget["total_frames"] - frames
        if remaining > 0:
            collector = Collector(
                env,
                actor,
                frames_per_batch=budget["frames_per_batch"],
                total_frames=remaining,
                init_random_frames=max(0, budget["init_random_frames"] - frames),
                device=device,
                auto_register_policy_transforms=False,  # the policies are feed-forward
            )
            bar = tqdm(
                total=budget["total_frames"], initial=frames, disable=not config["progress"], unit="frame"
            )
            tick, tick_frames = time.perf_counter(), frames
            for batch in collector:
                batch = batch.reshape(-1)
                buffer.extend(batch.exclude(*graph_only, *[("next", k) for k in graph_only]))
                before, frames = frames, frames + batch.numel()
                done = batch["next", "done"].squeeze(-1)
                for ret, length in zip(
                    batch["next", "episode_reward"][done], batch["next", "step_count"][done]
                ):
                    progress["episodes"] += 1
                    logger.log_metrics({"episode/return": ret.item(), "episode/length": int(length)}, frames)
                if frames > budget["init_random_frames"]:
                    for _ in range(max(1, round(batch.numel() * sac["utd"]))):
                        out = update(loss, target, optimizer, buffer.sample().to(device))
                        progress["updates"] += 1
                    logger.log_metrics(_train_metrics(out, progress["updates"]), frames)
                if budget["eval_every"] > 0 and (
                    _crossed(before, frames, budget["eval_every"]) or frames >= budget["total_frames"]
                ):
                    metrics, states = evaluate(eval_env, actor, budget["eval_episodes"])
                    ev = {"frame": frames, **metrics}
                    progress["evals"].append(ev)
                    logger.log_metrics({f"eval/{k}": v for k, v in ev.items() if k != "frame"}, frames)
                    if config["explain_during_training"]:
                        graph = env.entity_graph
                        r = average(LRP(actor, graph, track_absorbed=False)(states).entities)
                        message = relevance_message(
                            r, frames, graph.action_names, graph.entities, source="training"
                        )
                        writer.log(RELEVANCE_TOPIC, message)
                    bar.set_postfix(eval_return=f"{ev['return']:.2f}")
                now = time.perf_counter()
                logger.log_metrics(
                    {"perf/frames_per_s": (frames - tick_frames) / max(now - tick, 1e-9)}, frames
                )
                tick, tick_frames = now, frames
                bar.update(frames - before)
                progress["frames"] = frames
                if _crossed(before, frames, budget["checkpoint_every"]) or frames >= budget["total_frames"]:
                    writer.flush()  # everything logged so far survives with the checkpoint
                    state = {
                        "loss": loss.state_dict(),
                        "optimizer": optimizer.state_dict(),
                        "torch_rng": torch.get_rng_state(),
                        "progress": progress,
                    }
                    checkpoint.save(run_dir / CHECKPOINTS, frames, state, buffer)
            bar.close()
        result.update(status="done", **_summary(progress, budget["final_k"]))
    except DivergedError as e:
        result.update(status="diverged", error=str(e), **_summary(progress, budget["final_k"]))
    except BaseException as e:
        result.update(
            status="failed", error=f"{type(e).__name__}: {e}", **_summary(progress, budget["final_k"])
        )
        raise
    finally:
        if collector is not None:
            collector.shutdown()
        if writer is not None:
            writer.close()
        _write_result(run_dir, result)
    return result


def _train_metrics(out: TensorDictBase, updates: int) -> dict:
    """The ``/train`` message: the last update's losses, temperature and policy entropy."""
    keys = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
    return {**{f"train/{k}": out[k].item() for k in keys}, "train/updates": updates}


def _crossed(before: int, after: int, every: int) -> bool:
    return every > 0 and after // every > before // every


def _summary(progress: dict, final_k: int) -> dict:
    evals = progress["evals"]
    last = evals[-final_k:] if evals else []
    out = {
        "frames": progress["frames"],
        "episodes": progress["episodes"],
        "updates": progress["updates"],
        "final_performance": sum(e["return"] for e in last) / len(last) if last else math.nan,
        "eval_curve": evals,
    }
    if last and "success" in last[0]:
        out["final_success"] = sum(e["success"] for e in last) / len(last)
    return out

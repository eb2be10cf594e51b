"""Phase one of the paper: Soft Actor-Critic with GN (or MLP) function approximators.

TorchRL ``SACLoss`` (Haarnoja et al. 2018b, automatic temperature), twin Q, no value net::

    J_Q(θ_i) = E[(Q_θi(s, a) − y)²],   y = r + γ (1 − d) (min_j Q_θ̄j(s', a') − α log π(a'|s')),  a' ~ π(·|s')
    J_π(ψ)   = E[α log π(ã|s) − min_i Q_θi(s, ã)],                                            ã ~ π(·|s)
    J(α)     = −E[log α · (log π(ã|s) + H̄)],  H̄ = −|A|
    θ̄_i ← τ θ_i + (1 − τ) θ̄_i                                                          (SoftUpdate)

The loop (:func:`train`) reads: collect ``frames_per_batch`` frames (uniformly random for the
first ``init_random_frames``) → store them → ``utd`` updates per frame (:func:`update`: one Adam
step on the three losses) → every ``eval_every`` frames evaluate ``eval_episodes`` episodes of the
deterministic policy ``a = tanh(μ(s))`` (:func:`evaluate`; ``on_eval`` callbacks see the visited
states) → every ``checkpoint_every`` frames checkpoint. The files of a run are
:mod:`lrprl.run`'s contract; :mod:`lrprl.ensemble` trains K such runs in one process.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase
from torchrl.objectives import SACLoss, SoftUpdate
from tqdm import tqdm

from lrprl import checkpoint, run
from lrprl.config import check_train
from lrprl.envs import entity_graph, env_kwargs, make_env, snapshot
from lrprl.lrp.algorithm import rollout_states
from lrprl.mcap_log import MCAPLogger, McapWriter, rewrite_log
from lrprl.nets import build_actor_critic

EVAL_SEED_OFFSET = 1_000_003
OnEval = Callable[[int, TensorDictBase, "Agent", McapWriter], None]  # (frames, states, agent, log)


class DivergedError(FloatingPointError):
    pass


def resolve_device(name: str) -> torch.device:
    """``auto`` (CUDA where present), ``cpu``, ``cuda`` or ``cuda:N``; ``ValueError`` for a device
    this machine does not have."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ValueError(f"unknown device {name!r}; valid: auto, cpu, cuda, cuda:N") from None
    if device.type == "cuda" and (device.index or 0) >= torch.cuda.device_count():
        raise ValueError(f"device {name!r} is not available here ({torch.cuda.device_count()} CUDA devices)")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"unsupported device {name!r}; valid: auto, cpu, cuda, cuda:N")
    return device


@dataclass
class Agent:
    """Everything one SAC run trains with."""

    env: EnvBase
    eval_env: EnvBase
    actor: torch.nn.Module
    loss: SACLoss
    target: SoftUpdate
    optimizer: torch.optim.Optimizer
    buffer: TensorDictReplayBuffer


def build(config: dict, device: torch.device) -> Agent:
    """The envs, actor, critic, loss, target updater, optimiser and replay buffer of a run."""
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
    return Agent(env, eval_env, actor, loss, SoftUpdate(loss, tau=sac["tau"]), optimizer, buffer)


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


@dataclass
class Progress:
    """The counters a checkpoint carries."""

    frames: int = 0
    episodes: int = 0
    updates: int = 0
    evals: list[dict] = field(default_factory=list)

    def summary(self, final_k: int) -> dict:
        """``result.json``'s numbers: final performance = mean eval return of the last ``final_k``."""
        last = self.evals[-final_k:]
        out = {
            "frames": self.frames,
            "episodes": self.episodes,
            "updates": self.updates,
            "final_performance": sum(e["return"] for e in last) / len(last) if last else math.nan,
            "eval_curve": self.evals,
        }
        if last and "success" in last[0]:
            out["final_success"] = sum(e["success"] for e in last) / len(last)
        return out


def train(cfg, run_dir, on_eval: list[OnEval] = ()) -> dict:
    """Train one agent in ``run_dir``; resume from its last checkpoint if there is one.

    Writes ``run.mcap`` (topics ``/train``, ``/episode``, ``/eval``, ``/perf``, ``/resume``; the
    resolved config as metadata ``config``), ``result.json`` and ``checkpoints/`` (see
    :mod:`lrprl.run`). A run whose ``result.json`` is ``done`` for the same config is not trained
    again; ``on_eval`` callbacks run after every evaluation.
    """
    run_dir = Path(run_dir)
    config = run.plain_config(cfg)
    check_train(config)  # bad input is a clear error before anything is written
    env_kwargs(config)
    device = resolve_device(config["device"])
    source = run.source_run(config) if config.get("init_from") else None
    run_dir.mkdir(parents=True, exist_ok=True)
    with run.lock(run_dir):  # one trainer per run directory
        chash = run.config_hash(config)
        previous = run.check(run_dir, chash)
        if previous and previous.get("status") == "done":
            return previous
        return _train(config, chash, run_dir, device, list(on_eval), source)


def _train(config: dict, chash: str, run_dir: Path, device, on_eval, source) -> dict:
    result = new_result(config, chash, source)
    progress, writer = Progress(), None
    final_k = config["budget"]["final_k"]
    try:
        if config["torch_threads"]:
            torch.set_num_threads(config["torch_threads"])
        agent, progress, state, writer = start(config, chash, run_dir, device, source, result)
        _loop(agent, config, chash, progress, state, writer, run_dir, on_eval, device)
        result.update(status="done", **progress.summary(final_k))
    except DivergedError as e:
        result.update(status="diverged", error=str(e), **progress.summary(final_k))
    except BaseException as e:
        result.update(status="failed", error=f"{type(e).__name__}: {e}", **progress.summary(final_k))
        raise
    finally:
        if writer is not None:
            writer.close()
        _write_result(run_dir, result)
    return result


def new_result(config: dict, chash: str, source) -> dict:
    """A run's ``result.json`` while it trains (:mod:`lrprl.run`)."""
    graph = entity_graph(config["env"]["name"], config["env"]["include_rootx"])
    result = {"status": "running", "config_hash": chash, "config": config}
    result.update(entities=list(graph.entities), actions=list(graph.action_names))
    if source is not None:
        result["init_from"] = _provenance(*source)
    return result


def start(config: dict, chash: str, run_dir: Path, device, source, result: dict):
    """Seed, build, restore the last checkpoint (or start from ``source``) and open the log:
    ``(agent, progress, checkpoint state or None, log writer)``, ready for the loop."""
    torch.manual_seed(config["seed"])
    agent = build(config, device)
    progress, state, skipped = _restore(agent, run_dir)
    if state is None and source is not None:
        _start_from(agent, source[0], config["init_buffer"])
    writer = _open_log(run_dir, config, chash, progress.frames, skipped, result.get("init_from"))
    return agent, progress, state, writer


def _write_result(run_dir: Path, result: dict) -> None:
    try:
        run.write_result(run_dir, result)
    except OSError as e:  # a full disk must not hide why the run ended
        (run_dir / (run.RESULT + ".tmp")).unlink(missing_ok=True)
        print(
            f"lrprl: could not write {run_dir / run.RESULT} ({e}); status was {result['status']}",
            file=sys.stderr,
        )


def _restore(agent: Agent, run_dir: Path) -> tuple[Progress, dict | None, list[str] | None]:
    """Load the newest readable checkpoint into ``agent``: ``(progress, its state, skipped
    checkpoints)``; ``(Progress(), None, None)`` for a fresh run."""
    restored = checkpoint.restore(run_dir / run.CHECKPOINTS, agent.buffer)
    if restored is None:
        return Progress(), None, None
    _, state, skipped = restored
    agent.loss.load_state_dict(state["loss"])
    agent.optimizer.load_state_dict(state["optimizer"])
    return Progress(**state["progress"]), state, skipped


def _provenance(source: Path, result: dict) -> dict:
    """What an adapting run records of the run it starts from."""
    last = (result.get("eval_curve") or [{}])[-1]
    out = {
        "run_dir": str(source),
        "config_hash": result["config_hash"],
        "frames": result.get("frames"),
        "final_performance": result.get("final_performance"),
        "final_success": result.get("final_success"),
    }
    if "entity_importance" in last:  # the healthy policy's importance at its last evaluation
        out.update(entity_importance=last["entity_importance"], joint_importance=last["joint_importance"])
    return out


def _start_from(agent: Agent, source: Path, buffer: str) -> None:
    """Load a trained run's actor, critics (and their targets) and temperature; its replay
    buffer too with ``buffer="keep"``. The optimiser starts fresh."""
    folder = checkpoint.latest(source / run.CHECKPOINTS)
    if folder is None:
        raise ValueError(f"init_from={source}: no checkpoint")
    if buffer == "keep":
        checkpoint.load(folder, agent.buffer)
    agent.loss.load_state_dict(checkpoint.load_state(folder)["loss"])


def _checkpoint(agent: Agent, collector, progress: Progress, writer, run_dir: Path, chash: str) -> None:
    """Everything a resumed run needs to continue exactly as this one will (checkpoint.py)."""
    writer.flush()  # everything logged so far survives with the checkpoint
    state = {
        "loss": agent.loss.state_dict(),
        "optimizer": agent.optimizer.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "progress": vars(progress),
        "config_hash": chash,
        "env": snapshot.snapshot(agent.env),
        "carrier": collector._carrier.to_dict(),  # the step in progress: observation, counters, done
    }
    checkpoint.save(run_dir / run.CHECKPOINTS, progress.frames, state, agent.buffer, chash)


def _resume_collector(agent: Agent, collector, state: dict) -> None:
    """Put the env, the collector's carried step and the RNG back where the checkpoint left them
    (building the collector reset the env and ran the policy once)."""
    if "env" in state:  # (older checkpoints: the env restarts with a fresh episode)
        snapshot.restore(agent.env, state["env"])
        collector._carrier.update(TensorDict(state["carrier"], batch_size=collector._carrier.batch_size))
    torch.set_rng_state(state["torch_rng"])


def _open_log(run_dir: Path, config: dict, chash: str, frames: int, resumed, init_from=None) -> McapWriter:
    """A fresh log, or — when resuming — the old log's messages up to the checkpoint, then new ones."""
    metadata = {"config": {"json": json.dumps(config), "yaml": OmegaConf.to_yaml(config), "hash": chash}}
    if init_from:
        metadata["init_from"] = {"json": json.dumps(init_from), "run_dir": init_from["run_dir"]}
    path = run_dir / run.LOG
    if resumed is None or not (path.exists() or path.with_name("prev-" + run.LOG).exists()):
        return McapWriter(path, metadata)
    writer, old = rewrite_log(path, keep=lambda _, m: m.get("frame", 0) <= frames, metadata=metadata)
    kept = sum(1 for m in old.messages if m[2].get("frame", 0) <= frames)
    writer.log(
        "/resume",
        {"frame": frames, "previous_log": old.error or "complete", "dropped": len(old.messages) - kept},
    )
    if resumed:
        writer.log("/resume", {"frame": frames, "skipped_checkpoints": resumed})
    writer.flush()
    return writer


def _loop(agent, config, chash, progress: Progress, state, writer, run_dir, on_eval, device) -> None:
    """Collect → store → update → evaluate → checkpoint until ``total_frames``."""
    if config["budget"]["total_frames"] <= progress.frames:
        return
    collector = _collector(agent, config, progress, state, device)
    logger = MCAPLogger(writer)
    _evaluate_the_fault(agent, config, progress, logger, writer, on_eval)
    bar = tqdm(
        total=config["budget"]["total_frames"],
        initial=progress.frames,
        disable=not config["progress"],
        unit="frame",
    )
    clock = [time.perf_counter(), progress.frames]
    try:
        for batch in collector:
            before = progress.frames
            _store(agent, batch.reshape(-1), progress, logger, graph_only=config["net"]["kind"] == "gn")
            if progress.frames > config["budget"]["init_random_frames"]:
                n = round(batch.numel() * config["sac"]["utd"])
                _updates(agent, n, progress, logger, device, config["sac"]["precision"])
            _end_of_batch(
                agent, collector, config, chash, before, progress, logger, writer, run_dir, on_eval, clock
            )
            bar.update(progress.frames - before)
            if progress.evals:
                bar.set_postfix(eval_return=f"{progress.evals[-1]['return']:.2f}")
    finally:
        bar.close()
        collector.shutdown()


def _collector(agent: Agent, config: dict, progress: Progress, state, device) -> Collector:
    """The training env's collector from ``progress.frames`` on (random actions for the first
    ``init_random_frames``), put back where a checkpoint's ``state`` left it."""
    budget, frames = config["budget"], progress.frames
    agent.env.set_seed(config["seed"] + frames)
    collector = Collector(
        agent.env,
        agent.actor,
        frames_per_batch=budget["frames_per_batch"],
        total_frames=budget["total_frames"] - frames,
        init_random_frames=max(0, budget["init_random_frames"] - frames),
        device=device,
        auto_register_policy_transforms=False,  # the policies are feed-forward
    )
    if state is not None:
        _resume_collector(agent, collector, state)
    return collector


def _evaluate_the_fault(agent, config, progress, logger, writer, on_eval) -> None:
    """An adapting run's frame-0 evaluation: the trained policy, unchanged, on the broken robot."""
    if progress.frames == 0 and config.get("init_from") and config["budget"]["eval_every"] > 0:
        _evaluate(agent, config, progress, logger, writer, on_eval)


def _end_of_batch(agent, collector, config, chash, before, progress, logger, writer, run_dir, on_eval, clock):
    """After a batch (``before`` → ``progress.frames``): evaluate and checkpoint where their
    schedules were crossed (and at the end), log frames/s since the last call (``clock``)."""
    budget, end = config["budget"], progress.frames >= config["budget"]["total_frames"]
    if budget["eval_every"] > 0 and (_crossed(before, progress.frames, budget["eval_every"]) or end):
        _evaluate(agent, config, progress, logger, writer, on_eval)
    now = time.perf_counter()
    rate = (progress.frames - clock[1]) / max(now - clock[0], 1e-9)
    logger.log_metrics({"perf/frames_per_s": rate}, progress.frames)
    clock[:] = [now, progress.frames]
    if _crossed(before, progress.frames, budget["checkpoint_every"]) or end:
        _checkpoint(agent, collector, progress, writer, run_dir, chash)


def _store(agent: Agent, batch: TensorDictBase, progress: Progress, logger, graph_only: bool) -> None:
    """Add a collected batch to the replay buffer (a GN run stores only the graph) and log the
    episodes it finished."""
    drop = ["observation", ("next", "observation")] if graph_only else []
    agent.buffer.extend(batch.exclude(*drop))
    progress.frames += batch.numel()
    done = batch["next", "done"].squeeze(-1)
    for ret, length in zip(batch["next", "episode_reward"][done], batch["next", "step_count"][done]):
        progress.episodes += 1
        logger.log_metrics({"episode/return": ret.item(), "episode/length": int(length)}, progress.frames)


TRAIN_METRICS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")


def _updates(agent: Agent, n: int, progress: Progress, logger, device, precision: str) -> None:
    with autocast(device, precision):
        for _ in range(max(1, n)):
            out = update(agent.loss, agent.target, agent.optimizer, agent.buffer.sample().to(device))
            progress.updates += 1
    log_updates(logger, {k: out[k].item() for k in TRAIN_METRICS}, progress)


def log_updates(logger, metrics: dict, progress: Progress) -> None:
    logger.log_metrics(
        {**{f"train/{k}": v for k, v in metrics.items()}, "train/updates": progress.updates}, progress.frames
    )


def autocast(device: torch.device, precision: str):
    """``precision="bf16"``: the networks' matmuls in bfloat16 (torch autocast; weights, optimiser
    state and the loss arithmetic stay float32); ``"fp32"``: nothing changes."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


def _evaluate(agent: Agent, config: dict, progress: Progress, logger, writer, on_eval) -> dict:
    # seeded by the frame count, so a resumed run evaluates on the same episodes
    agent.eval_env.set_seed(config["seed"] + EVAL_SEED_OFFSET + progress.frames)
    metrics, states = evaluate(agent.eval_env, agent.actor, config["budget"]["eval_episodes"])
    ev = {"frame": progress.frames, **metrics}
    progress.evals.append(ev)
    logger.log_metrics({f"eval/{k}": v for k, v in metrics.items()}, progress.frames)
    for callback in on_eval:
        ev.update(callback(progress.frames, states, agent, writer) or {})  # e.g. the importances
    return ev


def _crossed(before: int, after: int, every: int) -> bool:
    return every > 0 and after // every > before // every

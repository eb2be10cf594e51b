"""One run of an ensemble (a lone run is an ensemble of one): its envs, lone policy, replay
buffer, counters, log and result, its own random stream, and its lifecycle — start fresh,
resume from its newest readable checkpoint or adapt a trained run (``init_from``), evaluate,
checkpoint, finish. What it trains with, the stacked SAC state, lives in the loop."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase

from lrprl.envs import EnvOptions, make_env
from lrprl.nets import build_actor_critic
from lrprl.nets.builders import build_qvalue, net_options
from lrprl.runs import checkpoint, run
from lrprl.runs.mcap_log import McapWriter
from lrprl.runs.mcap_logger import MCAPLogger
from lrprl.sac.member_state import critic_state
from lrprl.sac.record import Progress, new_result, open_log, write_result

EVAL_SEED_OFFSET = 1_000_003
FORMAT = 2  # checkpoints of lrprl 0.2: the member's slice of the stacked state ("sac", "optimizer")


@dataclass
class Member:
    """A run being trained (module docstring). ``saved``: the checkpoint state it resumes from,
    or for an adapting run ``{"sac": …}`` of its source; None for a fresh start."""

    config: dict
    chash: str
    run_dir: Path
    result: dict
    env: EnvBase
    eval_env: EnvBase
    actor: torch.nn.Module
    qvalues: tuple
    buffer: TensorDictReplayBuffer
    progress: Progress
    saved: dict | None
    writer: McapWriter | None
    on_eval: list
    logger: MCAPLogger | None = None
    generator: torch.Generator = field(default_factory=lambda: _generator(torch.get_rng_state()))
    cuda_rng: tuple | None = None  # (device, state) where the networks are on a GPU

    @property
    def policy_net(self) -> torch.nn.Module:
        """The ``nn.Module`` inside the TorchRL actor: observation tensors → ``(μ, σ)``."""
        return self.actor.module[0].module

    @property
    def rng(self) -> torch.Tensor:
        """The state of the member's own CPU generator (what its checkpoint keeps)."""
        return self.generator.get_state()

    @rng.setter
    def rng(self, state: torch.Tensor) -> None:
        self.generator.set_state(state)

    @contextmanager
    def stream(self):
        """Code that draws from torch's global generators (a spec's ``rand``) draws from this
        member's own (and its GPU generator's) inside this block. Draws that take a generator
        take :attr:`generator` itself: the same stream."""
        torch.set_rng_state(self.generator.get_state())
        if self.cuda_rng is not None:
            torch.cuda.set_rng_state(self.cuda_rng[1], self.cuda_rng[0])
        try:
            yield
        finally:
            self.generator.set_state(torch.get_rng_state())
            if self.cuda_rng is not None:
                self.cuda_rng = (self.cuda_rng[0], torch.cuda.get_rng_state(self.cuda_rng[0]))

    def store(self, batch: TensorDictBase, keys: list) -> None:
        """Add a collected batch (the loss's keys only) to the buffer; log the episodes it ended."""
        self.buffer.extend(batch.select(*keys))
        self.progress.frames += batch.numel()
        done = batch["next", "done"].squeeze(-1)
        for ret, length in zip(batch["next", "episode_reward"][done], batch["next", "step_count"][done]):
            self.progress.episodes += 1
            self.logger.log_metrics(
                {"episode/return": ret.item(), "episode/length": int(length)}, self.progress.frames
            )

    def seed_evaluation(self) -> None:
        """Seed the eval env by the frame count: a resumed run evaluates the same episodes."""
        self.eval_env.set_seed(self.config["seed"] + EVAL_SEED_OFFSET + self.progress.frames)

    @torch.no_grad()
    def record_evaluation(self, states: TensorDictBase) -> dict:
        """Log and keep the evaluation whose visited states are ``states`` (``eval_episodes``
        episodes of the deterministic policy ``tanh(μ(s))`` from :meth:`seed_evaluation`,
        concatenated); ``on_eval`` callbacks get ``(frames, states, actor, entity graph, log)``
        and what they return joins the entry."""
        frames, episodes = self.progress.frames, self.config["budget"]["eval_episodes"]
        done = states["next", "done"].squeeze(-1)
        metrics = {
            "return": states["next", "episode_reward"][done].mean().item(),
            "length": states.shape[0] / episodes,
        }
        if ("next", "is_success") in states.keys(True):
            metrics["success"] = states["next", "is_success"][done].float().mean().item()
        self.logger.log_metrics({f"eval/{k}": v for k, v in metrics.items()}, frames)
        entry = {"frame": frames, **metrics}
        self.progress.evals.append(entry)
        for callback in self.on_eval:
            entry.update(callback(frames, states, self.actor, self.env.entity_graph, self.writer) or {})
        return entry

    def save(self, state: dict) -> None:
        """Checkpoint: ``state`` (the member's slice of the stacked state, its env and carried
        step) with its actor, generator and counters (:mod:`lrprl.runs.checkpoint`)."""
        self.writer.flush()  # everything logged so far survives with the checkpoint
        state = state | {
            "format": FORMAT,
            "actor": self.actor.state_dict(),
            "torch_rng": self.rng,
            "progress": vars(self.progress),
            "config_hash": self.chash,
        }
        checkpoint.save(self.run_dir / run.CHECKPOINTS, self.progress.frames, state, self.buffer, self.chash)

    def save_policy(self, sac: dict) -> None:
        """``actor.pt``: the final policy's weights alone (``lrprl.explain.relevance.load_policy`` reads it
        where there are no checkpoints, e.g. a committed study), and ``critic.pt``: the twin
        critics' (``lrprl.explain.relevance.load_critics``), from the member's ``sac`` slice of the stack."""
        for name, state in ((run.POLICY, self.actor.state_dict()), (run.CRITIC, critic_state(sac))):
            tmp = self.run_dir / (name + ".tmp")
            torch.save(state, tmp)
            os.replace(tmp, self.run_dir / name)

    def finish_restored(self) -> None:
        """A run restored at its last frame — killed after its final checkpoint, before it was
        recorded done: what that end writes (``actor.pt`` from the checkpoint, the checkpoints
        pruned), then ``done``."""
        if not all((self.run_dir / name).is_file() for name in (run.POLICY, run.CRITIC)):
            self.actor.load_state_dict(self.saved["actor"])
            self.save_policy(self.saved["sac"])
        checkpoint.prune(self.run_dir / run.CHECKPOINTS)
        self.finish("done")

    def finish(self, status: str, error: str | None = None) -> None:
        """Close the log and write ``result.json`` with ``status``."""
        self.result.update(status=status, **self.progress.summary(self.config["budget"]["final_k"]))
        if error:
            self.result["error"] = error
        if self.writer is not None:
            try:
                self.writer.close()
            except OSError as e:  # a full disk: the log keeps what it flushed (lrprl-inspect --recover)
                print(
                    f"lrprl: could not finish {self.run_dir / run.LOG} ({e}); status {status}",
                    file=sys.stderr,
                )
            self.writer = None
        write_result(self.run_dir, self.result)


def _generator(state: torch.Tensor) -> torch.Generator:
    generator = torch.Generator()
    generator.set_state(state)
    return generator


def open_member(config: dict, chash: str, run_dir: Path, source, device, on_eval: list) -> Member:
    """Build a run as the seed decides (same seed → same networks, same envs), restore its
    newest readable checkpoint or start from ``source``, open its log. One that cannot start is
    recorded ``failed`` in its ``result.json``, with the reason, and the error raised."""
    result = new_result(config, chash, source)
    try:
        env, eval_env, actor, q1, q2, buffer = _build(config, device)
        progress, saved, skipped = _restore(run_dir, buffer)
        if saved is None and source is not None:
            saved = _adapt_from(source[0], buffer, config["init_buffer"])
        writer = open_log(run_dir, config, chash, progress.frames, skipped, result.get("init_from"))
    except Exception as e:
        result.update(status="failed", error=f"{type(e).__name__}: {e}", **Progress().summary(1))
        write_result(run_dir, result)
        raise
    if (run_dir / run.RESULT).is_file():  # a stopped run resumed: running again, not its last stop's status
        write_result(run_dir, result | progress.summary(config["budget"]["final_k"]))
    qvalues = (q1.to(device).module, q2.to(device).module)
    member = Member(
        config,
        chash,
        run_dir,
        result,
        env,
        eval_env,
        actor.to(device),
        qvalues,
        buffer,
        progress,
        saved,
        writer,
        on_eval,
        MCAPLogger(writer),
    )
    if device.type == "cuda":
        member.cuda_rng = (device, torch.cuda.get_rng_state(device))
    return member


def _build(config: dict, device):
    """``(env, eval env, actor, Q₁, Q₂, replay buffer)`` of a run, as its seed decides: the
    policy and two independently initialised critics (PyTorch's default initialisation)."""
    torch.manual_seed(config["seed"])
    options = EnvOptions.of_config(config)
    env, eval_env = make_env(options, device=device), make_env(options, device=device)
    net = config["net"]
    shape = (net["kind"], env.entity_graph, env.action_spec)
    actor, q1 = build_actor_critic(*shape, **net_options(net))
    q2 = build_qvalue(*shape, **net_options(net))
    sac = config["sac"]
    storage = LazyTensorStorage(sac["buffer_size"], device=device)
    return env, eval_env, actor, q1, q2, TensorDictReplayBuffer(storage=storage, batch_size=sac["batch_size"])


def _restore(run_dir: Path, buffer) -> tuple[Progress, dict | None, list[str] | None]:
    """``(progress, checkpoint state, skipped newer checkpoints)`` of the newest readable
    checkpoint (its replay buffer loaded); ``(Progress(), None, None)`` for a fresh run."""
    restored = checkpoint.restore(run_dir / run.CHECKPOINTS, buffer)
    if restored is None:
        return Progress(), None, None
    folder, state, skipped = restored
    _check_format(folder, state)
    return Progress(**state["progress"]), state, skipped


def _adapt_from(source: Path, buffer, init_buffer: str) -> dict:
    """A trained run's networks and temperature (``{"sac": …}``), its replay buffer too with
    ``init_buffer="keep"``; the optimiser starts fresh."""
    folder = checkpoint.latest(source / run.CHECKPOINTS)
    if folder is None:
        raise ValueError(f"init_from={source}: no checkpoint")
    if init_buffer == "keep":
        checkpoint.load(folder, buffer)
    state = checkpoint.load_state(folder)
    _check_format(folder, state)
    return {"sac": state["sac"]}


def _check_format(folder: Path, state: dict) -> None:
    if state.get("format") != FORMAT:
        raise checkpoint.CheckpointError(
            f"checkpoint {folder} was written by lrprl 0.1 (another layout); retrain the run, or use lrprl 0.1 to read it"
        )

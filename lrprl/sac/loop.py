"""The training loop: K SAC runs in lockstep, their steps batched (a lone run is K = 1)::

    every batch of ``frames_per_batch`` frames per member:
        collect   one batched env step per frame for all members (random actions until
                  ``init_random_frames``), each member's rows into its own replay buffer
        update    past ``init_random_frames``, ``utd`` × frames times: each member samples its
                  batch and draws ε', ε from its own generator; one :class:`StackedSACLoss`
                  step (Adam) and TorchRL's ``SoftUpdate`` of the target critics
        evaluate  every ``eval_every`` frames and at the end: every member's deterministic
                  episodes in one batched env (:class:`BatchedEvaluation`)
        checkpoint every ``checkpoint_every`` frames and at the end (:meth:`Member.save`),
                  and at once when the scheduler warns of a preemption (:mod:`lrprl.runs.preemption`)

A member whose loss is not finite is recorded ``diverged`` and leaves the stack; the others go
on as they would have. Done runs are not retrained; members resumed at different frames train
in groups of equal frame count, each a :class:`Trainer`.
"""

from __future__ import annotations

import time
from contextlib import ExitStack
from itertools import groupby
from pathlib import Path

import torch
from tqdm import tqdm

from lrprl.nets.builders import obs_keys as obs_keys_of
from lrprl.runs import run
from lrprl.runs.checks import check_runs, check_train, resolve_device
from lrprl.runs.config import member_config, member_configs
from lrprl.runs.preemption import Deferred
from lrprl.sac.collection import BatchedCollection
from lrprl.sac.evaluation import BatchedEvaluation
from lrprl.sac.loss import LOSSES, METRICS
from lrprl.sac.member import Member, open_member
from lrprl.sac.member_state import export_policy, member_state
from lrprl.sac.stack import Stack


class DivergedError(FloatingPointError):
    pass


class Preempted(Exception):
    """A scheduler's signal arrived (:mod:`lrprl.runs.preemption`); every member is checkpointed and
    recorded with the signal's status."""


def train_job(cfg, job_dir, on_eval_of=lambda config: []) -> dict:
    """What ``lrprl-train`` runs for one Hydra job: every run the job's config names
    (:func:`lrprl.runs.config.member_configs`: ``ensemble.size`` seeds × ``ensemble.settings``) in its
    directory (:func:`lrprl.runs.run.member_dirs`): ``{run directory: result}``."""
    config = run.plain_config(cfg)
    configs = member_configs(config)  # the runs' configs, derived once
    dirs = run.member_dirs(Path(job_dir), config, configs)
    results = _train(config, dict(zip(dirs, configs)), dirs, on_eval_of)
    return {dirs[key]: result for key, result in results.items()}


def train(cfg, run_dirs: dict, on_eval_of=lambda config: []) -> dict:
    """Train the runs of ``run_dirs`` (``{seed: dir}`` or ``{(setting, seed): dir}``) together.

    A ``done`` run with the same config is returned untouched, a killed one resumes from its
    checkpoint; a run directory held by another trainer or holding another config is refused
    before anything is written. ``on_eval_of(config)`` gives a run's evaluation callbacks.
    """
    base = run.plain_config(cfg)
    return _train(base, {key: member_config(base, key) for key in run_dirs}, run_dirs, on_eval_of)


def _train(base: dict, configs: dict, run_dirs: dict, on_eval_of) -> dict:
    """:func:`train` of the runs' ``configs`` (``{key: config}``, the keys of ``run_dirs``)."""
    check_train(base)
    check_runs(list(configs.values()))  # every member's names, before anything is written
    device = resolve_device(base["device"])
    if base["torch_threads"]:
        torch.set_num_threads(base["torch_threads"])
    sources = {key: run.source_run(c) if c.get("init_from") else None for key, c in configs.items()}
    for key, config in configs.items():  # every member's directory, read only: a conflict stops all
        run.check(Path(run_dirs[key]), run.config_hash(config))
    keys = obs_keys_of(base["net"]["kind"])
    with Deferred() as preemption, ExitStack() as held:
        results, todo = run.claim(run_dirs, configs, held)
        members, errors = [], []
        for key, config, chash, run_dir in todo:  # one that cannot start fails alone
            try:
                m = open_member(config, chash, run_dir, sources[key], device, on_eval_of(config))
                members.append((key, m))
            except Exception as e:
                errors.append(e)
                results[key] = run.read_result(run_dir)
        by_frames = sorted((m for _, m in members), key=lambda m: m.progress.frames)
        try:
            for _, group in groupby(by_frames, key=lambda m: m.progress.frames):
                train_together(list(group), keys, device, preemption)
        except Preempted as e:
            for m in by_frames:  # the groups not reached: at their checkpoints already
                if m.result["status"] == "running":
                    m.finish(preemption.status(), str(e))
        results.update({key: m.result for key, m in members})
    if preemption.caught:  # the locks released: now requeue (submitit) or terminate
        preemption.hand_over()
    if errors:  # the job fails as a lone run would, after its other members have trained
        raise errors[0]
    return {key: results[key] for key in run_dirs}


def train_together(members: list[Member], keys, device, preemption=None) -> None:
    """Members at the same frame count, in lockstep (module docstring); a member the
    exception of another stops is recorded ``failed`` with its reason."""
    budget = members[0].config["budget"]
    for m in members:
        if m.progress.frames >= budget["total_frames"]:
            m.finish_restored()
    active = [m for m in members if m.result["status"] == "running"]
    if not active:
        return
    trainer = None
    try:
        trainer = Trainer(active, keys, device)
        trainer.run(preemption)
    except Preempted:
        raise
    except BaseException as e:
        for m in members:
            if m.result["status"] == "running":
                m.finish("failed", f"{type(e).__name__}: {e}")
        raise
    finally:
        if trainer is not None:
            trainer.collection.shutdown()


class Trainer:
    """The members of one lockstep group and what trains them: the :class:`Stack`, the batched
    collection and evaluation over the members still training, and the clock. One batch::

        collect → (past the random phase) update × round(utd · frames) → evaluate / checkpoint
    """

    def __init__(self, members: list[Member], keys, device):
        self.members, self.device = members, device
        self.config = members[0].config
        self.budget = self.config["budget"]
        self.stack = Stack(members, keys, [m.saved for m in members])
        # where each env stands: a checkpoint's (an adapting run's saved state has networks only)
        resumed = [m.saved if m.saved and "env" in m.saved else None for m in members]
        self.collection = BatchedCollection(members, self.stack.loss, device, resumed)
        self.evaluation = BatchedEvaluation(members, self.stack.loss, device)
        for m in members:
            m.saved = None  # restored into the stack and the envs: not kept beside them
        self.clock = (time.perf_counter(), self.frames)
        self.spent = (time.perf_counter(), time.process_time())

    @property
    def frames(self) -> int:
        """Every member's frame count: they move in lockstep."""
        return self.members[0].progress.frames

    def run(self, preemption=None) -> None:
        """Batches until every member is done or has left; a pending preemption checkpoints the
        members and raises :class:`Preempted`."""
        budget = self.budget
        if self.frames == 0 and self.config.get("init_from") and budget["eval_every"] > 0:
            self.evaluate()  # the trained policy, unchanged, on the broken robot
        with tqdm(
            total=budget["total_frames"],
            initial=self.frames,
            disable=not self.config["progress"],
            unit="frame",
        ) as bar:
            while self.members:
                before = self.collect()
                bar.update(self.frames - before)
                if self.frames > budget["init_random_frames"]:
                    self.update(max(1, round((self.frames - before) * self.config["sac"]["utd"])))
                if not self.members:
                    return
                self.end_of_batch(before)
                if self.members and preemption is not None and preemption.pending():
                    if not _crossed(before, self.frames, budget["checkpoint_every"]):  # (else just written)
                        self.checkpoint()
                    reason = (
                        f"{preemption.describe()} at frame {self.frames}: checkpointed; relaunch to resume"
                    )
                    for m in self.members:
                        m.finish(preemption.status(), reason)
                    raise Preempted(reason)

    def collect(self) -> int:
        """One batch of ``frames_per_batch`` frames per member into its replay buffer (random
        actions until ``init_random_frames``); returns the frame count before it."""
        before = self.frames
        batches = self.collection.collect(random=before < self.budget["init_random_frames"])
        for m, batch in zip(self.members, batches):
            m.store(batch.reshape(-1), self.stack.loss.batch_keys)
        return before

    def update(self, n: int) -> None:
        """``n`` stacked SAC steps. A member whose loss is not finite is finished ``diverged``
        (its last checkpoint kept) and leaves; its mates take the same step in a stack without
        it, as they would have with it."""
        for _ in range(n):
            batch = self.stack.sample(self.members, self.device)
            out = self.stack.loss(batch)
            bad = ~torch.isfinite(sum(out[key] for key in LOSSES))
            if bad.any():
                keep = self._leave(bad, out)
                if not keep:
                    return
                batch = batch[keep]
                out = self.stack.loss(batch)
            self.stack.step(out)
            for m in self.members:
                m.progress.updates += 1
        for k, m in enumerate(self.members):
            metrics = {f"train/{key}": out[key][k].item() for key in METRICS}
            m.logger.log_metrics(metrics | {"train/updates": m.progress.updates}, m.progress.frames)

    def _leave(self, bad: torch.Tensor, out) -> list[int]:
        """Finish the members ``bad`` marks ``diverged``; the rest go on in a stack, a
        collection and an evaluation of their own. Returns the positions of those kept."""
        for k in torch.nonzero(bad).flatten().tolist():
            losses = {key: out[key][k].item() for key in LOSSES}
            self.members[k].finish("diverged", str(DivergedError(f"non-finite SAC loss: {losses}")))
        keep = [k for k in range(len(self.members)) if not bad[k]]
        if keep:
            states = [member_state(self.stack.loss, self.stack.optimizer, k) for k in keep]
            members = [self.members[k] for k in keep]
            self.stack = Stack(members, self.stack.loss.obs_keys, states)
            self.collection = self.collection.without(keep, self.stack.loss, self.device)
            self.evaluation = BatchedEvaluation(members, self.stack.loss, self.device)
            self.members = members
        else:
            self.members = []
        return keep

    def evaluate(self) -> None:
        """``eval_episodes`` deterministic episodes of every member, batched
        (:class:`BatchedEvaluation`), recorded by each member (:meth:`Member.record_evaluation`)."""
        for k, m in enumerate(self.members):
            export_policy(self.stack.loss, k, m.policy_net)  # (the callbacks' actor)
            m.seed_evaluation()
        visited = self.evaluation.run(self.budget["eval_episodes"])
        for m, states in zip(self.members, visited):
            m.record_evaluation(states)

    def charge(self) -> None:
        """Add the wall and CPU seconds since the last charge to the members' counters, shared
        equally (a pack's members train in one process; its CPU time is the process's)."""
        wall, cpu = time.perf_counter(), time.process_time()
        share = len(self.members) or 1
        for m in self.members:
            m.progress.wall_s += (wall - self.spent[0]) / share
            m.progress.cpu_s += (cpu - self.spent[1]) / share
        self.spent = (wall, cpu)

    def checkpoint(self) -> None:
        for k, m in enumerate(self.members):
            export_policy(self.stack.loss, k, m.policy_net)
            m.save(member_state(self.stack.loss, self.stack.optimizer, k) | self.collection.state(k))

    def end_of_batch(self, before: int) -> None:
        """Evaluate and checkpoint where their schedules were crossed (and at the end: the
        policies saved, the members done); log frames/s."""
        budget, frames = self.budget, self.frames
        end = frames >= budget["total_frames"]
        if budget["eval_every"] > 0 and (_crossed(before, frames, budget["eval_every"]) or end):
            self.evaluate()
        now = time.perf_counter()
        rate = (frames - self.clock[1]) / max(now - self.clock[0], 1e-9)
        self.clock = (now, frames)
        for m in self.members:
            m.logger.log_metrics({"perf/frames_per_s": rate}, frames)
        self.charge()
        if _crossed(before, frames, budget["checkpoint_every"]) or end:
            self.checkpoint()
        if end:
            for k, m in enumerate(self.members):
                m.save_policy(member_state(self.stack.loss, self.stack.optimizer, k)["sac"])
                m.finish("done")
            self.members = []


def _crossed(before: int, after: int, every: int) -> bool:
    return every > 0 and after // every > before // every

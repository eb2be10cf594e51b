"""The training loop: K SAC runs in lockstep, their steps batched (a lone run is K = 1)::

    every batch of ``frames_per_batch`` frames per member:
        collect   one batched env step per frame for all members (random actions until
                  ``init_random_frames``), each member's rows into its own replay buffer
        update    past ``init_random_frames``, ``utd`` × frames times: each member samples its
                  batch and draws ε', ε from its own stream; one :class:`StackedSACLoss`
                  step (Adam) and TorchRL's ``SoftUpdate`` of the target critics
        evaluate  every ``eval_every`` frames and at the end (:meth:`Member.evaluate`)
        checkpoint every ``checkpoint_every`` frames and at the end (:meth:`Member.save`),
                  and at once when the scheduler warns of a preemption (:mod:`lrprl.preemption`)

A member whose loss is not finite is recorded ``diverged`` and leaves the stack; the others go
on as they would have. Done runs are not retrained; members resumed at different frames train
in groups of equal frame count.
"""

from __future__ import annotations

import copy
import time
from contextlib import ExitStack
from itertools import groupby
from pathlib import Path

import torch
from torchrl.objectives import SoftUpdate
from tqdm import tqdm

from lrprl import run
from lrprl.config import check_runs, check_train, member_configs, resolve_device
from lrprl.nets.builders import obs_keys as obs_keys_of
from lrprl.preemption import Deferred
from lrprl.sac.collection import BatchedCollection
from lrprl.sac.loss import LOSSES, METRICS, StackedSACLoss
from lrprl.sac.member import Member, open_member
from lrprl.sac.member_state import export_policy, load_member_sac, load_moments, member_state


class DivergedError(FloatingPointError):
    pass


class Preempted(Exception):
    """A scheduler's signal arrived (:mod:`lrprl.preemption`); every member is checkpointed and
    recorded with the signal's status."""


def train_job(cfg, job_dir, on_eval_of=lambda config: []) -> dict:
    """What ``lrprl-train`` runs for one Hydra job: every run the job's config names
    (:func:`lrprl.config.member_configs`: ``ensemble.size`` seeds × ``ensemble.settings``) in its
    directory (:func:`lrprl.run.member_dirs`): ``{run directory: result}``."""
    config = run.plain_config(cfg)
    dirs = run.member_dirs(Path(job_dir), config, member_configs(config))
    results = train(config, dirs, on_eval_of)
    return {dirs[key]: result for key, result in results.items()}


def train(cfg, run_dirs: dict, on_eval_of=lambda config: []) -> dict:
    """Train the runs of ``run_dirs`` (``{seed: dir}`` or ``{(setting, seed): dir}``) together.

    A ``done`` run with the same config is returned untouched, a killed one resumes from its
    checkpoint; a run directory held by another trainer or holding another config is refused
    before anything is written. ``on_eval_of(config)`` gives a run's evaluation callbacks.
    """
    base = run.plain_config(cfg)
    check_train(base)
    device = resolve_device(base["device"])
    if base["torch_threads"]:
        torch.set_num_threads(base["torch_threads"])
    configs = {key: _member_config(base, key) for key in run_dirs}
    check_runs(list(configs.values()))  # every member's names, before anything is written
    sources = {key: run.source_run(c) if c.get("init_from") else None for key, c in configs.items()}
    for key, config in configs.items():  # every member's directory, read only: a conflict stops all
        run.check(Path(run_dirs[key]), run.config_hash(config))
    keys = obs_keys_of(base["net"]["kind"])
    with Deferred() as preemption, ExitStack() as held:
        results, todo = _claim(run_dirs, configs, held)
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
                _train_together(list(group), keys, device, preemption)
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


def _claim(run_dirs: dict, configs: dict, held: ExitStack) -> tuple[dict, list]:
    """Lock every run directory (one trainer each, :func:`lrprl.run.lock`) and sort the runs into
    the done (``{key: result}``) and those to train (``[(key, config, hash, dir)]``)."""
    results, todo = {}, []
    for key, run_dir in run_dirs.items():
        run_dir, chash = Path(run_dir), run.config_hash(configs[key])
        run_dir.mkdir(parents=True, exist_ok=True)
        held.enter_context(run.lock(run_dir))
        previous = run.check(run_dir, chash)  # again, now that it is ours
        if previous and previous.get("status") == "done":
            results[key] = previous
        else:
            todo.append((key, configs[key], chash, run_dir))
    return results, todo


def _member_config(base: dict, key) -> dict:
    """Run ``key``'s config: ``key`` is its seed, or ``(setting, seed)`` for a pack of settings."""
    setting, seed = key if isinstance(key, tuple) else (base.get("setting", ""), key)
    return copy.deepcopy(base) | {"setting": setting, "seed": seed}  # (no nested dict shared by two runs)


class Stack:
    """The members' SAC state stacked: the loss, its ``SoftUpdate`` and one Adam."""

    def __init__(self, members: list[Member], keys, states: list[dict | None]):
        config = members[0].config
        sac, n_actions = config["sac"], members[0].env.action_spec.shape[-1]
        spec = members[0].env.action_spec.space
        if not (torch.all(spec.low == -1) and torch.all(spec.high == 1)):
            raise ValueError("the policies' actions must lie in [-1, 1] (TanhNormal without rescaling)")
        self.loss = StackedSACLoss(
            [m.policy_net for m in members],
            [m.qvalues for m in members],
            keys,
            alpha_init=sac["alpha_init"],
            target_entropy=-n_actions if sac.get("target_entropy") is None else sac["target_entropy"],  # −|A|
            precision=sac["precision"],
        ).make_value_estimator(gamma=sac["gamma"])
        self.target = SoftUpdate(self.loss, tau=sac["tau"])
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=sac["lr"], foreach=True)
        for k, state in enumerate(states):
            if state is not None:
                load_member_sac(self.loss, k, state["sac"])
        load_moments(self.optimizer, [(s or {}).get("optimizer") or {} for s in states])

    def step(self, out) -> None:
        """One Adam step on the members' summed losses, then the soft target update."""
        total = sum(out[key] for key in LOSSES).sum()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target.step()


def _train_together(members: list[Member], keys, device, preemption=None) -> None:
    """Members at the same frame count, in lockstep (module docstring)."""
    config = members[0].config
    budget = config["budget"]
    active = [m for m in members if m.progress.frames < budget["total_frames"]]
    for m in members:
        if m not in active:
            m.finish_restored()
    if not active:
        return
    collection = None
    try:
        stack = Stack(active, keys, [m.saved for m in active])
        # where each env stands: a checkpoint's (an adapting run's saved state has networks only)
        resumed = [m.saved if m.saved and "env" in m.saved else None for m in active]
        collection = BatchedCollection(active, stack.loss, device, resumed)
        for m in active:
            m.saved = None  # restored into the stack and the envs: not kept beside them
        if active[0].progress.frames == 0 and config.get("init_from") and budget["eval_every"] > 0:
            _evaluate(active, stack)  # the trained policy, unchanged, on the broken robot
        first = active[0].progress.frames
        with tqdm(
            total=budget["total_frames"], initial=first, disable=not config["progress"], unit="frame"
        ) as bar:
            clock = [time.perf_counter(), first]
            while active:
                before = active[0].progress.frames
                stack, collection, active, frames = _batch(stack, collection, active, device, clock)
                bar.update(frames - before)
                if active and preemption is not None and preemption.pending():
                    if not _crossed(before, frames, budget["checkpoint_every"]):  # (else just written)
                        _checkpoint(active, stack, collection)
                    reason = f"{preemption.describe()} at frame {frames}: checkpointed; relaunch to resume"
                    for m in active:
                        m.finish(preemption.status(), reason)
                    raise Preempted(reason)
    except Preempted:
        raise
    except BaseException as e:
        for m in members:
            if m.result["status"] == "running":
                m.finish("failed", f"{type(e).__name__}: {e}")
        raise
    finally:
        if collection is not None:
            collection.shutdown()


def _batch(stack: Stack, collection, active: list[Member], device, clock):
    """One batch of the loop: collect → store → update → evaluate / checkpoint. Returns
    ``(stack, collection, members still training, frames)``."""
    config = active[0].config
    budget = config["budget"]
    before = active[0].progress.frames
    for m, batch in zip(active, collection.collect(random=before < budget["init_random_frames"])):
        m.store(batch.reshape(-1), stack.loss.batch_keys)
    frames = active[0].progress.frames  # every member's: they move in lockstep
    if frames > budget["init_random_frames"]:
        stack, left = _updates(stack, active, max(1, round((frames - before) * config["sac"]["utd"])), device)
        if not left:
            return stack, collection, [], frames
        if len(left) < len(active):
            collection = collection.without([active.index(m) for m in left], stack.loss, device)
            active = left
    _end_of_batch(active, stack, collection, before, frames, clock)
    if frames >= budget["total_frames"]:
        for m in active:
            m.finish("done")
        active = []
    return stack, collection, active, frames


def _evaluate(members: list[Member], stack: Stack) -> None:
    for k, m in enumerate(members):
        export_policy(stack.loss, k, m.policy_net)
        with m.stream():
            m.evaluate()


def _end_of_batch(members: list[Member], stack: Stack, collection, before: int, frames: int, clock) -> None:
    """Evaluate and checkpoint where their schedules were crossed (and at the end); log frames/s."""
    budget = members[0].config["budget"]
    end = frames >= budget["total_frames"]
    if budget["eval_every"] > 0 and (_crossed(before, frames, budget["eval_every"]) or end):
        _evaluate(members, stack)
    now = time.perf_counter()
    rate = (frames - clock[1]) / max(now - clock[0], 1e-9)
    clock[:] = [now, frames]
    for m in members:
        m.logger.log_metrics({"perf/frames_per_s": rate}, frames)
    if _crossed(before, frames, budget["checkpoint_every"]) or end:
        _checkpoint(members, stack, collection)
    if end:
        for m in members:
            m.save_policy()


def _checkpoint(members: list[Member], stack: Stack, collection) -> None:
    for k, m in enumerate(members):
        export_policy(stack.loss, k, m.policy_net)
        m.save(member_state(stack.loss, stack.optimizer, k) | collection.state(k))


def _crossed(before: int, after: int, every: int) -> bool:
    return every > 0 and after // every > before // every


def _updates(stack: Stack, members: list[Member], n: int, device) -> tuple[Stack, list[Member]]:
    """``n`` stacked SAC steps: ``(stack, members still training)``. A member whose loss is not
    finite is finished ``diverged`` (its last checkpoint kept); its mates take the same step
    in a stack without it, as they would have with it."""
    keys = stack.loss.batch_keys  # (the same for a stack rebuilt without a diverged member)
    for _ in range(n):
        batches = []
        for m in members:
            with m.stream():  # the order SACLoss draws in: the batch, ε' (for a'), ε (for ã)
                batch = m.buffer.sample().select(*keys)
                batch["next", "noise"] = torch.empty(batch["action"].shape).normal_()
                batch["noise"] = torch.empty(batch["action"].shape).normal_()
                batches.append(batch)
        batch = torch.stack(batches).to(device)
        out = stack.loss(batch)
        bad = ~torch.isfinite(sum(out[key] for key in LOSSES))
        if bad.any():
            for k in torch.nonzero(bad).flatten().tolist():
                losses = {key: out[key][k].item() for key in LOSSES}
                members[k].finish("diverged", str(DivergedError(f"non-finite SAC loss: {losses}")))
            keep = [k for k in range(len(members)) if not bad[k]]
            if not keep:
                return stack, []
            states = [member_state(stack.loss, stack.optimizer, k) for k in keep]
            stack, members = (
                Stack([members[k] for k in keep], stack.loss.obs_keys, states),
                [members[k] for k in keep],
            )
            out = stack.loss(batch[keep])
        stack.step(out)
        for m in members:
            m.progress.updates += 1
    for k, m in enumerate(members):
        metrics = {f"train/{key}": out[key][k].item() for key in METRICS}
        m.logger.log_metrics(metrics | {"train/updates": m.progress.updates}, m.progress.frames)
    return stack, members

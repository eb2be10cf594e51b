"""Seed ensembles: K independent SAC runs trained in one process, their steps batched.

Each member is a whole run, built and kept exactly as :func:`lrprl.sac.train` builds a lone one:
its own config (only the seed differs, or the seed and the setting in a pack of settings of one
network shape, ``ensemble.settings``), env and eval env, replay buffer, run directory (lock,
``result.json``, ``run.mcap``, ``checkpoints/``) and its own **RNG stream** (the global torch
generator's state, swapped in whenever the member draws: its random-phase and exploration
actions, its batch, its noise). Members share no data and no gradients; what they share is
arithmetic. ``lrprl-train`` trains a lone run as an ensemble of one.

* **Collection** (:class:`BatchedCollection`): the members' own gymnasium envs step as one
  TorchRL env of batch ``[K]`` (:func:`lrprl.envs.factory.batch_envs`: a gymnasium
  ``SyncVectorEnv`` without auto-reset under one copy of the transforms) through one TorchRL
  ``Collector``, the actions from :class:`StackedPolicy`; row k is member k's lone trajectory
  (tested). Members whose envs cannot share one (a checkpoint without an env snapshot) fall back
  to a TorchRL collector each (:class:`LoneCollectors`).
* **Update** (:class:`StackedSAC`): the parameters are stacked along a leading member axis ``k``
  and all K SAC steps computed at once: MLPs as one ``baddbmm`` per layer over the members (and
  the twin critics), the GN through ``torch.vmap`` over the stacked parameters.

The loss is TorchRL ``SACLoss``'s (v2: twin Q, no value net, automatic temperature), term for
term, per member k on its own batch ``(s, a, r, s', terminated)``::

    a' = tanh(μ(s') + σ(s') ε'),   ã = tanh(μ(s) + σ(s) ε),   ε', ε ~ N(0, I) from member k's stream
    y     = r + γ (1 − terminated) min_i (Q̄_i(s', a') − α log π(a'|s'))            (no gradient)
    J_Q   = mean_b Σ_i (Q_i(s, a) − y)²
    J_π   = mean_b (α log π(ã|s) − min_i Q_i(s, ã))                                  (Q detached)
    J_α   = mean_b (−log α · (log π(ã|s) + H̄)),     α = exp(log α) detached elsewhere
    Adam on (ψ, θ, log α) — element-wise, so one Adam over stacked tensors is K Adams;
    θ̄ ← lerp(θ̄, θ, τ)                                                            (SoftUpdate)

Why not ``SACLoss`` under ``torch.vmap``: SACLoss draws ε', ε inside the loss from the global
generator; under vmap all members would draw from one shared stream (``randomness="different"``),
so a member's trajectory would depend on how many mates it has and where it sits. Here member k
draws its batch, then ε', then ε — the order SACLoss draws them — from its own stream, so a seed
trains the same in an ensemble of any size (tests: against SACLoss, and alone vs. with mates).

A member whose loss is not finite is recorded ``diverged`` and leaves the stack; the others go
on. Members done already are not retrained; members resumed at different frames train in
groups of equal frame count (lockstep keeps one batched update per step).
"""

from __future__ import annotations

import copy
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from itertools import groupby
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch.func import functional_call
from torchrl.collectors import Collector
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.modules.distributions.continuous import SafeTanhTransform
from tqdm import tqdm

from lrprl import run
from lrprl.config import check_one_shape, check_train
from lrprl.envs import env_kwargs, snapshot
from lrprl.envs.factory import batch_envs
from lrprl.mcap_log import MCAPLogger
from lrprl.nets.builders import GaussianHead, MLPPolicy, MLPQValue
from lrprl.nets.builders import _obs_keys as obs_keys_of
from lrprl.sac import (
    TRAIN_METRICS,
    Agent,
    DivergedError,
    Progress,
    _collector,
    _crossed,
    _end_of_batch,
    _evaluate_the_fault,
    _store,
    _write_result,
    autocast,
    log_updates,
    new_result,
    resolve_device,
    start,
)


def _member_config(base: dict, key) -> dict:
    """Member ``key``'s config: ``key`` is its seed, or ``(setting, seed)`` for a pack of settings."""
    setting, seed = key if isinstance(key, tuple) else (base.get("setting", ""), key)
    return copy.deepcopy(base) | {"setting": setting, "seed": seed}


def _names(tensors: TensorDict, module: torch.nn.Module) -> list[str]:
    """Each of ``tensors``' flattened keys as the name of ``module``'s parameter or buffer it
    holds (SACLoss keys them relative to the TensorDictModule around ``module``)."""
    names, out = [n for n, _ in (*module.named_parameters(), *module.named_buffers())], []
    for key in tensors.keys():
        match = [n for n in names if key == n or key.endswith("." + n)]
        if len(match) != 1:
            raise RuntimeError(f"cannot map SACLoss parameter {key!r} onto {type(module).__name__}")
        out.append(match[0])
    return out


def _linear_layers(module: torch.nn.Module, names: list[str]) -> list[tuple[int, int]]:
    """For an MLP policy or Q net: each ``Linear``'s (weight, bias) positions in ``names``, in
    order (a ReLU between consecutive layers); ``[]`` for other nets (the GN: vmap path)."""
    if not isinstance(module, (MLPPolicy, MLPQValue)):
        return []
    layers = [i for i, m in enumerate(module.mlp) if isinstance(m, torch.nn.Linear)]
    relus = [i for i, m in enumerate(module.mlp) if isinstance(m, torch.nn.ReLU)]
    if len(module.mlp) != 2 * len(layers) - 1 or relus != [i + 1 for i in layers[:-1]]:
        return []
    return [(names.index(f"mlp.{i}.weight"), names.index(f"mlp.{i}.bias")) for i in layers]


def _bmm_mlp(params: list, layers: list[tuple[int, int]], x: torch.Tensor) -> torch.Tensor:
    """``G`` MLPs at once, ``x`` ``[G, B, in]``: ``h ← ReLU(h Wᵀ + b)`` per layer (none after the
    last), one ``baddbmm`` per layer over the stacked ``W`` ``[G, out, in]``. The same arithmetic as
    ``vmap(functional_call)`` of the module, without its per-call dispatch (it is the hot path of
    an MLP ensemble's update)."""
    for n, (w, b) in enumerate(layers):
        x = torch.baddbmm(params[b].unsqueeze(1), x, params[w].transpose(1, 2))
        if n < len(layers) - 1:
            x = torch.relu(x)
    return x


class StackedSAC:
    """K members' SAC parameters stacked along dim 0, updated together (module docstring).

    Built from the members' ``SACLoss`` and Adam (their current values and optimiser state);
    :meth:`export` writes member k's slice back into them (for its collector, evaluations and
    checkpoints, which stay the lone run's).
    """

    def __init__(self, agents: list[Agent], sac: dict, obs_keys: list, device: torch.device):
        template = agents[0].loss
        self.policy = template.actor_network.module[0].module  # the nn.Module inside the actor
        self.qnet = template.qvalue_network.module
        self.obs_keys, self.device, self.precision = obs_keys, device, sac["precision"]
        nested = [(k,) if isinstance(k, str) else tuple(k) for k in obs_keys]
        self.batch_keys = [*nested, *[("next", *k) for k in nested], "action", ("next", "reward"),
                           ("next", "terminated")]  # fmt: skip
        self.gamma, self.weight = sac["gamma"], 1 - (1 - sac["tau"])  # SoftUpdate's lerp weight
        self.target_entropy = float(template.target_entropy)
        spec = agents[0].env.action_spec.space
        if not (torch.all(spec.low == -1) and torch.all(spec.high == 1)):
            raise ValueError("ensembles need actions in [-1, 1] (TanhNormal without rescaling)")
        self.tanh = SafeTanhTransform()  # TanhNormal's own transform
        actor = template.actor_network_params.flatten_keys(".")
        qvalue = template.qvalue_network_params.flatten_keys(".")
        self.actor_names, self.q_names = _names(actor, self.policy), _names(qvalue, self.qnet)
        # MLP nets: their layers as (weight, bias) positions, for the batched-matmul fast path
        self.actor_layers = _linear_layers(self.policy, self.actor_names)
        self.q_layers = _linear_layers(self.qnet, self.q_names)

        def stacked(get, dims, grad=True):
            """Parameters stacked ``[K, …]`` (``dims`` 0); buffers (``None``: the GN's aggregation
            matrices, the same constants in every member) kept once and shared by vmap."""
            columns = list(zip(*map(get, agents)))
            return [
                torch.stack([t.detach() for t in ts]).requires_grad_(grad) if dim == 0 else ts[0].detach()
                for ts, dim in zip(columns, dims)
            ]

        def dims(tensors):
            return [0 if t.requires_grad else None for t in tensors.flatten_keys(".").values()]

        self.actor_dims, self.q_dims = (
            dims(template.actor_network_params),
            dims(template.qvalue_network_params),
        )
        self.actor = stacked(
            lambda a: a.loss.actor_network_params.flatten_keys(".").values(), self.actor_dims
        )
        self.q = stacked(lambda a: a.loss.qvalue_network_params.flatten_keys(".").values(), self.q_dims)
        self.target = stacked(
            lambda a: a.loss.target_qvalue_network_params.flatten_keys(".").values(), self.q_dims, False
        )
        (self.log_alpha,) = stacked(lambda a: [a.loss.log_alpha], [0])
        self.optimizer = torch.optim.Adam(
            [{"params": self.actor}, {"params": self.q}, {"params": [self.log_alpha]}],
            lr=sac["lr"],
            foreach=True,
        )
        self._load_optimizer([a.optimizer.state_dict() for a in agents])

    @property
    def size(self) -> int:
        return self.log_alpha.shape[0]

    def _load_optimizer(self, states: list[dict]) -> None:
        """Stack the members' Adam moments (their step counts agree: members move in lockstep)."""
        if not states[0]["state"]:
            return
        stacked = {}
        for i, first in states[0]["state"].items():
            if any(not torch.equal(s["state"][i]["step"], first["step"]) for s in states):
                raise RuntimeError("ensemble members' optimisers are at different steps")
            stacked[i] = {"step": first["step"].clone()}
            for key in ("exp_avg", "exp_avg_sq"):
                stacked[i][key] = torch.stack([s["state"][i][key] for s in states])
        self.optimizer.load_state_dict(
            {"state": stacked, "param_groups": self.optimizer.state_dict()["param_groups"]}
        )

    @torch.no_grad()
    def export(self, k: int, agent: Agent, actor_only: bool = False) -> None:
        """Write member ``k``'s parameters (all of its SAC state unless ``actor_only``) into ``agent``."""
        loss = agent.loss
        pairs = [(loss.actor_network_params, self.actor, self.actor_dims)]
        if not actor_only:
            pairs += [
                (loss.qvalue_network_params, self.q, self.q_dims),
                (loss.target_qvalue_network_params, self.target, self.q_dims),
            ]
        for tensors, stacked, dims in pairs:
            for dst, src, dim in zip(tensors.flatten_keys(".").values(), stacked, dims):
                if dim == 0:  # (buffers are the member's own constants already)
                    dst.data.copy_(src[k])
        if actor_only:
            return
        loss.log_alpha.data.copy_(self.log_alpha[k])
        own = self.optimizer.state_dict()
        if own["state"]:
            state = agent.optimizer.state_dict()
            state["state"] = {
                i: {
                    "step": s["step"].clone(),
                    "exp_avg": s["exp_avg"][k].clone(),
                    "exp_avg_sq": s["exp_avg_sq"][k].clone(),
                }
                for i, s in own["state"].items()
            }
            agent.optimizer.load_state_dict(state)

    # -- the networks over the member axis ------------------------------------------------------
    def _pi(self, params, obs):
        if self.actor_layers:
            with autocast(self.device, self.precision):
                loc, log_std = _bmm_mlp(params, self.actor_layers, obs[0]).float().chunk(2, -1)
            return GaussianHead()(loc, log_std)

        def one(p, *x):
            return functional_call(self.policy, dict(zip(self.actor_names, p)), x)

        with autocast(self.device, self.precision):
            loc, scale = torch.vmap(one, in_dims=(self.actor_dims, *[0] * len(obs)))(params, *obs)
        return loc.float(), scale.float()

    def _q(self, params, obs, action):
        """``Q_i(s, a)`` for both twins: ``[K, 2, B]``."""
        if self.q_layers:  # the twins of every member as one group axis of 2K networks
            x = torch.cat([obs[0], action], -1)
            k, b, width = x.shape
            twins = [p.flatten(0, 1) for p in params]  # [K, 2, …] → [2K, …]
            x = x[:, None].expand(k, 2, b, width).reshape(2 * k, b, width)
            with autocast(self.device, self.precision):
                return _bmm_mlp(twins, self.q_layers, x).float().view(k, 2, b)

        def one(p, *x):
            return functional_call(self.qnet, dict(zip(self.q_names, p)), x)

        twins = torch.vmap(one, in_dims=(0, *[None] * (len(obs) + 1)))  # every Q tensor is [2, …]
        members = torch.vmap(twins, in_dims=(self.q_dims, *[0] * (len(obs) + 1)))
        with autocast(self.device, self.precision):
            return members(params, *obs, action).float().squeeze(-1)

    def _sample(self, loc, scale, eps):
        """TanhNormal's ``rsample`` and ``log_prob`` with the given ε (the actor's distribution on
        the box [−1, 1]): ``u = μ + σ ε``, ``a = tanh(u)``, ``log π = Σ log N(u; μ, σ) − Σ log|∂a/∂u|``
        — TorchRL's own transform and torch's Normal, without building the distribution objects."""
        preimage = loc + eps * scale
        action = self.tanh(preimage)
        base = torch.distributions.Normal(loc, scale, validate_args=False).log_prob(preimage).sum(-1)
        return action, base - self.tanh.log_abs_det_jacobian(preimage, action).sum(-1)

    def losses(self, batch: TensorDict, eps_next: torch.Tensor, eps: torch.Tensor) -> dict:
        """The three SAC losses and the logged scalars of every member: each ``[K]``."""
        obs = [batch.get(key) for key in self.obs_keys]
        obs_next = [batch.get(("next", *((key,) if isinstance(key, str) else key))) for key in self.obs_keys]
        alpha = self.log_alpha.detach().exp()[:, None]
        with torch.no_grad():
            a_next, logp_next = self._sample(*self._pi(self.actor, obs_next), eps_next)
            q_next = self._q(self.target, obs_next, a_next) - (alpha * logp_next)[:, None]
            reward = batch.get(("next", "reward")).squeeze(-1)
            alive = (~batch.get(("next", "terminated"))).squeeze(-1).to(reward.dtype)
            y = reward + self.gamma * alive * q_next.min(1).values
        loss_q = (self._q(self.q, obs, batch.get("action")) - y[:, None]).pow(2).sum(1).mean(-1)
        action, logp = self._sample(*self._pi(self.actor, obs), eps)
        q_pi = self._q([p.detach() for p in self.q], obs, action).min(1).values
        loss_actor = (alpha * logp - q_pi).mean(-1)
        loss_alpha = (-self.log_alpha[:, None] * (logp.detach() + self.target_entropy)).mean(-1)
        return {
            "loss_actor": loss_actor,
            "loss_qvalue": loss_q,
            "loss_alpha": loss_alpha,
            "alpha": alpha.squeeze(-1),
            "entropy": -logp.detach().mean(-1),
        }

    def step(self, out: dict) -> None:
        """One Adam step on every member's summed loss (their parameters are disjoint, so
        ∂(Σ_k J_k)/∂θ_k = ∂J_k/∂θ_k), then the soft target update."""
        total = (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).sum()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        with torch.no_grad():
            for target, source in zip(self.target, self.q):
                if source.requires_grad:  # (buffers are constants)
                    target.lerp_(source, self.weight)


@dataclass
class Member:
    """One run of the ensemble: a lone run's pieces plus its RNG stream."""

    config: dict
    chash: str
    run_dir: Path
    result: dict
    agent: Agent
    progress: Progress
    state: dict | None
    writer: object
    on_eval: list
    rng: torch.Tensor = field(default_factory=torch.get_rng_state)
    cuda: torch.device | None = None  # the GPU the networks are on, if any: its generator is swapped too
    cuda_rng: torch.Tensor | None = None
    collector: object = None
    batches: object = None
    logger: object = None

    @contextmanager
    def stream(self):
        """Draw from this member's own generator state."""
        torch.set_rng_state(self.rng)
        if self.cuda_rng is not None:
            torch.cuda.set_rng_state(self.cuda_rng, self.cuda)
        try:
            yield
        finally:
            self.rng = torch.get_rng_state()
            if self.cuda_rng is not None:
                self.cuda_rng = torch.cuda.get_rng_state(self.cuda)

    def finish(self, status: str, final_k: int, error: str | None = None) -> None:
        self.result.update(status=status, **self.progress.summary(final_k))
        if error:
            self.result["error"] = error
        if self.collector is not None:
            self.collector.shutdown()
            self.collector = None
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        _write_result(self.run_dir, self.result)


def train_ensemble(cfg, run_dirs: dict, on_eval_of=lambda config: []) -> dict:
    """Train the members of ``run_dirs`` together: ``{seed: run directory}``, or
    ``{(setting, seed): run directory}`` for several settings of one network shape (a pack,
    ``ensemble.settings``); returns ``{key: result}``.

    Every member behaves as :func:`lrprl.sac.train` with its seed: a ``done`` run with the same
    config is returned untouched, a killed one resumes from its checkpoint, a run directory
    held by another trainer or holding another config is refused before anything is written.
    ``on_eval_of(config)`` gives a member's evaluation callbacks.
    """
    base = run.plain_config(cfg)
    check_train(base)
    env_kwargs(base)
    device = resolve_device(base["device"])
    if base["torch_threads"]:
        torch.set_num_threads(base["torch_threads"])
    results, todo = {}, []
    with ExitStack() as held:
        configs = {key: _member_config(base, key) for key in run_dirs}
        for config in configs.values():
            env_kwargs(config)  # every member's names, before anything is written
        check_one_shape(list(configs.values()))
        for key, run_dir in run_dirs.items():
            config = configs[key]
            source = run.source_run(config) if config.get("init_from") else None
            run_dir = Path(run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
            held.enter_context(run.lock(run_dir))
            chash = run.config_hash(config)
            previous = run.check(run_dir, chash)
            if previous and previous.get("status") == "done":
                results[key] = previous
            else:
                todo.append((key, config, chash, run_dir, source))
        members, errors = [], []
        for key, *job in todo:  # a member that cannot start (e.g. no readable checkpoint) fails alone
            try:
                members.append((key, _member(*job, device, on_eval_of)))
            except Exception as e:
                errors.append(e)
                results[key] = run.read_result(job[2])
        by_frames = sorted((m for _, m in members), key=lambda m: m.progress.frames)
        for _, group in groupby(by_frames, key=lambda m: m.progress.frames):
            _train_together(list(group), device)
        results.update({key: m.result for key, m in members})
    if errors:  # the job fails as a lone run would, after its other members have trained
        raise errors[0]
    return {key: results[key] for key in run_dirs}


def _member(config, chash, run_dir, source, device, on_eval_of) -> Member:
    """Build a member as a lone run builds itself (same seed → same networks, same env); one that
    cannot start is recorded ``failed`` in its ``result.json``, with the reason."""
    result = new_result(config, chash, source)
    try:
        agent, progress, state, writer = start(config, chash, run_dir, device, source, result)
    except Exception as e:
        result.update(status="failed", error=f"{type(e).__name__}: {e}", **Progress().summary(1))
        _write_result(run_dir, result)
        raise
    member = Member(config, chash, run_dir, result, agent, progress, state, writer, on_eval_of(config))
    member.logger = MCAPLogger(writer)
    if device.type == "cuda":
        member.cuda, member.cuda_rng = device, torch.cuda.get_rng_state(device)
    return member


def _train_together(members: list[Member], device) -> None:
    """Members at the same frame count, in lockstep: collect → store → one batched update per
    step → evaluate / checkpoint, as :func:`lrprl.sac._loop` does for one."""
    config = members[0].config
    budget, final_k = config["budget"], config["budget"]["final_k"]
    graph_only = config["net"]["kind"] == "gn"
    active, collection = [], None
    try:
        for m in members:
            if m.progress.frames >= budget["total_frames"]:
                m.finish("done", final_k)
            else:
                active.append(m)
        if not active:
            return
        stack = StackedSAC([m.agent for m in active], config["sac"], _obs_keys(config), device)
        collection = _collection(active, stack, device)
        for m in active:
            with m.stream():
                _evaluate_the_fault(m.agent, m.config, m.progress, m.logger, m.writer, m.on_eval)
        first = active[0].progress.frames
        bar = tqdm(total=budget["total_frames"], initial=first, disable=not config["progress"], unit="frame")
        clock = [time.perf_counter(), first]
        while active:
            before = active[0].progress.frames
            random = before < budget["init_random_frames"]
            for m, batch in zip(active, collection.collect(active, random)):
                _store(m.agent, batch.reshape(-1), m.progress, m.logger, graph_only)
            if active[0].progress.frames > budget["init_random_frames"]:
                n = max(1, round(batch.numel() * config["sac"]["utd"]))
                stack, left = _updates(stack, active, n, device, final_k)
                if left and len(left) < len(active):
                    collection = collection.keep(left, stack)
                active = left
            frames = before + batch.numel()  # every member's count: they move in lockstep
            full = _crossed(before, frames, budget["checkpoint_every"]) or frames >= budget["total_frames"]
            for k, m in enumerate(active):
                stack.export(k, m.agent, actor_only=not full)  # all of it only for a checkpoint
                with m.stream():
                    ends = (m.config, m.chash, before, m.progress, m.logger, m.writer, m.run_dir, m.on_eval)
                    _end_of_batch(m.agent, collection.carrier(k, m), *ends, list(clock))
            clock[:] = [time.perf_counter(), frames]
            bar.update(frames - before)
            if frames >= budget["total_frames"]:
                for m in active:
                    m.finish("done", final_k)
                active = []
        bar.close()
    except BaseException as e:
        for m in members:
            if m.result["status"] == "running":
                m.finish("failed", final_k, f"{type(e).__name__}: {e}")
        raise
    finally:
        if collection is not None:
            collection.shutdown()


def _collection(members: list[Member], stack: StackedSAC, device, states=None):
    """How the members collect: all through one batched env (:class:`BatchedCollection`) where
    their envs allow it, else each through its own lone collector (:class:`LoneCollectors`)."""
    try:
        return BatchedCollection(members, stack, device, states)
    except _CannotBatch:
        return LoneCollectors(members, device)


class LoneCollectors:
    """Each member collects with its own TorchRL ``Collector``, exactly as a lone run does."""

    def __init__(self, members: list[Member], device):
        for m in members:
            with m.stream():
                m.collector = _collector(m.agent, m.config, m.progress, m.state, device)
                m.batches = iter(m.collector)

    def collect(self, members: list[Member], random: bool) -> list[TensorDict]:
        out = []
        for m in members:  # (each collector knows its own random phase)
            with m.stream():
                out.append(next(m.batches))
        return out

    def carrier(self, k: int, m: Member):
        return m.collector

    def keep(self, members, stack):
        return self  # a member that left shut its collector down (Member.finish)

    def shutdown(self):
        pass


class _CannotBatch(Exception):
    pass


class _Carrier:
    """Member ``k``'s row of the batched collector's carried step, where a checkpoint reads it."""

    def __init__(self, carrier: TensorDict):
        self._carrier = carrier


class StackedPolicy(torch.nn.Module):
    """The members' actors at once, for collection: ``(μ, σ)`` of every member from the stacked
    parameters (:meth:`StackedSAC._pi`), then each member's own draw from its own stream — the
    draw its lone collector makes: ``ε ~ N(0, I)`` for ``a = tanh(μ + σ ε)`` (TanhNormal's
    ``rsample``), or in the random phase ``env.rand_action()`` (uniform in the action box)."""

    def __init__(self, members: list[Member], stack: StackedSAC):
        super().__init__()
        self.members, self.stack, self.random, self.armed = members, stack, False, False

    @torch.no_grad()
    def forward(self, *obs):
        stack = self.stack
        loc, scale = stack._pi(stack.actor, [o.unsqueeze(1) for o in obs])
        loc, scale = loc.squeeze(1), scale.squeeze(1)
        if not self.armed:  # (a call outside collection, e.g. a collector probing its policy)
            return loc, scale, torch.tanh(loc)
        draws = []
        for m in self.members:
            with m.stream():
                if self.random:
                    draws.append(m.agent.env.rand_action()["action"])
                else:
                    draws.append(torch.empty(loc.shape[-1], device=loc.device).normal_())
        if self.random:
            return loc, scale, torch.stack(draws).to(loc.device)
        return loc, scale, stack._sample(loc, scale, torch.stack(draws))[0]


class BatchedCollection:
    """Every member's env stepped as one TorchRL env of batch ``[K]``
    (:func:`lrprl.envs.factory.batch_envs` over the members' own gymnasium envs) by one TorchRL
    ``Collector`` with :class:`StackedPolicy`: one env step, one policy call and one collector
    step for K members instead of K of each. Each member's row is its lone run's trajectory:
    its env seeded as a lone collector seeds it, the same draws from its own stream, and on resume
    its env snapshot, carried step and generator put back (``states``: each member's checkpoint
    state, or — after a mate left — the in-memory state of where it stands)."""

    def __init__(self, members: list[Member], stack: StackedSAC, device, states=None):
        config = members[0].config
        kwargs = [env_kwargs(m.config) for m in members]
        budget, frames = config["budget"], members[0].progress.frames
        states = states if states is not None else [m.state for m in members]
        if any(s is not None and "env" not in s for s in states):
            raise _CannotBatch("a checkpoint without an env snapshot resumes with a fresh episode")
        try:
            self.env = batch_envs([m.agent.env for m in members], kwargs, device=device)
        except ValueError as e:
            raise _CannotBatch(str(e)) from None
        for m in members:
            m.agent.env.set_seed(m.config["seed"] + frames)  # as the lone collector does
        self.policy = StackedPolicy(members, stack)
        keys = stack.obs_keys
        self.collector = Collector(
            self.env,
            TensorDictModule(self.policy, in_keys=keys, out_keys=["loc", "scale", "action"]),
            frames_per_batch=budget["frames_per_batch"] * len(members),
            total_frames=-1,
            init_random_frames=0,  # the policy draws the random phase's actions, member by member
            device=device,
            auto_register_policy_transforms=False,
            trust_policy=True,  # (its parameters are the stack's, on ``device``)
        )
        self.batches = iter(self.collector)
        if any(s is not None for s in states):
            self._restore(members, states)

    def _restore(self, members, states) -> None:
        rows = []
        for m, state in zip(members, states):
            snapshot.restore(m.agent.env, state["env"])
            rows.append(TensorDict(state["carrier"], batch_size=[]))
            m.rng = state["torch_rng"]
        self.collector._carrier.update(torch.stack(rows).to(self.collector._carrier.device))

    def collect(self, members: list[Member], random: bool) -> list[TensorDict]:
        self.policy.random, self.policy.armed = random, True
        try:
            batch = next(self.batches)
        finally:
            self.policy.armed = False
        return list(batch.unbind(0))

    def carrier(self, k: int, m: Member) -> _Carrier:
        return _Carrier(self.collector._carrier[k])

    def keep(self, members: list[Member], stack: StackedSAC) -> BatchedCollection:
        """A collection of the members still training, each where it stands."""
        carrier = self.collector._carrier
        index = {id(m): k for k, m in enumerate(self.policy.members)}
        states = [
            {
                "env": snapshot.snapshot(m.agent.env),
                "carrier": carrier[index[id(m)]].clone().to_dict(),
                "torch_rng": m.rng,
            }
            for m in members
        ]
        self.shutdown()
        return _collection(members, stack, stack.device, states)

    def shutdown(self) -> None:
        self.collector.shutdown()


def _obs_keys(config: dict) -> list:
    return obs_keys_of(config["net"]["kind"])


def _sample(buffer, keys: list) -> TensorDict:
    """``buffer.sample()`` of the loss's keys only: the same index draw as TorchRL's
    ``RandomSampler`` (``randint(0, len, (B,))`` from the global generator, i.e. the member's
    stream), then one gather per key needed, not per stored key (a third of the update's time
    at K = 32 went to gathering keys the loss never reads)."""
    storage = buffer.storage
    if storage._rng is not None or not isinstance(buffer.sampler, RandomSampler):
        return buffer.sample()  # (not how lrprl builds its buffers; kept exact anyway)
    index = torch.randint(0, len(storage), (buffer.batch_size,), device=getattr(storage, "device", None))
    return storage._storage.select(*keys)[index]


def _updates(stack: StackedSAC, active: list[Member], n: int, device, final_k: int):
    """``n`` batched SAC steps; a member whose loss is not finite leaves (``diverged``)."""
    for _ in range(n):
        batches, eps_next, eps = [], [], []
        for m in active:
            with m.stream():  # the order SACLoss draws in: batch, ε' (for a'), ε (for ã)
                batch = _sample(m.agent.buffer, stack.batch_keys)
                shape = batch.get("action").shape
                batches.append(batch.to(device))
                eps_next.append(torch.empty(shape).normal_())
                eps.append(torch.empty(shape).normal_())
        batch, eps_next, eps = (
            torch.stack(batches),
            torch.stack(eps_next).to(device),
            torch.stack(eps).to(device),
        )
        out = stack.losses(batch, eps_next, eps)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        bad = ~torch.isfinite(total)
        if bad.any():
            keep = [k for k in range(len(active)) if not bad[k]]
            for k in range(len(active)):
                stack.export(k, active[k].agent)
            for k in torch.nonzero(bad).flatten().tolist():
                losses = {key: out[key][k].item() for key in ("loss_actor", "loss_qvalue", "loss_alpha")}
                active[k].finish("diverged", final_k, str(DivergedError(f"non-finite SAC loss: {losses}")))
            active = [active[k] for k in keep]
            if not active:
                return stack, active
            stack = StackedSAC([m.agent for m in active], active[0].config["sac"], stack.obs_keys, device)
            out = stack.losses(batch[keep], eps_next[keep], eps[keep])
        stack.step(out)
        for m in active:
            m.progress.updates += 1
    for k, m in enumerate(active):
        log_updates(m.logger, {key: out[key][k].item() for key in TRAIN_METRICS}, m.progress)
    return stack, active

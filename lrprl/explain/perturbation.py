"""The measurements of test-time faithfulness (:mod:`lrprl.explain.faithfulness`): one agent's
deterministic episodes under replaced entities, paired by seed and batched; the action's change
on its own states; deletion curves and their AOPC."""

from __future__ import annotations

import math

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from lrprl.analysis.stats import mean_ci
from lrprl.envs import EnvOptions, snapshot
from lrprl.envs.entities import EntityGraph
from lrprl.envs.factory import batch_envs, make_gym_env
from lrprl.explain.attribution import FlatPolicy


class PairedEpisodes:
    """Batched deterministic episodes of one agent under many input perturbations.

    A pool of ``pool`` copies of the agent's env, stepped as one batched env
    (:func:`~lrprl.envs.factory.batch_envs`); row r runs the condition ``mask[r]`` (the observation
    dims it replaces by ``value``) on episode seed ``seeds[r]``: each row's gymnasium env is reset
    with that seed before the batch starts, so rows with one seed share a goal and a start. A row
    contributes its first episode; rows that end early step on unrecorded until the last ends.
    """

    def __init__(self, actor, config: dict, pool: int = 64):
        self.actor, self.options = actor, EnvOptions.of_config(config)
        self.env = batch_envs([make_gym_env(self.options) for _ in range(pool)], [self.options] * pool)
        self.graph: EntityGraph = self.env.entity_graph
        self.flat = FlatPolicy(actor, self.graph)
        self.dtype = next(actor.parameters()).dtype
        self.pool = pool

    def close(self):
        self.env.close()

    @torch.no_grad()
    def run(self, masks: torch.Tensor, values: torch.Tensor, seeds, record: bool = False):
        """Returns ``[M, N]`` (and successes, NaN without a goal) of conditions ``masks`` ``[M, D]``
        (with ``values`` ``[M, D]``) on episode ``seeds`` ``[N]``; with ``record``, also each row's
        visited states ``[T_r, D]`` in row order (condition-major)."""
        rows = [(m, j) for m in range(len(masks)) for j in range(len(seeds))]
        returns, success, states = torch.zeros(len(rows)), torch.full((len(rows),), math.nan), []
        for start in range(0, len(rows), self.pool):
            chunk = rows[start : start + self.pool]
            g, s, st = self._batch([masks[m] for m, _ in chunk], [values[m] for m, _ in chunk],
                                   [int(seeds[j]) for _, j in chunk], record)  # fmt: skip
            returns[start : start + len(chunk)], success[start : start + len(chunk)] = g, s
            states += st
        shape = (len(masks), len(seeds))
        out = returns.reshape(shape).numpy(), success.reshape(shape).numpy()
        return (*out, states) if record else out

    def _batch(self, masks, values, seeds, record):
        n, pool = len(masks), self.pool
        pad = pool - n  # idle rows run the first condition, unrecorded
        mask = torch.stack(masks + [masks[0]] * pad)
        value = torch.stack(values + [values[0]] * pad).to(self.dtype)
        for env, seed in zip(snapshot.gym_env(self.env).envs, seeds + [seeds[0]] * pad):
            env.reset(seed=seed)  # the TorchRL reset below draws the episode from this state
        td = self.env.reset()
        ended = torch.zeros(pool, dtype=torch.bool)
        returns, success, visited = torch.zeros(pool), torch.full((pool,), math.nan), []
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            while not bool(ended[:n].all()):
                obs = td["observation"].to(self.dtype)
                if record:
                    visited.append((obs.clone(), ~ended))
                seen = torch.where(mask, value, obs)
                td.set("action", self.actor(self.flat.inputs(seen))["action"].to(td["observation"].dtype))
                td, following = self.env.step_and_maybe_reset(td)
                done = td["next", "done"].reshape(-1) & ~ended
                returns[done] = td["next", "episode_reward"].reshape(-1)[done]
                if "is_success" in td["next"].keys():
                    success[done] = td["next", "is_success"].reshape(-1)[done].float()
                ended |= done
                td = following
        states = []
        if record:
            obs, alive = torch.stack([v[0] for v in visited], 1), torch.stack([v[1] for v in visited], 1)
            states = [obs[r][alive[r]] for r in range(n)]
        return returns[:n], success[:n], states


def masks(graph: EntityGraph, groups) -> torch.Tensor:
    """``[M, D]``: for each group of entities, the observation dims it replaces."""
    mask = torch.zeros(len(groups), graph.obs_dim, dtype=torch.bool)
    for m, group in enumerate(groups):
        for e in group:
            mask[m, list(graph.obs_indices[e])] = True
    return mask


def paired_drop(base: np.ndarray, perturbed: np.ndarray) -> dict:
    """Mean paired drop ``G − G̃`` over episodes with its 95 % CI."""
    m, low, high = mean_ci(base - perturbed)
    return {"drop": m, "ci_low": low, "ci_high": high, "return": float(np.mean(perturbed))}


def aopc(curve) -> float:
    """``1/(C+1) Σ_k (G_0 − G_k)`` of a deletion curve ``[G_0, …, G_C]``."""
    curve = np.asarray(curve, float)
    return float(np.mean(curve[0] - curve))


@torch.no_grad()
def action_change(episodes_: PairedEpisodes, states, replaced, value) -> dict:
    """``[h, C]`` mean ``|Δ tanh μ_i|`` over the unperturbed states when entity c is replaced,
    and per entity the mean Euclidean norm of the action change."""
    actor, flat = episodes_.actor, episodes_.flat
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a = actor(flat.inputs(states))["action"]
        changes = [actor(flat.inputs(torch.where(m, value, states)))["action"] - a for m in replaced]
    delta = torch.stack(changes, -1)  # [T, h, C]
    return {"matrix": delta.abs().mean(0).tolist(), "norm": delta.norm(dim=1).mean(0).tolist()}


@torch.no_grad()
def action_deletion_curves(episodes_: PairedEpisodes, graph, states, value, orders) -> list[list[float]]:
    """``[0, |Δa|_1, …, |Δa|_C]`` for each order: the mean norm of the deterministic action's
    change on ``states`` with the first k entities replaced (no rollout: the agent's own states)."""
    actor, flat, entities = episodes_.actor, episodes_.flat, graph.entities
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a = actor(flat.inputs(states))["action"]
        change = {}
        for o in orders:
            for k in range(1, len(entities) + 1):
                key = tuple(sorted(o[:k]))
                if key not in change:
                    mask = masks(graph, [[entities[c] for c in key]])[0]
                    seen = torch.where(mask, value, states)
                    change[key] = float((actor(flat.inputs(seen))["action"] - a).norm(dim=-1).mean())
    return [[0.0] + [change[tuple(sorted(o[:k]))] for k in range(1, len(entities) + 1)] for o in orders]


def deletion_curves(episodes_: PairedEpisodes, graph, value, seeds, base, orders) -> list[list[float]]:
    """``[G_0, …, G_C]`` for each order, every distinct prefix rolled out once."""
    entities = graph.entities
    prefixes = sorted({tuple(sorted(o[:k])) for o in orders for k in range(1, len(entities) + 1)})
    g, _ = episodes_.run(masks(graph, [[entities[c] for c in p] for p in prefixes]),
                         value.expand(len(prefixes), -1), seeds)  # fmt: skip
    mean = {p: float(g[i].mean()) for i, p in enumerate(prefixes)}
    return [
        [float(base.mean())] + [mean[tuple(sorted(o[:k]))] for k in range(1, len(entities) + 1)]
        for o in orders
    ]

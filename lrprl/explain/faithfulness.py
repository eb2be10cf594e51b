"""Test-time faithfulness: does the trained agent use what its explanation says it uses?

The report's occlusion study asks whether a task can be *learned* without an input (agents
retrained without it, ROAR-style); this module asks what the *explained agent itself* uses, by
perturbing its inputs at test time (Samek et al. 2017's region perturbation, by value: removing an
entity's edge from the graph is out of distribution for any GN, so an entity is replaced, not
deleted). For one agent and its own unperturbed episodes — the states its explanation averages:

* **Single-entity perturbation.** The agent sees ``s̃`` = ``s`` with entity c's observation dims
  set to a reference ``x̄_c`` — ``zero`` (what LRP-0 measures against) or ``mean`` (the entity's
  mean over the agent's own visited states); the world is unchanged. Episodes are paired: episode
  j of every condition starts from the same seed (the same goal and initial state), so
  ``G_j − G̃_j`` is a paired difference; the drop is its mean over episodes with a Student-t 95 %
  CI. The deterministic action's change on the unperturbed states,
  ``|tanh μ_i(s̃) − tanh μ_i(s)|``, is an ``[h, C]`` sensitivity matrix beside the heatmap.
* **Deletion curves** (most relevant first; AOPC, Samek et al. 2017): entities replaced
  cumulatively in the order of a method's importance, ``G_k`` the mean return with the first k
  replaced, ``AOPC = 1/(C+1) Σ_{k=0..C} (G_0 − G_k)`` — larger: the order finds what the agent
  needs sooner. Against random orders (their AOPC's mean and spread). The same on the agent's own
  states with the action's change as the output (``|Δa|_k``, its AOPC ``1/(C+1) Σ_k |Δa|_k``): no
  rollout, so no closed loop in which a combination of replaced entities can undo another.
The statistics of these measurements — how well each method's importance predicts them —
are :mod:`lrprl.analysis.faithfulness_report`'s.

Each method's importance comes from :mod:`lrprl.explain.attribution` on the same states, scored two
ways: ``signed`` (the paper's ``|mean_i mean_t R_ic|``, :func:`lrprl.lrp.entity_importance`)
and ``magnitude`` (``mean_t mean_i |R_ic|``: contributions of either sign cannot cancel, which
matters for the reference methods, whose contributions change sign around a mean reference).
"""

from __future__ import annotations

import json
import math

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from lrprl.analysis.stats import mean_ci
from lrprl.envs import EnvOptions, snapshot
from lrprl.envs.entities import EntityGraph
from lrprl.envs.factory import batch_envs, make_gym_env
from lrprl.explain.attribution import CRITIC_METHODS, METHODS, FlatPolicy, attribute
from lrprl.lrp.algorithm import entity_importance

REFERENCES = ("zero", "mean")
SCORES = ("signed", "magnitude")
FAITHFULNESS_SEED_OFFSET = 3_000_017  # episodes apart from training's, evaluation's and explain's


def importance(r: torch.Tensor, score: str) -> np.ndarray:
    """``[C]`` entity importance of a per-state relevance ``r`` ``[B, h, C]``, max-normalised."""
    if score == "signed":
        return entity_importance(r.mean(0)).numpy()
    v = r.abs().mean((0, 1))
    return (v / v.max() if v.max() > 0 else v).numpy()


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


def _masks(graph: EntityGraph, groups) -> torch.Tensor:
    """``[M, D]``: for each group of entities, the observation dims it replaces."""
    mask = torch.zeros(len(groups), graph.obs_dim, dtype=torch.bool)
    for m, group in enumerate(groups):
        for e in group:
            mask[m, list(graph.obs_indices[e])] = True
    return mask


def _paired_drop(base: np.ndarray, perturbed: np.ndarray) -> dict:
    """Mean paired drop ``G − G̃`` over episodes with its 95 % CI."""
    m, low, high = mean_ci(base - perturbed)
    return {"drop": m, "ci_low": low, "ci_high": high, "return": float(np.mean(perturbed))}


def aopc(curve) -> float:
    """``1/(C+1) Σ_k (G_0 − G_k)`` of a deletion curve ``[G_0, …, G_C]``."""
    curve = np.asarray(curve, float)
    return float(np.mean(curve[0] - curve))


def agent_faithfulness(
    actor,
    config: dict,
    episodes: int = 20,
    methods=METHODS,
    references=REFERENCES,
    random_orders: int = 10,
    max_states: int = 500,
    pool: int = 64,
    seed: int = 0,
    critics=None,
) -> dict:
    """Everything above for one agent (its actor in float64): a JSON-ready dict. With the agent's
    twin ``critics`` (float64 too) the critic-based methods (:data:`~lrprl.explain.attribution.CRITIC_METHODS`)
    are scored beside ``methods``."""
    methods = list(methods) + (list(CRITIC_METHODS) if critics is not None else [])
    episodes_ = PairedEpisodes(actor, config, pool)
    graph, entities = episodes_.graph, list(episodes_.graph.entities)
    C, D = len(entities), graph.obs_dim
    seeds = config["seed"] + FAITHFULNESS_SEED_OFFSET + np.arange(episodes)
    none = torch.zeros(1, D, dtype=torch.bool)
    base, base_success, states = episodes_.run(none, torch.zeros(1, D), seeds, record=True)
    states = torch.cat(states)
    reference_values = {"zero": torch.zeros(D, dtype=states.dtype), "mean": states.mean(0)}
    out = {
        "entities": entities,
        "actions": list(graph.action_names),
        "episodes": episodes,
        "steps": int(states.shape[0]),
        "return": float(base.mean()),
        "success": float(np.nanmean(base_success)) if not np.isnan(base_success).all() else None,
        "references": {},
    }
    # the explained states: every visited one, or an even subsample (Shapley sampling's cost)
    explained = states[torch.linspace(0, len(states) - 1, min(max_states, len(states))).long()]
    rng = np.random.default_rng(seed)
    for ref in references:
        value = reference_values[ref]
        singles = _masks(graph, [[e] for e in entities])
        g, _ = episodes_.run(singles, value.expand(C, D), seeds)
        drops = [_paired_drop(base[0], g[c]) for c in range(C)]
        action_change = _action_change(episodes_, states, singles, value)
        scores = {}
        for method in methods:
            r = attribute(method, actor, graph, explained, value, critics)
            scores[method] = {s: importance(r, s).tolist() for s in SCORES}
        orders = {
            f"{m}/{s}": list(np.argsort(-np.asarray(v[s]), kind="stable"))
            for m, v in scores.items()
            for s in SCORES
        }
        randoms = [list(rng.permutation(C)) for _ in range(random_orders)]
        every = list(orders.values()) + randoms
        curves = _deletion_curves(episodes_, graph, value, seeds, base[0], every)
        action_curves = _action_deletion_curves(episodes_, graph, explained, value, every)
        out["references"][ref] = {
            "value": value.tolist(),
            "single": dict(zip(entities, drops)),
            "action_change": action_change,
            "importance": scores,
            "deletion": {
                "orders": {k: [entities[c] for c in o] for k, o in orders.items()},
                "curves": {k: c for k, c in zip(orders, curves)},
                "aopc": {k: aopc(c) for k, c in zip(orders, curves)},
                "random_curves": curves[len(orders) :],
                "random_aopc": [aopc(c) for c in curves[len(orders) :]],
                "action_curves": {k: c for k, c in zip(orders, action_curves)},
                "action_aopc": {k: -aopc(c) for k, c in zip(orders, action_curves)},
                "random_action_aopc": [-aopc(c) for c in action_curves[len(orders) :]],
            },
        }
    episodes_.close()
    return out


@torch.no_grad()
def _action_change(episodes_: PairedEpisodes, states, masks, value) -> dict:
    """``[h, C]`` mean ``|Δ tanh μ_i|`` over the unperturbed states when entity c is replaced,
    and per entity the mean Euclidean norm of the action change."""
    actor, flat = episodes_.actor, episodes_.flat
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a = actor(flat.inputs(states))["action"]
        changes = [actor(flat.inputs(torch.where(m, value, states)))["action"] - a for m in masks]
    delta = torch.stack(changes, -1)  # [T, h, C]
    return {"matrix": delta.abs().mean(0).tolist(), "norm": delta.norm(dim=1).mean(0).tolist()}


@torch.no_grad()
def _action_deletion_curves(episodes_: PairedEpisodes, graph, states, value, orders) -> list[list[float]]:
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
                    mask = _masks(graph, [[entities[c] for c in key]])[0]
                    seen = torch.where(mask, value, states)
                    change[key] = float((actor(flat.inputs(seen))["action"] - a).norm(dim=-1).mean())
    return [[0.0] + [change[tuple(sorted(o[:k]))] for k in range(1, len(entities) + 1)] for o in orders]


def _deletion_curves(episodes_: PairedEpisodes, graph, value, seeds, base, orders) -> list[list[float]]:
    """``[G_0, …, G_C]`` for each order, every distinct prefix rolled out once."""
    entities = graph.entities
    prefixes = sorted({tuple(sorted(o[:k])) for o in orders for k in range(1, len(entities) + 1)})
    g, _ = episodes_.run(_masks(graph, [[entities[c] for c in p] for p in prefixes]),
                         value.expand(len(prefixes), -1), seeds)  # fmt: skip
    mean = {p: float(g[i].mean()) for i, p in enumerate(prefixes)}
    return [
        [float(base.mean())] + [mean[tuple(sorted(o[:k]))] for k in range(1, len(entities) + 1)]
        for o in orders
    ]


def faithfulness(
    runs,
    out,
    episodes: int = 20,
    methods=METHODS,
    references=REFERENCES,
    random_orders: int = 10,
    max_states: int = 500,
    pool: int = 64,
    agents=(),
    robot: str | None = None,
) -> dict:
    """Every done run under ``runs`` and every agent of ``agents`` trained elsewhere on ``robot``
    (:mod:`lrprl.explain.agents`), each in float64: ``faithfulness.json`` (the summary and each agent's
    own results), ``faithfulness.md`` (the report section) and the figures in ``out``."""
    from lrprl.explain.relevance import described, policies

    per_run, skipped = [], []
    found = list(policies(runs, agents, robot, skipped))
    critics = _critics_of_all(found)
    for (run_dir, actor, config, frames, about), twins in zip(found, critics):
        r = agent_faithfulness(actor.double(), config, episodes, methods, references, random_orders, max_states, pool,
                               seed=config["seed"], critics=twins)  # fmt: skip
        if per_run and (r["entities"], r["actions"]) != (per_run[0]["entities"], per_run[0]["actions"]):
            skipped.append(
                {"run_dir": str(run_dir), "reason": "different actions/entities from the first run"}
            )
            continue
        per_run.append(r | described(run_dir, config, frames, about))
    if not per_run:
        raise ValueError(f"no done run under {list(map(str, runs)) + list(agents)}: {skipped}")
    settings = {"episodes": episodes, "methods": list(methods), "references": list(references),
                "random_orders": random_orders, "max_states": max_states}  # fmt: skip
    return write(out, per_run, skipped, settings)


def _critics_of_all(found) -> list:
    """Each policy's twin critics in float64 where *every* run kept them (``critic.pt`` or a
    checkpoint), so that all agents are scored by the same methods; else ``None`` for each."""
    from lrprl.explain.relevance import load_critics
    from lrprl.runs.checkpoint import CheckpointError

    critics = []
    for source, _, _, _, about in found:
        if about:  # an agent trained elsewhere: its critics are not read
            return [None] * len(found)
        try:
            q1, q2, _ = load_critics(source)
        except (ValueError, CheckpointError):
            return [None] * len(found)
        critics.append((q1.double(), q2.double()))
    return critics


def write(out, per_run: list[dict], skipped: list[dict], settings: dict) -> dict:
    """The statistics of the agents' measurements (``per_run``) and the outputs in ``out``; also
    what regenerates them from a ``faithfulness.json``'s ``per_run`` (its measurements) alone."""
    from pathlib import Path

    from lrprl.analysis import faithfulness_report

    summary = faithfulness_report.summarise(per_run)
    summary |= {"env": per_run[0]["env"], "net": per_run[0]["net"], "skipped": skipped, "settings": settings}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    title = f"{summary['env']} {summary['net'].upper()}"
    names = faithfulness_report.figures(summary, out, title)
    (out / "faithfulness.md").write_text(
        "\n".join([f"# {title}", "", *faithfulness_report.section(summary, names)])
    )
    (out / "faithfulness.json").write_text(
        json.dumps(summary | {"per_run": per_run}, indent=1, default=float)
    )
    return summary

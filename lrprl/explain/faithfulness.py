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

import numpy as np
import torch

from lrprl.explain.attribution import CRITIC_METHODS, METHODS, attribute
from lrprl.explain.perturbation import (
    PairedEpisodes,
    action_change,
    action_deletion_curves,
    aopc,
    deletion_curves,
    masks,
    paired_drop,
)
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
    D = graph.obs_dim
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
        measured = Measured(episodes_, seeds, base[0], states, explained, reference_values[ref])
        out["references"][ref] = measured.all(
            methods, critics, [list(rng.permutation(len(entities))) for _ in range(random_orders)]
        )
    episodes_.close()
    return out


class Measured:
    """One agent's measurements against one reference ``value``: the single-entity drops, the
    action's change, every method's importance, and the deletion curves of their orders."""

    def __init__(self, episodes_: PairedEpisodes, seeds, base, states, explained, value):
        self.episodes, self.seeds, self.base, self.value = episodes_, seeds, base, value
        self.states, self.explained, self.graph = states, explained, episodes_.graph

    def all(self, methods, critics, randoms) -> dict:
        graph, value, entities = self.graph, self.value, list(self.graph.entities)
        C, D = len(entities), graph.obs_dim
        singles = masks(graph, [[e] for e in entities])
        g, _ = self.episodes.run(singles, value.expand(C, D), self.seeds)
        scores = {}
        for method in methods:
            r = attribute(method, self.episodes.actor, graph, self.explained, value, critics)
            scores[method] = {s: importance(r, s).tolist() for s in SCORES}
        return {
            "value": value.tolist(),
            "single": dict(zip(entities, [paired_drop(self.base, g[c]) for c in range(C)])),
            "action_change": action_change(self.episodes, self.states, singles, value),
            "importance": scores,
            "deletion": self.deletion(scores, randoms),
        }

    def deletion(self, scores: dict, randoms: list) -> dict:
        """The deletion curves of every method's order (most important first) and of ``randoms``."""
        entities = self.graph.entities
        orders = {
            f"{m}/{s}": list(np.argsort(-np.asarray(v[s]), kind="stable"))
            for m, v in scores.items()
            for s in SCORES
        }
        every = list(orders.values()) + randoms
        curves = deletion_curves(self.episodes, self.graph, self.value, self.seeds, self.base, every)
        action_curves = action_deletion_curves(self.episodes, self.graph, self.explained, self.value, every)
        n = len(orders)
        return {
            "orders": {k: [entities[c] for c in o] for k, o in orders.items()},
            "curves": dict(zip(orders, curves)),
            "aopc": {k: aopc(c) for k, c in zip(orders, curves)},
            "random_curves": curves[n:],
            "random_aopc": [aopc(c) for c in curves[n:]],
            "action_curves": dict(zip(orders, action_curves)),
            "action_aopc": {k: -aopc(c) for k, c in zip(orders, action_curves)},
            "random_action_aopc": [-aopc(c) for c in action_curves[n:]],
        }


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

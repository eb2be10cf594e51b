"""Algorithm 1 of the paper and the importance scores of §3 / Figure 1.

Algorithm 1: run N episodes of the deterministic policy ``a_t = μ(s_t)`` (:func:`rollout_states`);
at every step explain each action element, ``R^(i)_c += LRP(μ(s_t) ⊙ e_i)``; return
``R^(i)_c / (T × N)`` — here the mean over every visited state (episodes may end early)
(:func:`algorithm1`). Across seeds the per-seed matrices are averaged. All visited states are
explained in one batched LRP pass.

Sign convention (a real choice, docs/explanation.md): ``signed`` (default, as the authors) averages the
signed relevance and takes magnitudes only when normalising; ``abs`` averages ``|R|`` per step,
so opposite-signed contributions cannot cancel.

Scores of a relevance matrix ``R[i, c]`` (action i, entity c):

* heatmap (Figure 1):   ``H[i, c] = |R[i, c]| / max_c' |R[i, c']|``         (per action)
* entity importance:    ``I_c = |mean_i R[i, c]|``, divided by ``max_c I_c``
* joint importance:     ``J_i = |mean_c R[i, c]|``, divided by ``max_i J_i``
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from lrprl.lrp.engine import LRP

if TYPE_CHECKING:
    from lrprl.envs import EnvOptions

SIGNS = ("signed", "abs")
RELEVANCE_TOPIC = "/relevance"


class InDtype:
    """``actor`` run in its own parameters' dtype inside an env of another: its input keys cast
    to that dtype, the action it writes cast back to the env's (a float64 policy in a float32
    env). A float32 policy is the actor itself."""

    def __init__(self, actor, action_dtype: torch.dtype):
        self.actor, self.action_dtype = actor, action_dtype
        self.dtype = next(actor.parameters()).dtype

    def __call__(self, td):
        inputs = td.select(*self.actor.in_keys).apply(lambda t: t.to(self.dtype))
        return td.set("action", self.actor(inputs)["action"].to(self.action_dtype))


@torch.no_grad()
def rollout_states(options: EnvOptions, seed: int, actor, episodes: int, max_steps: int = 10**7):
    """States visited by ``episodes`` deterministic episodes, concatenated in episode order (a
    TensorDict ``[T·N]``), and the entity graph they observe.

    The episodes are those a lone env ``make_env(options, seed=seed)`` runs one after another
    (episode j from its j-th reset), run side by side: ``episodes`` copies stepped as one batched
    env (:func:`lrprl.envs.factory.batch_envs`), copy j reset from the random generator the lone
    env has before its j-th reset (a reset is the only draw these envs make), so its episode is
    episode j. One TorchRL step and one policy call per time step for all N episodes, where N
    sequential rollouts take N; an episode that ends leaves the batch (the others step on in a
    batched env of the copies still running), so no copy steps past its own episode
    (tests/test_lrp.py checks them against TorchRL's ``env.rollout``, episode by episode).

    The actor computes in its own dtype: ``actor.double()`` makes the rollout float64 arithmetic
    (the env's observations and actions stay float32), so that another CPU's kernels — another
    summation order in the matmuls, or another batch — change the actions by ~1e-16 instead of
    ~1e-7 and the episode, which a policy amplifies step by step, stays the same (lrprl.explain.relevance)."""
    from lrprl.envs.factory import batch_envs, make_gym_env

    # the gymnasium envs alone (make_env would wrap each in TorchRL; the batched env steps them)
    lone, copies = make_gym_env(options), [make_gym_env(options) for _ in range(episodes)]
    lone.reset(seed=seed)  # what make_env(seed=seed) does to it (TorchRL's set_seed)
    for env in copies:
        env.unwrapped.np_random = copy.deepcopy(lone.unwrapped.np_random)
        lone.reset()
    lone.close()
    envs = [batch_envs(copies, [options] * episodes)]  # (all kept open until the end: they share the copies)
    graph, dtype = envs[0].entity_graph, next(actor.parameters()).dtype
    policy = actor if dtype == envs[0].action_spec.dtype else InDtype(actor, envs[0].action_spec.dtype)
    rows, visited = list(range(episodes)), [[] for _ in range(episodes)]  # rows: the episode of each row
    td, steps, segment = envs[0].reset(), 0, []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        while rows and steps < max_steps:
            td, following = envs[-1].step_and_maybe_reset(policy(td))
            steps += 1
            segment.append(td)
            running = ~td["next", "done"].reshape(-1)
            if running.all() and steps < max_steps:
                td = following
                continue
            for row, states in zip(rows, torch.stack(segment, 1).unbind(0)):
                visited[row].append(states)
            segment, rows = [], [row for row, go in zip(rows, running.tolist()) if go]
            if rows and not running.all() and steps < max_steps:  # the ended episodes leave
                envs.append(batch_envs([copies[row] for row in rows], [options] * len(rows)))
                following = following[running]
            td = following
    for env in copies:
        env.close()
    return torch.cat([torch.cat(v, 0) for v in visited], 0), graph


def episode_summary(states) -> dict:
    """The episodes of :func:`rollout_states`, from its states (episodes concatenated in order,
    each ending at its ``done``): each one's return and length, and how many reached the time
    limit (``truncated``) rather than ending (a fall, a success)."""
    done = states["next", "done"].reshape(-1)
    ends = (torch.nonzero(done).flatten() + 1).tolist()
    if not ends or ends[-1] != len(done):  # (an episode cut at max_steps)
        ends.append(len(done))
    reward, truncated = states["next", "reward"].reshape(-1).double(), states["next", "truncated"].reshape(-1)
    starts = [0, *ends[:-1]]
    return {
        "episode_returns": [float(reward[a:b].sum()) for a, b in zip(starts, ends)],
        "episode_lengths": [b - a for a, b in zip(starts, ends)],
        "episodes_at_time_limit": int(sum(bool(truncated[b - 1]) for b in ends)),
    }


def average(per_step: torch.Tensor, sign: str = "signed") -> torch.Tensor:
    """Line 13: the mean over steps of ``R`` (``sign="abs"``: of ``|R|``)."""
    if sign not in SIGNS:
        raise ValueError(f"unknown sign convention {sign!r}; valid: {', '.join(SIGNS)}")
    return (per_step.abs() if sign == "abs" else per_step).mean(0)


def algorithm1(actor, graph, states, rule=None, sign: str = "signed", seed_at: str = "mean") -> torch.Tensor:
    """Algorithm 1 on the states a policy visited (``rollout_states``): the ``[h, C]`` matrix."""
    lrp = LRP(actor, graph, rule, track_absorbed=False, seed_at=seed_at)
    return average(lrp(states).entities, sign)


def _normalise(v: torch.Tensor) -> torch.Tensor:
    m = v.max()
    return v / m if m > 0 else v


def heatmap(r: torch.Tensor) -> torch.Tensor:
    """Figure 1: ``|R|`` normalised per action (row) by its maximum."""
    a = r.abs()
    return a / a.amax(-1, keepdim=True).clamp_min(torch.finfo(a.dtype).tiny)


def entity_importance(r: torch.Tensor) -> torch.Tensor:
    return _normalise(r.mean(0).abs())


def joint_importance(r: torch.Tensor) -> torch.Tensor:
    return _normalise(r.mean(1).abs())


def scores(r: torch.Tensor) -> dict[str, list]:
    """The normalised views of a relevance matrix, as lists (JSON-ready)."""
    return {
        "heatmap": heatmap(r).tolist(),
        "entity_importance": entity_importance(r).tolist(),
        "joint_importance": joint_importance(r).tolist(),
    }


def relevance_message(r: torch.Tensor, frame: int, actions, entities, **extra) -> dict:
    """A ``/relevance`` MCAP message: the flattened matrix, its shape and names, the importances."""
    return {
        "frame": frame,
        "relevance": r.reshape(-1).tolist(),
        "shape": list(r.shape),
        "actions": list(actions),
        "entities": list(entities),
        "entity_importance": entity_importance(r).tolist(),
        "joint_importance": joint_importance(r).tolist(),
        **extra,
    }

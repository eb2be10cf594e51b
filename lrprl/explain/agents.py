"""Agents trained elsewhere, explained like lrprl's own: a Stable-Baselines3 model zip, or a PyTorch
module named by import path, on a robot of the registry.

``load_agent(spec, env)`` returns ``(actor, config)`` as :func:`lrprl.explain.relevance.load_policy` does for
a run: ``actor`` a TorchRL ``TensorDictSequential`` that reads ``observation`` (the robot's flat
observation, its layout from the registry: ``lrprl.envs.entities``), writes the explained mean
``loc`` and the deterministic ``action``; ``config`` the run config of a standard setting on
``env``. What is explained is the **pre-squash mean** — as the paper explains its own agents:

==============================  ================================================  ============
agent                           explained ``loc``                                 action
==============================  ================================================  ============
SB3 SAC                         ``actor.mu(actor.latent_pi(flatten(s)))``         ``tanh(loc)``
SB3 TD3                         ``actor.mu`` without its final ``Tanh``           ``tanh(loc)``
SB3 PPO (Gaussian)              ``action_net(mlp_extractor.policy_net(s))``       ``clip(loc)``
``package.module:factory``      ``factory()(s)`` (an ``nn.Module``: obs → mean)   ``tanh(loc)``
==============================  ================================================  ============

(SB3 maps actions from [-1, 1] to the env's bounds; the registry robots' bounds are [-1, 1].)
An SB3 model is read with SB3's own loader (the extra ``lrprl[sb3]``); observation
normalisation kept outside the model (a ``VecNormalize``) is not part of it. A policy whose
observation or action size does not fit the robot is refused in one line naming both sizes.
"""

from __future__ import annotations

import importlib
import zipfile
from functools import partial
from pathlib import Path

SB3_ALGORITHMS = (
    "sac",
    "td3",
    "ppo",
)  # (this module loads torch only to load an agent: the checks come first)


def check_spec(spec: str) -> None:
    """Without torch: a ``ValueError`` for an agent that is neither an existing ``.zip`` nor a
    ``package.module:factory`` import path."""
    if spec.endswith(".zip"):
        if not Path(spec).is_file():
            raise ValueError(f"agent {spec}: no such file")
        if not zipfile.is_zipfile(spec):
            raise ValueError(f"agent {spec}: not a zip file (a Stable-Baselines3 model.zip?)")
    elif spec.count(":") != 1 or not all(spec.split(":")):
        raise ValueError(
            f"agent {spec!r}: give a Stable-Baselines3 model .zip or a PyTorch module as package.module:factory"
        )


def check_agents(agents, env: str | None) -> None:
    """Without torch: every agent spec (:func:`check_spec`), and a robot named for them."""
    if not agents:
        return
    if not env:
        raise ValueError("agents=[...] need the robot they act on: robot=<name> (e.g. robot=walker2d)")
    for spec in agents:
        check_spec(spec)


def load_agent(spec: str, env: str, include_rootx: bool = False):
    """``(actor, config, info)`` of an agent from elsewhere (module docstring); ``info`` says
    what it is (``kind``) and what is explained."""
    import torch
    from omegaconf import OmegaConf
    from tensordict.nn import TensorDictModule, TensorDictSequential

    from lrprl.envs import EnvOptions
    from lrprl.runs.config import TrainConfig
    from lrprl.runs.run import plain_config

    check_spec(spec)
    graph = EnvOptions(env, include_rootx=include_rootx).graph
    if spec.endswith(".zip"):
        net, squash, kind, sizes = _sb3(spec)
    else:
        net, squash, kind, sizes = _imported(spec, graph.obs_dim)
    want = (graph.obs_dim, len(graph.action_names))
    if sizes != want:
        raise ValueError(
            f"agent {spec} does not fit {env}: its observation/action sizes are {sizes[0]}/{sizes[1]}, "
            f"{env}'s are {want[0]}/{want[1]}"
        )
    action = torch.tanh if squash == "tanh" else partial(torch.clamp, min=-1.0, max=1.0)
    actor = TensorDictSequential(
        TensorDictModule(net, in_keys=["observation"], out_keys=["loc"]),
        TensorDictModule(action, in_keys=["loc"], out_keys=["action"]),
    )
    config = plain_config(OmegaConf.structured(TrainConfig)) | {"seed": 0}
    config["env"] |= {"name": env, "include_rootx": include_rootx}
    config["net"] |= {"kind": "mlp"}
    return actor.eval(), config, {"kind": kind, "explained": "pre-squash mean", "action": squash}


def _sb3(path: str):
    """``(mean network, squash, kind, (obs size, action size))`` of an SB3 model zip."""
    try:
        import stable_baselines3 as sb3
        from stable_baselines3.common.save_util import load_from_zip_file
    except ImportError:
        raise ValueError(
            f"agent {path}: reading Stable-Baselines3 models needs stable-baselines3 (the extra lrprl[sb3]: pip install '.[sb3]')"
        ) from None
    try:
        data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    except Exception as e:  # SB3 raises what its unzip and unpickling raise
        raise ValueError(f"agent {path}: not a Stable-Baselines3 model ({type(e).__name__}: {e})") from None
    policy_class = (data or {}).get("policy_class")
    if policy_class is None:
        raise ValueError(f"agent {path}: not a Stable-Baselines3 model (no model data in the zip)")
    # SAC's and TD3's policies live in their algorithm's package; PPO's is the common ActorCriticPolicy
    kind = {
        "stable_baselines3.sac.policies": "sac",
        "stable_baselines3.td3.policies": "td3",
        "stable_baselines3.common.policies": "ppo",
    }.get(getattr(policy_class, "__module__", ""))
    if kind is None or (kind == "ppo" and policy_class.__name__ != "ActorCriticPolicy"):
        raise ValueError(
            f"agent {path}: a Stable-Baselines3 model with policy {getattr(policy_class, '__name__', 'unknown')}; "
            f"lrprl explains {', '.join(a.upper() for a in SB3_ALGORITHMS)} with MLP policies (Box observations and actions)"
        )
    model = getattr(sb3, kind.upper()).load(path, device="cpu")
    policy = model.policy
    obs, act = model.observation_space.shape, model.action_space.shape
    if len(obs) != 1 or len(act) != 1:
        raise ValueError(
            f"agent {path}: observation shape {obs}, action shape {act}; lrprl explains flat Box spaces"
        )
    net, squash = _mean_network(path, kind, policy)
    return net.float(), squash, f"sb3-{kind}", (obs[0], act[0])


def _mean_network(path: str, kind: str, policy):
    """The pre-squash mean of an SB3 policy of ``kind`` and its squash (``tanh`` | ``clip``)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from torch import nn

    extractor = policy.actor.features_extractor if kind in ("sac", "td3") else policy.pi_features_extractor
    if not isinstance(extractor, FlattenExtractor):  # (of a flat Box observation: the identity, left out)
        raise ValueError(
            f"agent {path}: features extractor {type(extractor).__name__}; lrprl explains MLP policies"
        )
    if kind == "sac":
        net, squash = nn.Sequential(policy.actor.latent_pi, policy.actor.mu), "tanh"
    elif kind == "td3":
        layers = list(policy.actor.mu)
        if not layers or not isinstance(layers[-1], nn.Tanh):
            raise ValueError(f"agent {path}: a TD3 actor that does not end in Tanh")
        net, squash = nn.Sequential(*layers[:-1]), "tanh"
    else:
        if getattr(policy, "squash_output", False) or not hasattr(policy, "action_net"):
            raise ValueError(f"agent {path}: a PPO policy without a Gaussian mean (action_net)")
        net, squash = nn.Sequential(policy.mlp_extractor.policy_net, policy.action_net), "clip"
    return net, squash


def _imported(spec: str, obs_dim: int):
    """``(module, "tanh", "torch", sizes)`` of ``package.module:factory``: ``factory()`` returns an
    ``nn.Module`` mapping a flat observation ``[B, D]`` to the action mean ``[B, A]``."""
    import torch
    from torch import nn

    module_name, factory_name = spec.split(":")
    try:
        factory = getattr(importlib.import_module(module_name), factory_name)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"agent {spec}: cannot import it ({type(e).__name__}: {e})") from None
    net = factory()
    if not isinstance(net, nn.Module):
        raise ValueError(f"agent {spec}: {factory_name}() returned {type(net).__name__}, not an nn.Module")
    first = next((m for m in net.modules() if isinstance(m, nn.Linear)), None)
    obs = first.in_features if first is not None else obs_dim
    if obs != obs_dim:
        return net, "tanh", "torch", (obs, None)
    with torch.no_grad():
        out = net(torch.zeros(1, obs_dim, dtype=next(net.parameters()).dtype))
    out = out[0] if isinstance(out, tuple | list) else out
    return net, "tanh", "torch", (obs, out.shape[-1])

"""The ``${lrprl.*}`` resolvers the files in ``conf/`` use: where a run lives, and the sweepers'
lists of settings and seeds, and the memory a scheduler gives a job. Each returns a value Hydra
interpolates."""

from __future__ import annotations

from lrprl.envs.setting import all_settings as settings_of
from lrprl.runs.run import run_path_of


def _plain(value):
    """Resolvers receive enum fields as enums."""
    return getattr(value, "name", value)


def run_dir(layout: str = "", *, _root_) -> str:
    """``${lrprl.run_dir:}``: the job's run directory inside ``runs/`` or a sweep,
    :func:`lrprl.runs.run.run_path_of` of the config being composed; ``${lrprl.run_dir:adaptation}``
    puts ``adapted/`` or ``scratch/`` first (by ``init_from``)."""
    from omegaconf import OmegaConf

    if layout not in ("", "adaptation"):
        raise ValueError(f"lrprl.run_dir: unknown layout {layout!r}; valid: '' or adaptation")
    config = {
        "env": {"name": _plain(_root_.env.name)},
        "net": {"kind": _plain(_root_.net.kind)},
        "ablation": OmegaConf.to_container(_root_.ablation, resolve=True, enum_to_str=True),
        "setting": _root_.setting,
        "seed": _root_.seed,
        "init_from": _root_.get("init_from"),
    }
    return run_path_of(config, origin=layout == "adaptation")


def all_settings(env: str, kinds: str = "standard+occlude+block") -> str:
    """``standard,occlude:<e1>,…,block:<j1>,…`` for a sweeper: every setting of ``env``'s robot
    whose kind is in ``kinds`` (``+``-separated; e.g. ``block`` for the adaptation sweeps)."""
    from lrprl.envs.entities import entity_graph

    wanted = kinds.split("+")
    return ",".join(str(s) for s in settings_of(entity_graph(env)) if s.kind in wanted)


def setting_packs(env: str, net: str = "mlp") -> str:
    """Every setting of ``env``'s robot (as :func:`all_settings`) in packs that one ensemble can
    stack, for a sweeper over ``ensemble.settings``: ``[standard,block:…],[occlude:…],…``."""
    from lrprl.envs.entities import entity_graph
    from lrprl.envs.setting import packs

    return ",".join("[" + ",".join(map(str, pack)) + "]" for pack in packs(entity_graph(env), _plain(net)))


def seed_starts(n_seeds: int, size: int) -> str:
    """The sweeper's ``seed`` values for ``n_seeds`` seeds packed into ensembles of ``size``:
    ``range(0, n_seeds, size)`` (each job trains seeds s … s+size−1)."""
    if size < 1 or n_seeds % size:
        divisors = [d for d in range(1, n_seeds + 1) if n_seeds % d == 0]
        raise ValueError(
            f"ensemble.size={size} does not divide the sweep's {n_seeds} seeds; valid: {', '.join(map(str, divisors))}"
        )
    return f"range(0,{n_seeds},{size})"


def job_mem_gb(base_gb: float = 2.0, per_run_gb: float = 0.25, *, _root_) -> int:
    """``${lrprl.job_mem_gb:}``: the memory a scheduler should give the job being composed
    (:func:`lrprl.runs.resources.job_mem_gb`: its runs' replay buffers and a base), from the
    groups it reads (env, net, sac, ensemble: the config is still being composed)."""
    from omegaconf import OmegaConf

    from lrprl.runs.resources import job_mem_gb as mem

    keys = ("env", "net", "sac", "ensemble")
    config = {k: OmegaConf.to_container(_root_[k], resolve=True, enum_to_str=True) for k in keys}
    return mem(config, float(base_gb), float(per_run_gb))


def register_resolvers() -> None:
    from omegaconf import OmegaConf

    OmegaConf.register_new_resolver("lrprl.run_dir", run_dir, replace=True)
    OmegaConf.register_new_resolver("lrprl.all_settings", all_settings, replace=True)
    OmegaConf.register_new_resolver("lrprl.seed_starts", seed_starts, replace=True)
    OmegaConf.register_new_resolver("lrprl.setting_packs", setting_packs, replace=True)
    OmegaConf.register_new_resolver("lrprl.job_mem_gb", job_mem_gb, replace=True)

"""Hydra structured configs: the schema every ``conf/`` file and command-line override is checked against.

The groups mirror the code: ``env`` (lrprl.envs), ``net`` (lrprl.nets), ``ablation``
(lrprl.envs.setting, lrprl.envs.transforms: occlusion / blocking), ``sac`` (lrprl.sac), ``budget``
(run lengths), ``explain`` (lrprl.lrp, for relevance logged during training).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from enum import Enum


class NetKind(Enum):
    gn = "gn"
    mlp = "mlp"


class GNBlockKind(Enum):
    simplified = "simplified"  # the paper's: φe(e), φv([v, ρin, ρout])
    full = "full"  # Battaglia et al.'s: φe([e, v_s, v_r, u]), φv([v, ρin, ρout, u])


class AblationKind(Enum):
    standard = "standard"
    occlude = "occlude"
    block = "block"


class BlockMode(Enum):
    lock = "lock"  # locked at the reset angle
    lock_at_zero = "lock_at_zero"  # locked at q = 0 (the authors' code)
    zero_torque = "zero_torque"


@dataclass
class EnvConfig:
    # a robot of the registry (lrprl.envs.robots: walker2d, fetch_reach, hopper, half_cheetah, ant),
    # by name or gymnasium id, or the id of any gymnasium MuJoCo env (module:Env-v0 imports module)
    name: str = "fetch_reach"
    max_episode_steps: int | None = None  # None: the env's own limit (Walker2d 1000, FetchReach 50)
    gravity_compensation: bool = False  # fetch_reach only
    include_rootx: bool = (
        False  # locomotion robots: observe the root's absolute x (Walker2d: the authors' 18 dims)
    )


@dataclass
class NetConfig:
    kind: NetKind = NetKind.gn
    gn_hidden: list[int] = field(default_factory=lambda: [256, 128])  # one width per GN block
    mlp_hidden: list[int] = field(default_factory=lambda: [256, 256])
    # the GN's variants (lrprl.nets.gn.GraphNetwork); the defaults are the paper's network
    gn_block: GNBlockKind = GNBlockKind.simplified
    # global: actions from the pooled globals (the paper's; invariant); joint: each action from its
    # joint's edge, end nodes and the pooled globals (equivariant)
    gn_readout: str = "global"
    gn_identity: bool = False  # a one-hot identity per edge (entity) in its features
    critic: NetKind | None = None  # null: the actor's kind; mlp: a GN actor with the MLP critic


@dataclass
class AblationConfig:
    kind: AblationKind = AblationKind.standard
    entities: list[str] = field(default_factory=list)  # occlude: entity names
    joints: list[str] = field(default_factory=list)  # block: joint names
    mode: BlockMode = BlockMode.lock


class Precision(Enum):
    fp32 = "fp32"
    bf16 = "bf16"  # autocast of the networks' matmuls (lrprl.sac.member_axis.autocast)


@dataclass
class SACConfig:
    gamma: float = 0.99
    tau: float = 0.005
    lr: float = 3e-4
    batch_size: int = 256
    buffer_size: int = 1_000_000
    utd: float = 1.0  # gradient updates per environment frame
    alpha_init: float = 1.0
    # SAC's entropy target; null = -|A| (SAC's default). The authors' -|A| in their ±0.5 action
    # units is -|A|(1 - ln 2) in ours (±1): -2.15 for FetchReachJoint
    target_entropy: float | None = None
    precision: Precision = Precision.fp32


@dataclass
class EnsembleConfig:
    # K: the job of seed s trains seeds s … s+K−1 together in one process (lrprl.sac.loop), each
    # member its own run directory <setting>/seed<k>; 1 = one run per process
    size: int = 1
    # settings trained together by one job, each x `size` seeds (their networks must have one
    # shape: ${lrprl.setting_packs:...} groups them so); empty = the job's `setting` alone
    settings: list[str] = field(default_factory=list)


@dataclass
class BudgetConfig:
    total_frames: int = 20_000
    init_random_frames: int = 2_000
    frames_per_batch: int = 50
    eval_every: int = 2_000  # 0: no evaluation
    eval_episodes: int = 10
    checkpoint_every: int = 5_000
    final_k: int = 3  # final performance = mean eval return over the last K evaluations


class RuleName(Enum):
    epsilon = "epsilon"
    alphabeta = "alphabeta"
    zplus = "zplus"


class Sign(Enum):
    signed = "signed"
    abs = "abs"


class SeedNorm(Enum):
    none = "none"  # the seeds' raw matrices averaged (the paper's pooling)
    max = "max"  # each seed's matrix scaled to max |R| = 1 first: every seed weighs the same


class SeedAt(Enum):
    mean = "mean"  # the pre-tanh mean μ (the authors' code)
    action = "action"  # the executed action tanh(μ) (Algorithm 1's a_t)


@dataclass
class RuleConfig:
    name: RuleName = RuleName.epsilon
    epsilon: float = 1e-9  # ε → 0 is LRP-0 (the authors' ≈1e-16)
    alpha: float = 2.0  # αβ-rule, α − β = 1
    beta: float = 1.0
    bias: str = "absorb"  # absorb | spread


@dataclass
class TrainingExplainConfig:
    """LRP of the eval episodes at every evaluation (``explain_during_training=true``)."""

    rule: RuleConfig = field(default_factory=RuleConfig)
    sign: Sign = Sign.signed
    seed_at: SeedAt = SeedAt.mean


@dataclass
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    net: NetConfig = field(default_factory=NetConfig)
    ablation: AblationConfig = field(default_factory=AblationConfig)
    # the sweepable form of an ablation: standard | occlude:<entity> | block:<joint> ('' = use ablation)
    setting: str = ""
    sac: SACConfig = field(default_factory=SACConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    seed: int = 0
    device: str = "auto"  # auto (CUDA where present) | cpu | cuda | cuda:N
    torch_threads: int = 0  # 0: leave torch's default
    progress: bool = True
    explain_during_training: bool = False  # LRP of the eval episodes at every evaluation → /relevance
    explain: TrainingExplainConfig = field(default_factory=TrainingExplainConfig)
    # fault adaptation: start from a trained run's actor, critics and temperature (a run directory,
    # or a sweep directory holding <env>/<net>/standard/seed<seed>); null = from scratch
    init_from: str | None = None
    init_buffer: str = "empty"  # empty (the old transitions follow the old dynamics) | keep
    ensemble: EnsembleConfig = field(default_factory=EnsembleConfig)
    sweep_name: str = "default"  # multiruns land in multirun/<sweep_name>/ (fixed, so a re-run resumes)


def member_configs(config: dict) -> list[dict]:
    """The runs a job trains, each as the config it has when trained alone: every setting of
    ``ensemble.settings`` (else the job's own ``setting``) x seeds ``seed … seed + size − 1``."""
    ensemble = config.get("ensemble") or {}
    settings = list(ensemble.get("settings") or [])
    seeds = range(config["seed"], config["seed"] + ensemble.get("size", 1))
    if not settings:
        return [member_config(config, s) for s in seeds]
    if config.get("setting") != settings[0]:
        raise ValueError(
            f"setting={config.get('setting')!r} must be ensemble.settings' first, {settings[0]!r} "
            "(it names the job's directory); e.g. setting='${ensemble.settings.0}'"
        )
    return [member_config(config, (st, s)) for st in settings for s in seeds]


def member_config(config: dict, key) -> dict:
    """One run's config of a job's: ``key`` is its seed, or ``(setting, seed)`` in a pack."""
    setting, seed = key if isinstance(key, tuple) else (config.get("setting", ""), key)
    return copy.deepcopy(config) | {"setting": setting, "seed": seed}  # (no nested dict shared by two runs)

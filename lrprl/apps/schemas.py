"""The schemas of the analysis apps (``lrprl-explain``, ``lrprl-faithfulness``, ``lrprl-report``,
``lrprl-video``), mirrored by ``conf/explain.yaml``, ``conf/faithfulness.yaml``, ``conf/report.yaml``
and ``conf/video.yaml``; the training
schema is :mod:`lrprl.runs.config`'s."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from lrprl.runs.config import RuleConfig, SeedAt, SeedNorm, Sign


@dataclass
class ExplainConfig:
    runs: list[str] = field(default_factory=list)  # run directories and/or sweep directories
    # agents trained elsewhere (lrprl.explain.agents): Stable-Baselines3 model .zip files and/or PyTorch
    # modules as package.module:factory, on the robot `robot`
    agents: list[str] = field(default_factory=list)
    robot: str | None = None  # the robot of `agents` (a registry name or gymnasium id)
    episodes: int = 20  # per run (paper: 10 seeds × 20 episodes)
    rule: RuleConfig = field(default_factory=RuleConfig)
    sign: Sign = Sign.signed
    seed_at: SeedAt = SeedAt.mean  # where relevance starts: mean | action
    # how the seeds' matrices are pooled: none (raw mean, the paper's) | max (each seed scaled to
    # max |R| = 1 first, so a seed whose relevance is larger does not dominate)
    seed_norm: SeedNorm = SeedNorm.none
    out: str | None = None  # default: <the single run or sweep>/explain
    log_to_runs: bool = True  # add the result to each run's run.mcap (/relevance)
    training: bool = True  # also plot importance over training from /relevance logged while training
    torch_threads: int = 0


class Method(Enum):
    """The attribution methods of :mod:`lrprl.explain.attribution` (its ``METHODS``, in that order)."""

    lrp_epsilon = "lrp_epsilon"
    lrp_alphabeta = "lrp_alphabeta"
    lrp_zplus = "lrp_zplus"
    lrp_reference = "lrp_reference"
    gradient_x_input = "gradient_x_input"
    saliency = "saliency"
    integrated_gradients = "integrated_gradients"
    deeplift = "deeplift"
    shapley_sampling = "shapley_sampling"


class Reference(Enum):
    zero = "zero"  # what LRP-0 measures against
    mean = "mean"  # the entity's mean over the agent's own visited states


@dataclass
class FaithfulnessConfig:
    runs: list[str] = field(default_factory=list)  # trained run directories and/or sweep directories
    agents: list[str] = field(default_factory=list)  # agents trained elsewhere (as lrprl-explain's)
    robot: str | None = None  # the robot of `agents`
    episodes: int = 20  # paired episodes per condition and agent
    references: list[Reference] = field(default_factory=lambda: list(Reference))
    methods: list[Method] = field(default_factory=lambda: list(Method))
    random_orders: int = 10  # random deletion orders per agent and reference
    max_states: int = 500  # states each method explains (an even subsample of the agent's episodes)
    pool: int = 64  # envs stepped together
    out: str | None = None  # default: <the first run or sweep>/faithfulness
    torch_threads: int = 0


def faithfulness_dir(out, runs, agents=()) -> str:
    """Where lrprl-faithfulness writes: ``out``, else ``<first run or sweep>/faithfulness``, else
    beside the first agent's zip (``<dir>/<name>-faithfulness``)."""
    if out:
        return str(out)
    if runs:
        return f"{runs[0]}/faithfulness"
    if agents and str(agents[0]).endswith(".zip"):
        return str(agents[0]).removesuffix(".zip") + "-faithfulness"
    raise ValueError(
        "lrprl-faithfulness needs runs=[DIR,...] or agents=[...] robot=ROBOT; usage: lrprl-faithfulness runs=[DIR,...] "
        "(run or sweep directories) [episodes=20] [out=DIR], or agents=[model.zip | package.module:factory] robot=walker2d"
    )


@dataclass
class VideoConfig:
    run: str | None = None  # a trained run directory
    agent: str | None = None  # or an agent trained elsewhere (lrprl-explain's agents=), on `robot`
    robot: str | None = None
    action: str = "all"  # colour by one action's relevance, or all = the sum of |R| over actions
    out: str | None = None  # default: <run>/video (an agent's zip: <dir>/<name>-video)
    height: int = 240
    width: int = 320
    fps: int = 20
    gif_steps: int | None = (
        None  # the GIF (and still.png) from the episode's first gif_steps steps (null: all)
    )
    gif_every: int = 1  # every gif_every-th of those steps, at the MP4's pace (a smaller GIF)
    rule: RuleConfig = field(default_factory=RuleConfig)
    seed_at: SeedAt = SeedAt.mean


class Test(Enum):
    welch = "welch"
    student_curves = "student_curves"


class Correction(Enum):
    holm = "holm"  # Holm's step-down: the family-wise error rate
    bh = "bh"  # Benjamini–Hochberg: the false discovery rate
    none = "none"


@dataclass
class ReportConfig:
    sweeps: list[str] = field(default_factory=list)
    relevance: str | None = None
    test: Test = Test.welch
    correction: Correction = Correction.holm  # of each family of p-values
    alpha: float = 0.05  # significance level of the adjusted p-values and of the seeds-needed figure
    faithfulness: list[str] = field(
        default_factory=list
    )  # lrprl-faithfulness faithfulness.json files: their sections
    out: str | None = None


def report_dir(out, sweeps) -> str:
    if out:
        return str(out)
    if sweeps:
        return f"{sweeps[0]}/report"
    raise ValueError(
        "no sweep given; usage: lrprl-report sweeps=[DIR,...] [relevance=FILE] [test=welch] [out=DIR]"
    )


def explain_dir(out, runs, agents=()) -> str:
    """Where lrprl-explain writes: ``out``, else ``<first run or sweep>/explain``, else beside the
    first agent's zip (``<dir>/<name>-explain``)."""
    if out:
        return str(out)
    if runs:
        return f"{runs[0]}/explain"
    if agents and str(agents[0]).endswith(".zip"):
        return str(agents[0]).removesuffix(".zip") + "-explain"
    raise ValueError(
        "lrprl-explain needs runs=[DIR,...] or agents=[...] robot=ROBOT out=DIR; usage: lrprl-explain runs=[DIR,...] "
        "(run or sweep directories) [episodes=20] [out=DIR], or agents=[model.zip | package.module:factory] robot=walker2d"
    )

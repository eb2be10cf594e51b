"""Layer-wise Relevance Propagation: rules, the hook core, the engine, Algorithm 1."""

from lrprl.lrp.algorithm import algorithm1, average, entity_importance, heatmap, joint_importance
from lrprl.lrp.engine import LRP, Explanation
from lrprl.lrp.hooks import Recorder, Replayed
from lrprl.lrp.rules import AlphaBeta, Epsilon, ZPlus, make_rule

__all__ = [
    "LRP",
    "AlphaBeta",
    "Epsilon",
    "Explanation",
    "Replayed",
    "Recorder",
    "ZPlus",
    "algorithm1",
    "average",
    "entity_importance",
    "heatmap",
    "joint_importance",
    "make_rule",
]

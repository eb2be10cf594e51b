"""Function approximators: the GN block and the SAC actor/critic builders."""

from lrprl.nets.builders import build_actor_critic
from lrprl.nets.gn import GNBlock, GraphNetwork, MeanAggregation

__all__ = ["GNBlock", "GraphNetwork", "MeanAggregation", "build_actor_critic"]

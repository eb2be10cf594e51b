"""lrprl: explain robot policies with graph-network SAC and Layer-wise Relevance Propagation."""

__version__ = "0.3.0"

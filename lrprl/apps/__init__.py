"""Command-line apps: lrprl-train, lrprl-explain, lrprl-report (Hydra) and lrprl-inspect."""

"""Command-line apps: lrprl-train (Hydra), lrprl-inspect."""

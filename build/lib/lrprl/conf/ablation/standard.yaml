kind: standard   # no ablation: the paper's standard agent

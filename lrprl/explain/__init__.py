"""The explain phase: trained policies → relevance, videos and faithfulness. One job a module:

* :mod:`~lrprl.explain.relevance` — the policies to explain (done runs, agents trained elsewhere),
  their episodes, Algorithm 1 over them, seeds aggregated (``relevance.json``, the heatmap);
* :mod:`~lrprl.explain.agents` — Stable-Baselines3 zips and PyTorch modules as lrprl policies;
* :mod:`~lrprl.explain.attribution` — LRP beside captum's methods, and the critic's predictors;
* :mod:`~lrprl.explain.faithfulness` — test-time faithfulness: perturbed entities, paired episodes;
* :mod:`~lrprl.explain.render` and :mod:`~lrprl.explain.render_outputs` — relevance on the robot.

The propagation itself is :mod:`lrprl.lrp`'s; this layer runs it on episodes and writes files.
"""

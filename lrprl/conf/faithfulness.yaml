# lrprl-faithfulness: is the explanation true to the agent? Test-time perturbation of trained
# agents, attribution methods side by side, deletion curves. Schema: lrprl/apps/schemas.py
# (FaithfulnessConfig); the method: lrprl/explain/faithfulness.py.
#   lrprl-faithfulness runs=[docs/results/fetch_reach_recipe/gn]
#   lrprl-faithfulness runs=[multirun/x] references=[mean] methods=[lrp_epsilon,integrated_gradients]
defaults:
  - faithfulness_schema
  - override hydra/job_logging: stdout   # no log file: lrprl writes only into `out`
  - _self_

runs: []
episodes: 20
references: [zero, mean]
methods: [lrp_epsilon, lrp_alphabeta, lrp_zplus, lrp_reference, gradient_x_input, saliency, integrated_gradients, deeplift, shapley_sampling]
random_orders: 10
max_states: 500
pool: 64
out: null

hydra:   # lrprl writes only into `out`: nothing is created before the inputs are checked
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

# lrprl-video: one episode of a trained run, each entity coloured by its LRP relevance at each step.
# Schema: lrprl/apps/schemas.py (VideoConfig).
#   lrprl-video run=runs/fetch_reach/gn/standard/seed0                 # -> <run>/video/episode.mp4, .gif, timeline.png, episode.mcap
#   lrprl-video run=runs/walker2d/gn/standard/seed0 action=foot out=foot_video
defaults:
  - video_schema
  - override hydra/job_logging: stdout   # no log file: lrprl writes only into `out`
  - _self_

run: null
action: all      # all (Σ over actions of |R|) | an action's name
out: null        # default: <run>/video
gif_steps: null  # the GIF and still.png from the first N steps (null: the whole episode; the MP4 has all)
gif_every: 1     # every k-th of those steps, at the MP4's pace (a GIF small enough for a README)
seed_at: mean    # relevance starts at the mean μ (authors) | action

hydra:   # lrprl writes only into `out`: nothing is created before the inputs are checked
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

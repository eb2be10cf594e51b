# Tests and quick checks: a few hundred frames.
total_frames: 400
init_random_frames: 200
frames_per_batch: 50
eval_every: 200
eval_episodes: 2
checkpoint_every: 200
final_k: 2

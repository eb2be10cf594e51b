# make run: a few minutes for the whole pipeline on 2 cores.
total_frames: 2000
init_random_frames: 500
frames_per_batch: 50
eval_every: 500
eval_episodes: 5
checkpoint_every: 1000
final_k: 2

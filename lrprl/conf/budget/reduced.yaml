# A laptop-sized run: enough for FetchReachJoint to rise above random, not to converge.
total_frames: 20000
init_random_frames: 2000
frames_per_batch: 50
eval_every: 2000
eval_episodes: 10
checkpoint_every: 5000
final_k: 3

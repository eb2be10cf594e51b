# The authors' scale (FetchReach 1.5M frames; 10k random start frames; 10 evaluation episodes).
total_frames: 1500000
init_random_frames: 10000
frames_per_batch: 1000
eval_every: 10000
eval_episodes: 10
checkpoint_every: 50000
final_k: 10

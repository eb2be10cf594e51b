# Walker2d at full scale: 1M frames (our choice; the paper does not state it), 10k random frames.
total_frames: 1000000
init_random_frames: 10000
frames_per_batch: 1000
eval_every: 10000
eval_episodes: 10
checkpoint_every: 50000
final_k: 10

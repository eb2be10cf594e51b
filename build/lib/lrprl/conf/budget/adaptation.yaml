# Fault adaptation at cluster scale (our choice; the paper names the use, not a budget):
# 300k frames of training on under the fault, evaluated every 10k (budget=reduced for a laptop).
total_frames: 300000
init_random_frames: 10000
frames_per_batch: 1000
eval_every: 10000
eval_episodes: 10
checkpoint_every: 50000
final_k: 5

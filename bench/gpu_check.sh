#!/usr/bin/env bash
# A short GPU check of seed ensembles (a few minutes): the update benchmark with K = 1 and 30
# members on the GPU, then the CPU baseline in the same script, then one ensemble trained end to
# end with device=cuda (envs on the CPU, networks on the GPU).
#   bash bench/gpu_check.sh            (from the repository root, after make install)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
$PY -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name())"
echo "== GPU: per-agent updates/s"
$PY bench/ensemble_throughput.py --device cuda --sizes 1 30 --nets mlp mlp64 gn --updates 20 --repeats 3
echo "== CPU baseline, same script"
$PY bench/ensemble_throughput.py --device cpu --sizes 1 --nets mlp mlp64 gn --updates 10 --repeats 3
echo "== end to end: an ensemble of 30 MLP agents, 3000 frames each, on CUDA"
out=$(mktemp -d)
start=$SECONDS
.venv/bin/lrprl-train env=walker2d net=mlp ensemble.size=30 device=cuda progress=false \
  budget=smoke budget.total_frames=3000 budget.init_random_frames=1000 budget.eval_every=1500 \
  hydra.run.dir="$out/seed0" 2>&1 | grep -E "^(done|diverged|failed)" | tail -3
echo "30 x 3000 agent-frames in $((SECONDS - start)) s"

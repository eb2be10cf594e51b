#!/usr/bin/env bash
# The GPU check: what lrprl's SAC costs on one GPU, in the few minutes a GPU machine is lent
# (≤ 8 min wall on an H100 with 16 cores), from the offline bundle (make gpu-bundle), with the
# machine's own Python and torch. On your own GPU machine it is the same script.
#
#   bash bench/gpu_check.sh [--device cuda|cpu] [--bundle gpu-bundle|none] [--out gpu_check.txt]
#
# 1. installs the bundle's wheels into a temporary target (pip --no-index --no-deps), lrprl from
#    this working tree (PYTHONPATH); nothing is fetched;
# 2. per-agent SAC updates/s (the training loop's update step, batch 256) for MLP 256-256, MLP
#    64-64 and GN 256/128 at K = 1, 10, 30 members, fp32 and bf16 autocast, on the device;
# 3. the same script on the machine's CPU cores: the baseline;
# 4. end to end, `lrprl-train` with device=<device> (envs step on the CPU, networks on the device):
#    a Walker2d ensemble of 30 MLP agents and one of 10 GN agents;
# 5. from those rates, the cost of the paper's sweeps on one such machine.
# Everything it prints also goes to --out (default: $OUT/gpu_check.txt where $OUT is set).
# --device cpu runs a smaller version of the same steps (how it is tested without a GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
DEVICE=cuda BUNDLE=gpu-bundle OUTFILE="${OUT:-.}/gpu_check.txt"
while [ $# -gt 0 ]; do
  case "$1" in
    --device) DEVICE=$2; shift 2 ;;
    --bundle) BUNDLE=$2; shift 2 ;;
    --out) OUTFILE=$2; shift 2 ;;
    *) echo "usage: bash bench/gpu_check.sh [--device cuda|cpu] [--bundle DIR] [--out FILE]" >&2; exit 2 ;;
  esac
done
PY=${PY:-python3}
exec > >(tee "$OUTFILE") 2>&1
start=$SECONDS
export MUJOCO_GL=disable RL_LOGGING_LEVEL=WARNING PYTHONWARNINGS=ignore::DeprecationWarning
if [ "$BUNDLE" != none ]; then  # --bundle none: lrprl and its packages are installed in $PY's environment
  ls "$BUNDLE"/*.whl > /dev/null 2>&1 || { echo "no wheels in $BUNDLE/: run make gpu-bundle first"; exit 1; }
  target=$(mktemp -d)
  trap 'rm -rf "$target"' EXIT
  $PY -m pip install -q --no-index --no-deps --target "$target" "$BUNDLE"/*.whl 2>&1 | grep -v "^WARNING: Location" || true
  export PYTHONPATH="$target:$PWD"
fi
echo "== bundle installed in $((SECONDS - start)) s; $($PY -c 'import sys, torch, torchrl, tensordict, mujoco; print("python", sys.version.split()[0], "torch", torch.__version__, "torchrl", torchrl.__version__, "tensordict", tensordict.__version__, "mujoco", mujoco.__version__)')"
if [ "$DEVICE" = cuda ]; then
  $PY -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.cuda.get_device_name(), torch.cuda.get_device_properties(0).total_memory // 2**30, 'GiB')"
  SIZES="1 10 30" UPDATES=20 CPU_SIZES="1 10" MLP_K=30 GN_K=10 FRAMES=3000
else  # the same steps, sized for a laptop
  SIZES="1 2" UPDATES=3 CPU_SIZES="1" MLP_K=4 GN_K=2 FRAMES=600
fi
echo "cores: $(nproc)"
if [ "$DEVICE" = cuda ]; then  # every tensor of an update on the GPU (on a CPU the check cannot fail)
  $PY -m pytest -q -p no:cacheprovider tests/test_device.py 2>&1 | tail -n 3
fi

echo "== $DEVICE: per-agent SAC updates/s (lone = K one-member stacks in turn; ratios measured in this run)"
$PY bench/ensemble_throughput.py --device "$DEVICE" --sizes $SIZES --nets mlp mlp64 gn --updates $UPDATES --repeats 3
if [ "$DEVICE" = cuda ]; then
  echo "== CPU baseline ($(nproc) cores), same script"
  $PY bench/ensemble_throughput.py --device cpu --sizes $CPU_SIZES --nets mlp mlp64 gn --updates 5 --repeats 3
fi

echo "== end to end on $DEVICE: Walker2d, $FRAMES frames per agent, no evaluation"
rates=()
for spec in "mlp $MLP_K" "gn $GN_K"; do
  set -- $spec
  dir=$(mktemp -d)
  t0=$(date +%s.%N)
  $PY -m lrprl.apps.train env=walker2d net=$1 ensemble.size=$2 device="$DEVICE" progress=false \
    budget=smoke budget.total_frames=$FRAMES budget.init_random_frames=$((FRAMES / 3)) budget.eval_every=0 \
    budget.checkpoint_every=0 hydra.run.dir="$dir/seed0" 2>&1 | grep -E "^(done|diverged|failed)" | tail -n 1
  rate=$($PY -c "import sys, time; print(f'{$2 * $FRAMES / (time.time() - $t0):.1f}')")
  echo "$1 x $2: $rate agent-frames/s (the whole process: start-up, random frames, updates)"
  rates+=("$rate")
  rm -rf "$dir"
done

echo "== the paper's sweeps on one such machine, at these rates (an upper bound: start-up included)"
$PY - "${rates[0]}" "${rates[1]}" <<'EOF'
import sys

mlp, gn = map(float, sys.argv[1:])
sweeps = [  # (name, runs, frames per run, rate)
    ("Walker2d explanation: 10 GN x 1M", 10, 1_000_000, gn),
    ("Walker2d evaluation: 420 MLP x 1M", 420, 1_000_000, mlp),
    ("FetchReach explanation: 10 GN x 1.5M", 10, 1_500_000, gn),
    ("FetchReach evaluation: 160 MLP x 1.5M", 160, 1_500_000, mlp),
]
for name, runs, frames, rate in sweeps:
    print(f"{name:40} {runs * frames / rate / 3600:8.1f} h")
EOF
echo "== done in $((SECONDS - start)) s; figures in $OUTFILE"

#!/usr/bin/env bash
# Every figure of docs/PERFORMANCE.md's "Current figures" table (the targets are defined
# there), one after another on one machine (run it with nothing else busy):
#   1, 2  apc bench compare (the PyTorch reference beside the default build)
#   3     apc bench sac-update (the update against its matrix products' gemm floor)
#   4     bench/authors_regime.sh (5 PointMaze simulators over DDS against the authors' loop)
#   5     apc bench node (the node in lock-step over DDS against the core, NODE_REPEAT times in
#         turn: one pair moves by a tenth from one minute to the next here)
#   6     apc bench dds (observation -> command with learning against nothing to compute,
#         DDS_REPEAT times: one 600-step p99 moves by a millisecond here)
#
#   TORCH_PY=/path/to/venv-with-torch/bin/python PRIOR=DIR bench/targets.sh | tee perf.txt
#   PRECISION=bf16 ... bench/targets.sh    # the same with sac.precision: bf16 (AMX tiles)
#   ACT_PRECISION=bf16 ... bench/targets.sh  # and/or sac.act_precision: bf16 (acting weights)
#   CPU_DMA_LATENCY_US=0 ... bench/targets.sh  # and/or node.cpu_dma_latency_us: 0 (idle CPUs kept
#                                              # awake while the node runs; needs root)
# PRIOR: a FrankaKitchen prior folder (`apc pretrain --bag bags/franka_kitchen_slide_cabinet
# --config config/franka_kitchen.yaml --out DIR --epochs 2`: its quality does not change a timing).
set -euo pipefail
cd "$(dirname "$0")/.."
APC=${APC:-target/release/apc}
: "${TORCH_PY:?a Python with torch}"
: "${PRIOR:?a FrankaKitchen prior folder}"
REPS=${REPS:-2}
DDS_REPEAT=${DDS_REPEAT:-5}  # target 6: bench dds repetitions per repetition (the median of their ratios)
NODE_REPEAT=${NODE_REPEAT:-5}  # target 5: bench node repetitions, core and node in turn (the median)
PRECISION=${PRECISION:-f32}
ACT_PRECISION=${ACT_PRECISION:-f32}
CPU_DMA_LATENCY_US=${CPU_DMA_LATENCY_US:-}  # empty: the shipped config's (off)
CONFIG=config/franka_kitchen.yaml
if [ "$PRECISION" != f32 ] || [ "$ACT_PRECISION" != f32 ] || [ -n "$CPU_DMA_LATENCY_US" ]; then
  CONFIG=$(mktemp -p config --suffix=.yaml .switches.XXXX)  # beside the original: same relative paths
  trap 'rm -f "$CONFIG"' EXIT
  dma=${CPU_DMA_LATENCY_US:+\\n  cpu_dma_latency_us: $CPU_DMA_LATENCY_US}
  sed -e "s/^sac:/sac:\n  precision: $PRECISION\n  act_precision: $ACT_PRECISION/" \
    -e "s/^node:.*/&$dma/" config/franka_kitchen.yaml > "$CONFIG"
fi
echo "sac.precision: $PRECISION, sac.act_precision: $ACT_PRECISION, node.cpu_dma_latency_us: ${CPU_DMA_LATENCY_US:-off}"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), load $(cut -d' ' -f1-3 /proc/loadavg)"
for r in $(seq "$REPS"); do
  echo "===== repetition $r"
  echo "== targets 1, 2: apc bench compare"
  "$APC" bench compare --config "$CONFIG" --torch-python "$TORCH_PY" --steps 200 2>/dev/null
  echo "== target 3: apc bench sac-update"
  "$APC" bench sac-update --config "$CONFIG" --iters 40
  echo "== target 5: apc bench node"
  "$APC" bench node --config "$CONFIG" --actors 1,2 --steps 200 --warmup 300 --update-priority auto --repeat "$NODE_REPEAT"
  echo "== target 6: apc bench dds"
  "$APC" bench dds --config "$CONFIG" --prior "slide=$PRIOR" --steps 600 --update-timing none,after_act --repeat "$DDS_REPEAT"
  echo "== target 4: bench/authors_regime.sh"
  APC="$APC" TORCH_PY="$TORCH_PY" PRECISION="$PRECISION" ACT_PRECISION="$ACT_PRECISION" bench/authors_regime.sh
done

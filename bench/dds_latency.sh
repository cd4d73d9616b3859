#!/usr/bin/env bash
# Observation in -> command out over DDS on loopback, lock-step, with learning running.
#
# The FrankaKitchen bridge (obs 59, act 9) runs in lock-step paced at its real-time rate
# (12.5 Hz, dt 0.08 s: a robot's pace) and measures, on its own clock, the time from publishing
# each observation to receiving the command stamped with it. `apc run` serves it with APC at the
# paper's sizes: the prior-free actor and one prior, one update of both actors per step, the
# step's updates either before the next command (update_timing before_act) or after it
# (after_act). Prints the bridge's figures for both.
#
#   bench/dds_latency.sh PRIOR_DIR [STEPS] [APC_BINARY]
#
# PRIOR_DIR: a FrankaKitchen prior (e.g. `apc pretrain --bag bags/franka_kitchen_slide_cabinet
# --config config/franka_kitchen.yaml --out priors/slide --epochs 2`; its quality does not
# matter here). STEPS: steps per run (default 600; learning starts at step 50).
# Environment: TIMINGS (default "before_act after_act"), LEARNING_STARTS (50; a huge value:
# acting only), UPDATES_PER_STEP (1), PARALLEL_UPDATES (true), LATENCY_CSV_DIR (keep the
# per-step CSVs there), KEEP_WARM_US (2000), CPU_DMA_LATENCY_US (unset: off; 0 keeps idle
# CPUs polling while the node runs, needs root), TRANSPORT (the bridge's --transport: auto, i.e. Cyclone DDS here, or rclpy
# for real rclpy on Fast DDS from the venv). Each run also prints the node's own figures (`apc
# run`'s summary).
# `apc bench dds` measures the same without the simulator and Python.
set -euo pipefail
cd "$(dirname "$0")/.."
prior=${1:?usage: bench/dds_latency.sh PRIOR_DIR [STEPS] [APC_BINARY]}
steps=${2:-600}
apc=${3:-target/debug/apc}
py=.venv/bin/python
work=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((100 + $$ % 100))}

for timing in ${TIMINGS:-before_act after_act}; do
  sed -e "s|^  priors: \[\].*|  priors: [{name: slide_cabinet, path: $(realpath "$prior")}]|" \
      -e "s|^  learning_starts: .*|  learning_starts: ${LEARNING_STARTS:-50}|" \
      -e "s|^  update_timing: .*|  update_timing: $timing|" \
      -e "s|^  updates_per_step: .*|  updates_per_step: ${UPDATES_PER_STEP:-1}|" \
      -e "s|^  parallel_updates: .*|  parallel_updates: ${PARALLEL_UPDATES:-true}|" \
      -e "s|^  keep_warm_us: .*|  keep_warm_us: ${KEEP_WARM_US:-2000}|" \
      -e "s|^node:.*|&${CPU_DMA_LATENCY_US:+\\n  cpu_dma_latency_us: $CPU_DMA_LATENCY_US}|" \
      config/franka_kitchen.yaml > "$work/$timing.yaml"
  "$py" -m apc_bridge --transport "${TRANSPORT:-auto}" sim --task franka_kitchen --lockstep --rate 12.5 \
      --latency-csv "${LATENCY_CSV_DIR:-$work}/latency_$timing.csv" \
      > "$work/bridge_$timing.log" 2>&1 &
  bridge=$!
  "$apc" run --config "$work/$timing.yaml" --steps "$steps" > "$work/node_$timing.log" 2>&1
  kill -INT "$bridge"
  wait "$bridge" || true
  echo "update_timing $timing: $(grep -o 'observation published -> its command received.*' "$work/bridge_$timing.log")"
  grep -A4 '^observation -> command (node)' "$work/node_$timing.log" | sed 's/^/  /' || true
done

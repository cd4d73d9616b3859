#!/usr/bin/env bash
# Two robots feeding one learner against one node over two environments (docs/FLEET.md,
# "Learning"): PointMaze, the top-left goal with its own prior (the aligned case, where APC
# learns within the budget), config/pointmaze.yaml with [64, 64] networks and one update round
# per stored step in both. Local: one `apc run` over a bridge of 2 lock-step simulators (seeds
# S and S+1). Remote: `apc learn`, and per robot a bridge (seed S, S+1) and `apc run --learner
# remote` under /r1 and /r2, each robot half the steps. Episodes in OUT/SEED/.
#
# In lock-step the robots step as fast as their simulators and do not wait for the learner
# (remote mode never pauses for update rounds), so they outrun a learner that does one round
# per step. PACE=HZ keeps both conditions in lock-step with every simulator paced to at most HZ
# steps a second (the bridge's --lockstep --rate: a robot's pace), a rate the learner keeps up
# with; RATE=HZ runs both free-running at HZ per environment instead (node.mode free_running).
#
#   docs/results/fleet/learning.sh [STEPS] [SEED]     # defaults: 40,000 steps in all, seed 0
#   PACE=40 OUT=runs/fleet-learning-paced docs/results/fleet/learning.sh
#   RATE=40 OUT=runs/fleet-learning-40hz docs/results/fleet/learning.sh
#   RATE=40 UPDATES=per_step ... docs/results/fleet/learning.sh  # the local node's free-running
#                                # rounds at one per stored step, the learner's ratio
#   SNAPSHOT_MS=100 ... docs/results/fleet/learning.sh  # the learner publishes its snapshot every
#                                # 100 ms (node.remote.snapshot_period_ms; 500 by default)
set -euo pipefail
cd "$(dirname "$0")/../../.."
steps=${1:-40000}
seed=${2:-0}
apc=${APC:-target/debug/apc}
py=.venv/bin/python
out=${OUT:-runs/fleet-learning}/$seed
domain=${ROS_DOMAIN_ID:-220}
prior=${PRIOR:-runs/fleet-learning/prior_top_left}
rate=${RATE:-}
if [ -n "${PACE:-}" ]; then
  pace=(--lockstep --rate "$PACE")
  mode=(-e "s/^x//")
elif [ -n "$rate" ]; then
  pace=(--rate "$rate")
  # free-running, the bridge's PointMaze takes geometry_msgs/Twist on /cmd_vel
  mode=(-e "s/  mode: lockstep /  mode: free_running /" -e "s/  rate_hz: 20.0 /  rate_hz: $rate /"
        -e "s/    type: twist_stamped /    type: twist /"
        -e "s/  free_running_updates: when_idle /  free_running_updates: ${UPDATES:-when_idle} /")
else
  pace=(--lockstep)
  mode=(-e "s/^x//")
fi
if [ -n "${SNAPSHOT_MS:-}" ]; then
  mode+=(-e "s/^node:.*/&\n  remote: {snapshot_period_ms: $SNAPSHOT_MS}/")
fi
mkdir -p "$out"
if [ ! -f "$prior/weights.bpk" ]; then
  "$apc" pretrain --config config/pointmaze.yaml --bag bags/pointmaze_top_left --out "$prior" \
    > "$out/../pretrain.log" 2>&1
fi
base() {  # base ENVIRONMENTS: the shared settings, and the node's environments
  sed -e 's/actor_hidden: \[512, 256\]/actor_hidden: [64, 64]/' \
      -e 's/critic_hidden: \[512, 256\]/critic_hidden: [64, 64]/' \
      -e "s|  priors: \[\] .*|  priors: [{name: top_left, path: $prior}]|" \
      -e "s/^seed: .*/seed: $seed/" \
      -e "s|  environments: \[\"\"\] .*|  environments: $1|" "${mode[@]}" config/pointmaze.yaml
}
base '[/env0, /env1]' > "$out/local.yaml"
base '[""]' > "$out/remote.yaml"
grep -q "path: $prior" "$out/local.yaml" || { echo "the prior did not go into the config" >&2; exit 1; }

if [ ! -f "$out/local.done" ]; then
  ROS_DOMAIN_ID=$domain "$py" -m apc_bridge --transport cyclonedds sim --task pointmaze \
    --goal top_left "${pace[@]}" --instances 2 --seed "$seed" > "$out/local-bridge.log" 2>&1 &
  b=$!
  ROS_DOMAIN_ID=$domain "$apc" run --config "$out/local.yaml" --steps "$steps" \
    --episodes-csv "$out/local-episodes.csv" --summary "$out/local.json" > "$out/local.log" 2>&1
  kill -INT "$b"; wait "$b" || true
  touch "$out/local.done"
fi

if [ ! -f "$out/remote.done" ]; then
  rm -rf "$out/learner"
  ROS_DOMAIN_ID=$domain "$apc" learn --config "$out/remote.yaml" --checkpoint-dir "$out/learner" \
    --summary "$out/learner.json" > "$out/learner.log" 2>&1 &
  l=$!
  pids=()
  for i in 1 2; do
    ROS_DOMAIN_ID=$domain "$py" -m apc_bridge --transport cyclonedds sim --task pointmaze \
      --goal top_left "${pace[@]}" --namespace "r$i" --seed $((seed + i - 1)) \
      > "$out/r$i-bridge.log" 2>&1 &
    pids+=($!)
  done
  robots=()
  for i in 1 2; do
    ROS_DOMAIN_ID=$domain "$apc" run --config "$out/remote.yaml" --learner remote \
      --steps $((steps / 2)) --episodes-csv "$out/r$i-episodes.csv" --summary "$out/r$i.json" \
      --ros-args -r "__ns:=/r$i" > "$out/r$i.log" 2>&1 &
    robots+=($!)
  done
  for r in "${robots[@]}"; do wait "$r"; done
  for b in "${pids[@]}"; do kill -INT "$b"; wait "$b" || true; done
  # the learner stores what it holds of the robots' last steps before it is stopped
  sleep "${DRAIN_S:-20}"
  kill -INT "$l"; wait "$l" || true
  rm -rf "$out/learner"   # run state: a checkpoint and replay memory
  touch "$out/remote.done"
fi
"$py" docs/results/fleet/learning.py "$out"

#!/usr/bin/env bash
# The robot process's CPU in remote mode against local mode at the same control rate
# (docs/FLEET.md, "Figures"): the PointMaze bridge free-running at RATE Hz, `apc run` on
# config/pointmaze.yaml free-running at the same rate for SECONDS, once learning in its own
# process (local) and once with `apc learn` beside it (remote), learning from the 100th step
# on. Each process's CPU comes from
# its summary (`cpu`: getrusage over its run). Updates run at normal priority in both, so a
# loaded machine does not starve the local learner.
#
#   docs/results/fleet/cpu.sh [SECONDS] [RATE]     # defaults: 60 s at 20 Hz
set -euo pipefail
cd "$(dirname "$0")/../../.."
secs=${1:-60}
rate=${2:-20}
apc=${APC:-target/debug/apc}
py=.venv/bin/python
out=${OUT:-runs/fleet-cpu}
domain=${ROS_DOMAIN_ID:-221}
steps=$(python3 -c "print(int($secs * $rate))")
mkdir -p "$out"
sed -e "s/  mode: lockstep /  mode: free_running /" -e "s/  rate_hz: 20.0 /  rate_hz: $rate /" \
  -e "s/  update_priority: auto /  update_priority: normal /" \
  -e "s/  learning_starts: 1000/  learning_starts: 100/" config/pointmaze.yaml > "$out/config.yaml"

bridge() {  # bridge LOG: free-running at the rate, until stopped; its pid in $b
  ROS_DOMAIN_ID=$domain "$py" -m apc_bridge --transport cyclonedds sim --task pointmaze \
    --rate "$rate" > "$1" 2>&1 &
  b=$!
}

# Local: the node learns itself.
bridge "$out/local-bridge.log"
ROS_DOMAIN_ID=$domain "$apc" run --config "$out/config.yaml" --steps "$steps" \
  --summary "$out/local.json" > "$out/local.log" 2>&1
kill -INT "$b"; wait "$b" || true

# Remote: the same node acting for `apc learn`.
ROS_DOMAIN_ID=$domain "$apc" learn --config "$out/config.yaml" --checkpoint-dir "$out/ck" \
  --summary "$out/learner.json" > "$out/learner.log" 2>&1 &
l=$!
bridge "$out/remote-bridge.log"
ROS_DOMAIN_ID=$domain "$apc" run --config "$out/config.yaml" --learner remote --steps "$steps" \
  --summary "$out/remote.json" > "$out/remote.log" 2>&1
kill -INT "$b"; wait "$b" || true
kill -INT "$l"; wait "$l" || true

"$py" - "$out" <<'PY'
import json, sys
out = sys.argv[1]
def cpu(name):
    return json.load(open(f"{out}/{name}.json"))["cpu"]
local, remote, learner = cpu("local"), cpu("remote"), cpu("learner")
for name, c in [("robot, local (acting and learning)", local), ("robot, remote (acting, sending)", remote),
                ("learner (apc learn)", learner)]:
    print(f"{name}: {c['cpu_s']:.1f} s CPU in {c['wall_s']:.1f} s = {c['cores']:.2f} cores")
print(f"robot remote / local: {remote['cores'] / local['cores']:.2f}")
PY

#!/usr/bin/env bash
# The soak of docs/PERFORMANCE.md: free-running learning at RATE Hz against the PointMaze
# bridge for MINUTES, with nothing restarted, to show whether anything drifts. Two setups run
# side by side, each on its own DDS domain:
#   local  one `apc run` (APC with the top-left prior, config/pointmaze.yaml free-running at
#          RATE Hz) over one free-running bridge: acting and learning in one process;
#   fleet  `apc learn` and two robots (`apc run --learner remote` under /r1 and /r2), each over
#          its own free-running bridge.
# Update rounds run at normal priority in both (the shipped free-running default is background:
# there the local learner would be starved by the fleet's learner beside it).
# The replay memory holds BUFFER steps (default 50,000: full after about 17 minutes at 50 Hz
# locally, 8 for the learner fed by two robots), so most of the hour runs with it full.
# Every node writes --health-csv (a row a minute: control tick p50 / p99 / max, the longest
# command gap and the gaps over the watchdog, resident memory, steps, update rounds), the
# learner its own (learner-memory.csv: counts, resident memory, the allocator's in use and
# free); every process's resident memory is also sampled from /proc once a minute. bench/soak.py
# then prints the table per 10 minutes and draws OUT/soak.png.
#
#   bench/soak.sh [MINUTES] [RATE]        # defaults: 60 minutes at 50 Hz, into runs/soak
#   APC=/path/to/apc OUT=DIR PRIOR=DIR BUFFER=N bench/soak.sh 10
#   SETUPS=fleet bench/soak.sh 20         # one setup alone (local or fleet)
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-60}
rate=${2:-50}
apc=${APC:-target/debug/apc}
py=.venv/bin/python
out=${OUT:-runs/soak}
prior=${PRIOR:-priors/pointmaze_top_left}
buffer=${BUFFER:-50000}
setups=${SETUPS:-local fleet}
domain=${ROS_DOMAIN_ID:-229}
secs=$((minutes * 60))
mkdir -p "$out"
if [ ! -f "$prior/weights.bpk" ]; then
  "$apc" pretrain --config config/pointmaze.yaml --bag bags/pointmaze_top_left --out "$prior" \
    > "$out/pretrain.log" 2>&1
fi
# free-running at the rate; the bridge's free-running PointMaze takes geometry_msgs/Twist
sed -e "s/  mode: lockstep /  mode: free_running /" -e "s/  rate_hz: 20.0 /  rate_hz: $rate /" \
    -e "s/    type: twist_stamped /    type: twist /" \
    -e "s/  buffer_size: 1000000/  buffer_size: $buffer/" \
    -e "s/  update_priority: auto /  update_priority: normal /" \
    -e "s|  priors: \[\] .*|  priors: [{name: top_left, path: $prior}]|" \
    config/pointmaze.yaml > "$out/config.yaml"
grep -q "path: $prior" "$out/config.yaml" || { echo "the prior did not go into the config" >&2; exit 1; }
grep -q "mode: free_running" "$out/config.yaml" || { echo "the config is not free-running" >&2; exit 1; }

pids=()
names=()
start() {  # start NAME DOMAIN CMD...: in the background, logged to OUT/NAME.log
  local name=$1 d=$2
  shift 2
  ROS_DOMAIN_ID=$d "$@" > "$out/$name.log" 2>&1 &
  pids+=($!)
  names+=("$name")
}
stop_all() {
  for p in "${pids[@]}"; do kill -INT "$p" 2> /dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2> /dev/null || true; done
}
trap stop_all EXIT
bridge() {  # bridge NAME DOMAIN [NAMESPACE] [SEED]
  local ns=()
  [ -n "${3:-}" ] && ns=(--namespace "$3")
  start "$1" "$2" "$py" -m apc_bridge --transport cyclonedds sim --task pointmaze --goal top_left \
    --rate "$rate" "${ns[@]}" --seed "${4:-0}"
}
node() {  # node NAME DOMAIN ARGS...
  local name=$1 d=$2
  shift 2
  start "$name" "$d" "$apc" run --config "$out/config.yaml" --health-csv "$out/$name-health.csv" \
    --summary "$out/$name.json" "$@"
}

rm -f "$out"/*-health.csv "$out/learner-memory.csv" "$out/rss.csv"
if [[ " $setups " == *" local "* ]]; then
  bridge local-bridge "$domain"
  node local "$domain"
fi
if [[ " $setups " == *" fleet "* ]]; then
  start learner $((domain + 1)) "$apc" learn --config "$out/config.yaml" \
    --checkpoint-dir "$out/learner-ck" --summary "$out/learner.json" \
    --health-csv "$out/learner-memory.csv"
  for i in 1 2; do
    bridge "r$i-bridge" $((domain + 1)) "r$i" $((i - 1))
    node "r$i" $((domain + 1)) --learner remote --ros-args -r "__ns:=/r$i"
  done
fi

echo "elapsed_s,process,rss_kb" > "$out/rss.csv"
t0=$(date +%s)
echo "soak: $minutes min at $rate Hz into $out ($(nproc) cores,$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2))"
while [ $(($(date +%s) - t0)) -lt "$secs" ]; do
  sleep 60
  now=$(($(date +%s) - t0))
  for k in "${!pids[@]}"; do
    rss=$(awk '/^VmRSS:/ {print $2}' "/proc/${pids[$k]}/status" 2> /dev/null || true)
    [ -n "$rss" ] || { echo "${names[$k]} is gone (see $out/${names[$k]}.log)" >&2; exit 1; }
    echo "$now,${names[$k]},$rss" >> "$out/rss.csv"
  done
  printf '\r%d of %d min' $((now / 60)) "$minutes"
done
echo
sleep 10   # the nodes' rows of the last minute
stop_all
trap - EXIT
rm -rf "$out/learner-ck"   # run state: a checkpoint and replay memory
"$py" bench/soak.py "$out" --buffer "$buffer" | tee "$out/soak.md"

#!/usr/bin/env bash
# The exploration a PointMaze prior gives before any learning (docs/RESULTS.md, "What each
# prior explores"): for each of the four priors on each of the other three goals, and for a
# uniformly random actor on every goal, STEPS warm-up steps (default 50,000 over 5 lock-step
# environments) of `apc run` with learning off, its actions those of the warm-up (`priors`:
# a ~ T(z; s), z from the flow's base distribution; `random`: uniform in the action box). The
# bridge writes every step's position (--trajectory-csv); table.py turns them into the table.
#
#   docs/results/exploration/run.sh [STEPS]      # priors from runs/paper/priors (fitted if missing)
#   APC=path/to/apc docs/results/exploration/run.sh
#   PRIORS="bottom_right" docs/results/exploration/run.sh   # only these priors' rows (and random)
set -euo pipefail
cd "$(dirname "$0")/../../.."
steps=${1:-50000}
apc=${APC:-target/debug/apc}
out=runs/exploration
priors=runs/paper/priors
py=.venv/bin/python
mkdir -p "$out" "$priors"
domain=${ROS_DOMAIN_ID:-228}
goals=(top_left top_right bottom_left bottom_right)
read -r -a priors_used <<< "${PRIORS:-${goals[*]}}"
[ "${priors_used[*]}" = none ] && priors_used=()  # PRIORS=none: the random actor's row alone

# Each prior fitted as the (i) runs fit theirs (config/paper/pointmaze.yaml's flow).
for p in "${priors_used[@]+"${priors_used[@]}"}"; do
  if [ ! -f "$priors/pointmaze_$p/weights.bpk" ]; then
    "$apc" pretrain --config config/paper/pointmaze.yaml --bag "bags/pointmaze_$p" \
      --out "$priors/pointmaze_$p" > "$out/pretrain_$p.log" 2>&1
  fi
done

one() {  # one() NAME GOAL METHOD WARMUP [PRIOR]
  local name=$1 goal=$2 method=$3 warmup=$4 prior=${5:-}
  local dir="$out/$name"
  if [ -f "$dir/done" ]; then return; fi
  rm -rf "$dir" && mkdir -p "$dir"
  "$py" - "$dir/config.yaml" "$method" "$warmup" "$prior" <<'PY'
import sys, yaml
path, method, warmup, prior = sys.argv[1:]
c = yaml.safe_load(open("config/paper/pointmaze.yaml"))
c["apc"]["method"] = method
c["apc"]["priors"] = [{"name": prior, "path": f"runs/paper/priors/pointmaze_{prior}"}] if prior else []
c["node"].setdefault("acting", {})
c["node"]["acting"].update({"warmup": warmup, "learn": False})
c["node"]["checkpoint"]["dir"] = None
yaml.safe_dump(c, open(path, "w"), sort_keys=False)
PY
  ROS_DOMAIN_ID=$domain "$py" -m apc_bridge --transport cyclonedds sim --task pointmaze \
    --goal "$goal" --lockstep --instances 5 --max-steps 400 \
    --trajectory-csv "$dir/trajectory.csv" > "$dir/bridge.log" 2>&1 &
  local bridge=$!
  local status=0
  ROS_DOMAIN_ID=$domain "$apc" run --config "$dir/config.yaml" --steps "$steps" \
    --episodes-csv "$dir/episodes.csv" > "$dir/node.log" 2>&1 || status=$?
  kill -INT "$bridge" 2>/dev/null || true
  wait "$bridge" || true
  if [ "$status" != 0 ]; then
    echo "$name: apc run failed ($status), see $dir/node.log" >&2
    return "$status"
  fi
  touch "$dir/done"
}

for g in "${goals[@]}"; do
  one "random-$g" "$g" sac random
  for p in "${priors_used[@]+"${priors_used[@]}"}"; do
    [ "$p" = "$g" ] || one "$p-on-$g" "$g" apc priors "$p"
  done
done
"$py" docs/results/exploration/table.py "$out" > docs/results/exploration/table.md
cat docs/results/exploration/table.md

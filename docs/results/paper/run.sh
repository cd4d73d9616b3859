#!/usr/bin/env bash
# The paper-budget runs of docs/RESULTS.md ("At the paper's budget"), one process per method,
# each in its own suite folder under runs/paper/, from a binary copied out of target/ (so that
# rebuilding does not disturb them). Run it again to resume: every run continues from its
# checkpoint and replay memory in runs/ (never committed: a run is planned to finish where it
# started); finished runs are skipped.
#
#   docs/results/paper/run.sh misaligned      # (i)   PointMaze top-left, bottom-right prior
#   docs/results/paper/run.sh suboptimal      # (iii) CarRacing, the sub-optimal driver's prior
#   docs/results/paper/run.sh kitchen         # FrankaKitchen microwave, slide-cabinet prior
#   docs/results/paper/run.sh suboptimal apc  # only these methods of the suite
#
# (i) on another goal or seed (runs/paper/misaligned-GOAL-sSEED-METHOD), and at most JOBS
# processes at a time (default: all at once); APC_BIN runs that binary instead of building one:
#   GOAL=top_right SEED=0 JOBS=2 docs/results/paper/run.sh misaligned apc sac
set -euo pipefail
cd "$(dirname "$0")/../../.."
suite=${1:?misaligned, suboptimal or kitchen}
shift
# Optional: only these methods (e.g. `run.sh suboptimal apc` once SAC and PARROT are done)
only=("$@")
mkdir -p runs/paper/bin
goal=${GOAL:-top_left}
seed=${SEED:-0}
jobs=${JOBS:-0}
# Always built from this checkout (a binary older than the configs may not read them); a new
# file is renamed over the old one, so runs still going keep the binary they started with.
# Two suites started together take turns here (a lock), and the new binary arrives under a name
# of its own, so no run ever executes a half-copied file.
(
  flock 9
  built=${APC_BIN:-}
  if [ -z "$built" ]; then
    cargo build --release --bin apc
    built=target/release/apc
  fi
  if ! cmp -s "$built" runs/paper/bin/apc; then
    cp "$built" "runs/paper/bin/apc.new.$$" && mv -f "runs/paper/bin/apc.new.$$" runs/paper/bin/apc
  fi
) 9> runs/paper/bin/.build.lock
make venv >/dev/null
B=runs/paper/bin/apc
case "$suite" in
  misaligned) common=(--suite misaligned --goals "$goal" --first-seed "$seed" --steps 500000)
    methods=(apc sac parrot)
    prior=pointmaze_bottom_right ;;
  suboptimal) common=(--suite suboptimal --steps 250000); methods=(apc sac parrot); prior=car_racing ;;
  # APC's condition is the slide-cabinet prior; SAC's has no prior (goal `none`)
  kitchen) common=(--suite kitchen --steps 300000); methods=(apc sac)
    prior=franka_kitchen_slide_cabinet ;;
  *) echo "unknown suite $suite" >&2; exit 2 ;;
esac
if [ ${#only[@]} -gt 0 ]; then methods=("${only[@]}"); fi
mkdir -p runs/paper/priors
# Above the test suites' domains (20-229), so a test never meets a long run; each method takes
# the next one. Suites run side by side need bases of their own (DOMAIN=226 takes 227-229, which
# only tests/security.rs also uses).
domain=${DOMAIN:-229}
# The original (i) cell keeps its folder names; other goals and seeds name theirs.
tag=$suite
if [ "$suite" = misaligned ] && { [ "$goal" != top_left ] || [ "$seed" != 0 ]; }; then
  tag=$suite-$goal-s$seed
fi
for m in "${methods[@]}"; do
  domain=$((domain + 1))
  while [ "$jobs" -gt 0 ] && [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 10; done
  (
    # APC fits the prior; PARROT, which uses the same one, waits for it.
    if [ "$m" = parrot ]; then
      while [ ! -f "runs/paper/priors/$prior/samples.csv" ]; do sleep 20; done
    fi
    goals=()
    if [ "$suite" = kitchen ]; then
      if [ "$m" = sac ]; then goals=(--goals none); else goals=(--goals slide_cabinet); fi
    fi
    ROS_DOMAIN_ID=$domain $B experiment "${common[@]}" "${goals[@]}" --paper --seeds 1 --minutes 100000 \
      --priors runs/paper/priors --methods "$m" --dir "runs/paper/$tag-$m" \
      >> "runs/paper/$tag-$m.log" 2>&1
  ) &
done
wait

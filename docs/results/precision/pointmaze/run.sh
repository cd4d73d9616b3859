#!/usr/bin/env bash
# docs/PERFORMANCE.md's "A harder task": plain SAC on PointMaze top-left (the misaligned suite,
# config/paper/pointmaze.yaml), f32 against bf16 products, seeds 0 and 1 (SEEDS=4: 0 to 3), 300,000 steps each;
# both precisions at once, each in its own folder under runs/precision/, from a binary copied out
# of target/. Run it again to resume (each run continues from its checkpoint). Then
#   python docs/results/precision/pointmaze.py OUT "f32 seed 0=runs/precision/misaligned-sac-f32/<run>-seed0/episodes.csv" ...
set -euo pipefail
cd "$(dirname "$0")/../../../.."
cargo build --release --bin apc
mkdir -p runs/precision
cp target/release/apc runs/precision/apc.new && mv -f runs/precision/apc.new runs/precision/apc
make venv >/dev/null
run() { # precision, DDS domain
  ROS_DOMAIN_ID=$2 runs/precision/apc experiment --suite misaligned --goals top_left --steps 300000 \
    --paper --seeds "${SEEDS:-2}" --minutes 100000 --priors runs/precision/priors --methods sac --precision "$1" \
    --dir "runs/precision/misaligned-sac-$1" >> "runs/precision/misaligned-sac-$1.log" 2>&1
}
run bf16 231 &
run f32 232 &
wait

#!/usr/bin/env bash
# Packs the paper runs of SUITE (runs/paper/SUITE-*/) for the next session: each run's last
# checkpoint, replay memory, config and logs, and the suite's prior, into
# docs/results/paper/state/ (which run.sh unpacks in a fresh checkout). Stop the runs first
# (SIGINT: each writes a last checkpoint with its replay memory at the step it stopped).
#   docs/results/paper/pack_state.sh misaligned pointmaze_bottom_right
set -euo pipefail
cd "$(dirname "$0")/../../.."
suite=${1:?suite}; prior=${2:?prior folder name under runs/paper/priors}
mkdir -p docs/results/paper/state
for d in runs/paper/"$suite"-*/; do
  name=$(basename "$d")
  tmp=$(mktemp -d)
  for run in "$d"*/; do
    r=$(basename "$run")
    mkdir -p "$tmp/$name/$r"
    for f in agent.ckpt agent.replay config.yaml episodes.csv selection.csv; do
      [ -f "$run/$f" ] && cp "$run/$f" "$tmp/$name/$r/"
    done
  done
  tar -cJf "docs/results/paper/state/$name.tar.xz" -C "$tmp" "$name"
  rm -rf "$tmp"
done
tar -cJf "docs/results/paper/state/$suite-prior.tar.xz" -C runs/paper "priors/$prior"
ls -la docs/results/paper/state

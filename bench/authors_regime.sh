#!/usr/bin/env bash
# The authors' training regime end to end (docs/PERFORMANCE.md, "The authors' regime"): APC with
# two actors (prior-free + one PointMaze prior), [512, 256] SAC, five PointMaze simulators, one
# update round per vector step of five transitions (config/paper/pointmaze.yaml), against
# bench/authors_loop.py, a stand-in of the authors' own loop on the same simulators.
#
# apc_rl's side is a real run: `apc experiment` starts the MuJoCo bridge with `--instances 5`
# and the node in lock-step over DDS (Cyclone DDS <-> RustDDS), and the node's summary.json
# gives its environment steps per second from its first update round to its end. Both sides
# act at random for WARM transitions first (the authors' warm-up, shortened) and are timed after.
#
#   bench/authors_regime.sh                 # WARM=2000 STEPS=8000 (6000 timed), ~3 min
#   TORCH_PY=/path/to/venv-with-torch/bin/python bench/authors_regime.sh
# TORCH_PY: a Python with torch (PyPI's torch==2.9.0); the simulators come from the project's
# .venv (`make venv`), put on its path.
set -euo pipefail
cd "$(dirname "$0")/.."
APC=${APC:-target/release/apc}
TORCH_PY=${TORCH_PY:-.venv/bin/python}
WARM=${WARM:-2000}    # random transitions before learning (400 vector steps of 5)
STEPS=${STEPS:-8000}  # transitions in all
TIMING=${TIMING:-before_act}  # apc_rl's update timing: before_act (the authors' order) or after_act
PRECISION=${PRECISION:-f32}   # apc_rl's sac.precision: f32 or bf16 (AMX tiles)
ACT_PRECISION=${ACT_PRECISION:-f32}  # apc_rl's sac.act_precision: f32 or bf16 (acting weights)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

echo "== apc_rl: apc experiment --paper (5 PointMaze simulators over DDS, update_every 5, 2 actors)"
# The prior's quality does not change the speed: a 3-epoch fit keeps the bench short.
"$APC" experiment --suite misaligned --goals top_left --paper --methods apc --seeds 1 \
  --steps "$STEPS" --learning-starts "$WARM" --flow-epochs 3 --minutes 60 --update-timing "$TIMING" \
  --precision "$PRECISION" --act-precision "$ACT_PRECISION" \
  --priors "$work/priors" --dir "$work/run" > "$work/experiment.log" 2>&1 \
  || { tail -20 "$work/experiment.log"; exit 1; }
summary=$(find "$work/run" -name summary.json | head -1)
ours=$(python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(f\"{s['learning_steps_per_s']:.1f} {s['update_round_ms']:.2f}\")" "$summary")
set -- $ours
echo "apc_rl ($TIMING, $PRECISION, acting $ACT_PRECISION): $1 env steps/s while learning (mean update round $2 ms)"

echo "== the authors' loop (bench/authors_loop.py, PyTorch, 5 simulators in one process)"
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
theirs_json=$(PYTHONPATH="$site" "$TORCH_PY" bench/authors_loop.py --envs 5 --actors 2 --warmup $((WARM / 5)) \
  --steps $(((STEPS - WARM) / 5)) 2>/dev/null)
echo "$theirs_json"
theirs=$(python3 -c "import json,sys; print(f\"{json.loads(sys.argv[1])['env_steps_per_s']:.1f}\")" "$theirs_json")
python3 -c "import sys; o,t=map(float,sys.argv[1:]); print(f'authors regime: apc_rl ($TIMING, $PRECISION, acting $ACT_PRECISION) {o:.1f} env steps/s, authors loop {t:.1f}: {o/t:.2f}x (target >= 2x)')" "$1" "$theirs"

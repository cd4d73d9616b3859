#!/usr/bin/env bash
# bf16 against f32 products on PointMaze misaligned (SAC, paper config), seeds 0 and 1, 300k steps.
cd /work/main
B=/work/act-bf16/apc
run() { # precision domain
  ROS_DOMAIN_ID=$2 $B experiment --suite misaligned --goals top_left --steps 300000 --paper --seeds 2 \
    --minutes 100000 --priors runs/bf16/priors --methods sac --precision $1 --dir runs/bf16/misaligned-sac-$1 \
    >> runs/bf16/misaligned-sac-$1.log 2>&1
}
run bf16 231 &
run f32 232 &
wait

# apc launch launch/demo_pointmaze.yaml — the PointMaze simulator and the node, no ROS install
# needed. Stops both on Ctrl-C, or when either fails. Run from the repository root after
# `make venv` and `cargo build --bin apc`; priors named in the config must exist
# (`apc pretrain ...` or `apc demo` makes them).
env:
  ROS_DOMAIN_ID: "0"
grace_s: 5
processes:
  - name: bridge
    cmd: [.venv/bin/python, -m, apc_bridge, sim, --task, pointmaze, --goal, top_left, --lockstep]
  - name: node
    cmd: [target/debug/apc, run, --config, config/pointmaze.yaml, --checkpoint-dir, runs/launch,
          --episodes-csv, runs/launch/episodes.csv]
    delay_s: 1

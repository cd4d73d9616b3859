# apc launch launch/fleet_pointmaze.yaml — one learner and two simulated robots (docs/FLEET.md),
# no ROS install needed: the learner (`apc learn`) and, per robot, a PointMaze simulator and
# `apc run --learner remote` under the robot's namespace (/r1, /r2). Stops them all on Ctrl-C,
# or when one fails; the learner then writes its checkpoint (runs/fleet/learner) and
# runs/fleet/learn.json. Run from the repository root after `make venv` and
# `cargo build --bin apc`.
env:
  ROS_DOMAIN_ID: "0"
grace_s: 10
processes:
  - name: learner
    cmd: [target/debug/apc, learn, --config, config/pointmaze.yaml,
          --checkpoint-dir, runs/fleet/learner, --summary, runs/fleet/learn.json]
  - name: sim1
    cmd: [.venv/bin/python, -m, apc_bridge, sim, --task, pointmaze, --goal, top_left, --lockstep,
          --namespace, r1]
  - name: robot1
    cmd: [target/debug/apc, run, --config, config/pointmaze.yaml, --learner, remote,
          --episodes-csv, runs/fleet/r1-episodes.csv, --ros-args, -r, "__ns:=/r1"]
    delay_s: 1
  - name: sim2
    cmd: [.venv/bin/python, -m, apc_bridge, sim, --task, pointmaze, --goal, top_left, --lockstep,
          --namespace, r2]
  - name: robot2
    cmd: [target/debug/apc, run, --config, config/pointmaze.yaml, --learner, remote,
          --episodes-csv, runs/fleet/r2-episodes.csv, --ros-args, -r, "__ns:=/r2"]
    delay_s: 1

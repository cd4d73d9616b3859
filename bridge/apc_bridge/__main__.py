"""Command line: `python -m apc_bridge {sim,demo} --help`."""

import argparse
import json
import logging
import signal
import sys
import threading

from .envs import TASKS, make_robot
from .envs.kitchen import TASKS as KITCHEN_TASKS

DESCRIPTION = """\
apc_bridge runs a MuJoCo / Box2D simulator as a robot on ROS 2 topics (see the topic table in
docs/NODE.md). Without ROS 2 it speaks DDS itself through Cyclone DDS with ROS 2's names; with
ROS 2 Jazzy sourced it uses rclpy. ROS_DOMAIN_ID is honoured.
"""


def robot_options(args) -> dict:
    options = {"seed": args.seed}
    if args.task == "pointmaze":
        options["goal"] = args.goal
    elif args.task == "franka_kitchen":
        options["task"] = args.kitchen_task
    elif args.task == "car_racing":
        options["track_seed"] = args.track_seed
    if args.max_steps is not None:
        options["max_episode_steps"] = args.max_steps
    return options


def add_task_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, choices=TASKS, help="which simulator")
    parser.add_argument(
        "--goal", default="top_left",
        choices=["top_left", "top_right", "bottom_left", "bottom_right"],
        help="PointMaze: the goal cell (one of four tasks); default top_left",
    )
    parser.add_argument(
        "--kitchen-task", default="slide_cabinet",
        choices=[t.replace(" ", "_") for t in KITCHEN_TASKS],
        help="FrankaKitchen: the task whose dense reward is used; default slide_cabinet",
    )
    parser.add_argument("--track-seed", type=int, default=0,
                        help="CarRacing: the seed that fixes the one track; default 0")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="episode length (default: 200 PointMaze, 280 FrankaKitchen, 1000 CarRacing)")
    parser.add_argument("--seed", type=int, default=0, help="simulator seed (start states)")


def cmd_sim(args) -> int:
    from .runner import RobotBridge
    from .transport import make_transport

    transport = make_transport(args.transport)
    if args.instances > 1:
        prefix = args.namespace or "env"
        namespaces = [f"{prefix}{i}" for i in range(args.instances)]
    else:
        namespaces = [args.namespace]
    bridges = []
    trajectories = []
    for i, namespace in enumerate(namespaces):
        options = robot_options(args)
        options["seed"] = args.seed + i
        trajectory = None
        if args.trajectory_csv:
            path = args.trajectory_csv if len(namespaces) == 1 else f"{args.trajectory_csv}.{namespace.strip('/') or 'root'}"
            trajectory = open(path, "w")
            trajectories.append(trajectory)
        bridges.append(
            RobotBridge(
                make_robot(args.task, **options),
                transport,
                namespace=namespace,
                lockstep=args.lockstep,
                command_timeout=args.command_timeout,
                rate_hz=args.rate,
                episodes=args.episodes,
                publish_clock=i == 0,
                trajectory=trajectory,
            )
        )

    def stop(*_):
        for bridge in bridges:
            bridge.stop()

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if args.lockstep:
        mode = "lock-step" + (f" at most {args.rate:.1f} Hz" if args.rate else "")
    else:
        mode = f"free-running at {bridges[0].rate_hz:.1f} Hz"
    for bridge in bridges:
        logging.info("%s on %s: %s, commands on %s", args.task, bridge.namespace or "/", mode,
                     bridge.command_name)
    threads = [threading.Thread(target=b.run, daemon=True) for b in bridges]
    for thread in threads:
        thread.start()
    for thread in threads:
        while thread.is_alive():
            thread.join(timeout=0.2)
    for bridge in bridges:
        c = bridge.counters
        logging.info(
            "%s: %d steps, %d episodes, %d timeouts, %d late, %d rejected commands",
            bridge.namespace or "/", c.steps, c.episodes, c.timeouts, c.late_commands,
            c.rejected_commands,
        )
        if c.latencies and args.latency_csv:
            path = args.latency_csv if len(bridges) == 1 else f"{args.latency_csv}.{bridge.namespace.strip('/') or 'root'}"
            with open(path, "w") as f:
                f.write("step,latency_ms\n")
                f.writelines(f"{i},{1e3 * x:.4f}\n" for i, x in enumerate(c.latencies))
        if c.latencies:
            ms = sorted(1e3 * x for x in c.latencies)
            logging.info(
                "%s: observation published -> its command received: median %.2f ms, "
                "p99 %.2f ms, max %.2f ms over %d steps",
                bridge.namespace or "/", ms[len(ms) // 2], ms[min(len(ms) - 1, int(0.99 * len(ms)))],
                ms[-1], len(ms),
            )
    for trajectory in trajectories:
        trajectory.close()
    transport.close()
    return 0


def cmd_demo(args) -> int:
    from .demo import record

    transport = None
    if args.publish:
        from .transport import make_transport

        transport = make_transport(args.transport)
    robot = make_robot(args.task, **robot_options(args))
    summary = record(robot, args.out, args.episodes, seed=args.seed, transport=transport)
    print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


def cmd_ship(args) -> int:
    import pathlib

    from .shipped import ship

    ship(pathlib.Path(args.out), args.only or None)
    return 0


def cmd_bench(args) -> int:
    from .bench import bench

    options = robot_options(args)
    extra = ["--seed", str(args.seed)]
    if args.task == "pointmaze":
        extra += ["--goal", args.goal]
    elif args.task == "franka_kitchen":
        extra += ["--kitchen-task", args.kitchen_task]
    print(json.dumps(bench(args.task, args.steps, options, extra), indent=2))
    return 0


def cmd_sizes(args) -> int:
    from . import sizes

    transport = "cyclonedds" if args.transport == "auto" else args.transport
    return sizes.run(transport, [int(s) for s in args.sizes.split(",")], args.samples,
                     args.best_effort, args.idle_s)


def cmd_plot(args) -> int:
    import pathlib

    from .plot import plot_run

    names = args.actors.split(",") if args.actors else None
    for path in plot_run(pathlib.Path(args.run), names, args.last):
        print(path)
    return 0


def cmd_plot_prior(args) -> int:
    import pathlib

    from .plot import plot_prior

    print(plot_prior(pathlib.Path(args.prior)))
    return 0


def cmd_plot_suite(args) -> int:
    import pathlib

    from .plot import plot_suite

    for path in plot_suite(pathlib.Path(args.folder)):
        print(path)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m apc_bridge", description=DESCRIPTION)
    parser.add_argument("--transport", default="auto", choices=["auto", "rclpy", "cyclonedds"],
                        help="auto = rclpy when ROS 2 is sourced, else Cyclone DDS")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("sim", help="run a simulator as a robot on ROS 2 topics",
                         description="Publish observations and StepFeedback, take commands.")
    add_task_arguments(sim)
    sim.add_argument("--namespace", default="", help="ROS namespace, e.g. env0 (topics /env0/...)")
    sim.add_argument("--instances", type=int, default=1,
                     help="run N simulators side by side under <namespace or env>0..N-1")
    sim.add_argument("--lockstep", action="store_true",
                     help="wait for the command stamped with each observation (simulation); "
                          "default: free-running at a fixed rate (hardware-like)")
    sim.add_argument("--command-timeout", type=float, default=1.0,
                     help="seconds to wait for a command (lock-step) or after which the newest "
                          "command is stale (free-running); then zero is applied. Default 1.0")
    sim.add_argument("--rate", type=float, default=None,
                     help="free-running: control rate in Hz (default: real time, 1 / dt); "
                          "lock-step: at most this many steps per second (default: as fast "
                          "as the node answers)")
    sim.add_argument("--episodes", type=int, default=None, help="stop after N episodes")
    sim.add_argument("--latency-csv", default=None,
                     help="lock-step: write each step's observation -> command latency (ms) "
                          "to this CSV at exit")
    sim.add_argument("--trajectory-csv", default=None,
                     help="write one row per step (episode, step, reward, the simulator's "
                          "observation after it) to this CSV (with --instances N, one file per "
                          "instance, suffixed .env0 ...)")
    sim.set_defaults(func=cmd_sim)

    demo = sub.add_parser("demo", help="record scripted demonstrations as a rosbag2 bag",
                          description="Run the scripted expert and record every message.")
    add_task_arguments(demo)
    demo.add_argument("--episodes", type=int, default=100, help="episodes to record (default 100)")
    demo.add_argument("--out", required=True, help="bag directory to create (must not exist)")
    demo.add_argument("--publish", action="store_true",
                      help="also publish every recorded message on DDS")
    demo.set_defaults(func=cmd_demo)

    shipped = sub.add_parser("ship", help="record again every demonstration bag shipped in bags/",
                             description="Record the shipped bags (seeded) and bags/bags.yaml.")
    shipped.add_argument("--out", default="bags", help="folder of the bags (default bags)")
    shipped.add_argument("--only", nargs="*", help="bag names to record (default: all)")
    shipped.set_defaults(func=cmd_ship)

    bench = sub.add_parser("bench", help="measure lock-step steps per second over DDS",
                           description="Bridge in a child process, a zero-command node here.")
    add_task_arguments(bench)
    bench.add_argument("--steps", type=int, default=2000, help="steps to time (default 2000)")
    bench.set_defaults(func=cmd_bench)

    sizes = sub.add_parser("sizes", help="the reader of `apc bench dds-sizes` (large samples)",
                           description="Read std_msgs/UInt8MultiArray samples of each size on "
                                       "/apc_sizes/b<size> and print one JSON report per size.")
    sizes.add_argument("--sizes", required=True, help="comma-separated sizes in bytes")
    sizes.add_argument("--samples", type=int, default=10, help="samples per size")
    sizes.add_argument("--best-effort", action="store_true", help="best effort, not reliable")
    sizes.add_argument("--idle-s", type=float, default=5.0,
                       help="report a size once this long passed without a sample")
    sizes.set_defaults(func=cmd_sizes)

    plot = sub.add_parser("plot", help="PNG plots of a run folder (success, return, selection, values)",
                          description="Write success.png, return.png, selection.png and (when "
                                      "selection.csv has Q values) values.png into a run "
                                      "folder from its episodes.csv and selection.csv.")
    plot.add_argument("run", help="the run folder")
    plot.add_argument("--actors", default=None,
                      help="actor names, comma-separated, for the selection and values plots")
    plot.add_argument("--last", type=int, default=3, help="episodes in the selection plot")
    plot.set_defaults(func=cmd_plot)

    suite = sub.add_parser("plot-suite", help="bar charts of an experiment folder's results.csv")
    suite.add_argument("folder", help="the experiment folder")
    suite.set_defaults(func=cmd_plot_suite)

    prior = sub.add_parser("plot-prior", help="a prior's samples beside its demonstrations "
                           "(samples.png from the samples.csv `apc pretrain` writes)")
    prior.add_argument("prior", help="the prior's folder")
    prior.set_defaults(func=cmd_plot_prior)

    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if getattr(args, "instances", 1) < 1:
        parser.error("--instances must be at least 1")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

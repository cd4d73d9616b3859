"""PointMaze: gymnasium-robotics PointMaze dense v3 on the APC layout, as a planar robot.

Observation: /odom (nav_msgs/Odometry), pose.position = (x, y), twist.linear = (vx, vy); the
point mass does not rotate, so its body frame is the odom frame. The node's 4-D observation is
(x, y, vx, vy). Command: /cmd_vel, linear.x and linear.y = the force in [-1, 1] (TwistStamped in
lock-step, Twist free-running).

The task follows the paper (App. A.1), not gymnasium's defaults: reward exp(-d) - 1 per step,
terminated when d < 0.5 (gymnasium's own success radius is 0.45), truncated after 200 steps.
"""

import math
from importlib import resources

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import yaml

from ..msgs import Header, Odometry, Twist, TwistStamped
from . import CommandError, SimRobot, StepOutcome, Topic, finite_values

gym.register_envs(gymnasium_robotics)

SUCCESS_RADIUS = 0.5


def load_layout() -> dict:
    text = resources.files("apc_bridge").joinpath("data/pointmaze_layouts.yaml").read_text()
    return yaml.safe_load(text)


def maze_map(goal: str) -> list[list]:
    """The 11 x 11 grid with the goal cell of `goal` marked 'g' (start cells are 'r')."""
    layout = load_layout()
    if goal not in layout["goals"]:
        raise ValueError(f"unknown PointMaze goal {goal!r}: expected one of {sorted(layout['goals'])}")
    grid = [list(row) for row in layout["base"]]
    row, col = layout["goals"][goal]
    if grid[row][col] != 0:
        raise ValueError(f"goal cell {row, col} of {goal!r} is not a free cell")
    grid[row][col] = "g"
    return grid


def dense_reward(position: np.ndarray, goal: np.ndarray) -> tuple[float, bool]:
    """(reward, success) of the paper's PointMaze task for one position."""
    distance = float(np.linalg.norm(np.asarray(position) - np.asarray(goal)))
    return math.exp(-distance) - 1.0, distance < SUCCESS_RADIUS


class PointMaze(SimRobot):
    family = "pointmaze"

    def __init__(self, goal: str = "top_left", seed: int = 0, max_episode_steps: int = 200):
        self.goal_name = goal
        self.grid = maze_map(goal)
        self.max_episode_steps = max_episode_steps
        self.env = gym.make(
            "PointMaze_UMazeDense-v3",
            maze_map=self.grid,
            continuing_task=False,
            reset_target=False,
            max_episode_steps=10**9,  # the episode length is ours (truncation below)
        ).unwrapped
        self.dt = float(self.env.point_env.dt)
        self._seed = seed
        self._seeded = False
        self._obs = np.zeros(4)
        self.goal = np.zeros(2)
        self.steps = 0
        self.physics_steps = 0

    # --- topics ---------------------------------------------------------------------------
    def observation_topics(self) -> list[Topic]:
        return [Topic("/odom", Odometry)]

    def command_topic(self, lockstep: bool) -> Topic:
        return Topic("/cmd_vel", TwistStamped if lockstep else Twist)

    # --- simulation -----------------------------------------------------------------------
    def reset(self) -> None:
        seed = None if self._seeded else self._seed
        obs, _ = self.env.reset(seed=seed)
        self._seeded = True
        self._obs = obs["observation"].copy()
        self.goal = obs["desired_goal"].copy()
        self.steps = 0

    def step(self, action: np.ndarray) -> StepOutcome:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        obs, _, _, _, _ = self.env.step(action)
        self.physics_steps += 1
        self.steps += 1
        self._obs = obs["observation"].copy()
        reward, success = dense_reward(self._obs[:2], self.goal)
        truncated = not success and self.steps >= self.max_episode_steps
        return StepOutcome(reward, success, truncated, success)

    def observation_vector(self) -> np.ndarray:
        return self._obs.copy()

    # --- messages -------------------------------------------------------------------------
    def observation_messages(self, header: Header) -> dict:
        x, y, vx, vy = (float(v) for v in self._obs)
        odom = Odometry(header=Header(stamp=header.stamp, frame_id="odom"), child_frame_id="base_link")
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = vx, vy
        return {"/odom": odom}

    def action_from_command(self, msg) -> np.ndarray:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        if not isinstance(twist, Twist):
            raise CommandError(f"PointMaze takes Twist or TwistStamped, got {type(msg).__name__}")
        return finite_values([twist.linear.x, twist.linear.y], "cmd_vel linear (x, y)")

    def command_from_action(self, action, header: Header, lockstep: bool):
        twist = Twist()
        twist.linear.x, twist.linear.y = float(action[0]), float(action[1])
        return TwistStamped(header=header, twist=twist) if lockstep else twist

    def zero_action(self) -> np.ndarray:
        return np.zeros(2)

    # --- for the demonstrator -------------------------------------------------------------
    def cell_centre(self, row: int, col: int) -> np.ndarray:
        return np.asarray(self.env.maze.cell_rowcol_to_xy(np.array([row, col])), dtype=np.float64)

    def cell_of(self, xy) -> tuple[int, int]:
        row, col = self.env.maze.cell_xy_to_rowcol(np.asarray(xy))
        return int(row), int(col)

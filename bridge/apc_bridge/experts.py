"""Scripted demonstrators: they answer a robot's observation with the command a node would send.

- PointMaze: breadth-first search over the maze grid from the current cell to the goal cell,
  and a PD tracker towards the next cell centre on that path (the goal itself in the last cell),
  with Gaussian action noise so that the demonstrations cover more than one line.
- FrankaKitchen: end-effector waypoints per task, followed by resolved-rate control: the
  end-effector velocity (PI on the position error, capped) and a hand-orientation hold are mapped
  to the 7 arm joint velocities through MuJoCo's Jacobians with damped least squares; the
  fingers are held open. Tasks with a working script: slide cabinet, light switch (the others,
  which need grasping, are listed in `KITCHEN_UNSCRIPTED`).
- CarRacing: noisy pure pursuit on the centre line at a modest target speed: a deliberately
  sub-optimal driver, like the paper's human demonstrations (return around 250).

The experts read the simulator directly where a real demonstrator would use its own sensing
(the maze map, the arm's kinematic model, the track map); their output is always an action in
the robot's command convention, turned into the command message by the robot.
"""

import collections
import math

import mujoco
import numpy as np

from .envs.car_racing import CarRacing
from .envs.kitchen import FrankaKitchen
from .envs.pointmaze import PointMaze


class PointMazeExpert:
    def __init__(self, robot: PointMaze, rng: np.random.Generator, kp: float = 6.0,
                 kd: float = 1.2, noise: float = 0.1):
        self.robot, self.rng = robot, rng
        self.kp, self.kd, self.noise = kp, kd, noise

    def path(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
        """Cells from start to goal (both included), 4-connected, over free cells."""
        grid = self.robot.grid
        previous = {start: None}
        frontier = collections.deque([start])
        while frontier:
            cell = frontier.popleft()
            if cell == goal:
                break
            r, c = cell
            for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if nxt not in previous and grid[nxt[0]][nxt[1]] != 1:
                    previous[nxt] = cell
                    frontier.append(nxt)
        if goal not in previous:
            raise ValueError(f"no path from cell {start} to {goal}")
        cells = [goal]
        while cells[-1] != start:
            cells.append(previous[cells[-1]])
        return cells[::-1]

    def reset(self) -> None:
        """Nothing to forget between episodes: the plan is made anew every step."""

    @staticmethod
    def _collinear(a, b) -> bool:
        return a[0] == b[0] or a[1] == b[1]

    def action(self) -> np.ndarray:
        obs = self.robot.observation_vector()
        position, velocity = obs[:2], obs[2:]
        cells = self.path(self.robot.cell_of(position), self.robot.cell_of(self.robot.goal))
        # aim at the farthest of the next cells that lie on one straight line from here
        ahead = 1
        while ahead + 1 < len(cells) and self._collinear(cells[0], cells[ahead + 1]):
            ahead += 1
        target = (
            self.robot.goal if ahead >= len(cells) - 1 else self.robot.cell_centre(*cells[ahead])
        )
        action = self.kp * (target - position) - self.kd * velocity
        action += self.noise * self.rng.standard_normal(2)
        return np.clip(action, -1.0, 1.0)


class KitchenExpert:
    #: waypoints (x, y, z) of the finger midpoint, in the world frame, per task
    WAYPOINTS = {
        "slide cabinet": [(-0.25, 0.45, 2.52), (-0.23, 0.56, 2.52), (0.30, 0.56, 2.52)],
        "light switch": [(-0.25, 0.45, 2.32), (-0.27, 0.60, 2.32), (-0.60, 0.60, 2.32)],
    }

    def __init__(self, robot: FrankaKitchen, rng: np.random.Generator, kp: float = 4.0,
                 ki: float = 8.0, v_max: float = 0.6, noise: float = 0.02):
        if robot.task not in self.WAYPOINTS:
            raise ValueError(
                f"no scripted demonstrator for FrankaKitchen task {robot.task!r}; "
                f"scripted: {sorted(self.WAYPOINTS)}"
            )
        self.robot, self.rng = robot, rng
        self.kp, self.ki, self.v_max, self.noise = kp, ki, v_max, noise
        m = robot.model
        self.hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "panda0_link7")
        self.reset()

    def reset(self) -> None:
        # Each episode follows slightly perturbed waypoints: demonstrations with some spread.
        self.waypoints = [
            np.asarray(w) + self.rng.normal(0.0, 0.01, 3) for w in self.WAYPOINTS[self.robot.task]
        ]
        self.index = 0
        self.integral = np.zeros(3)
        self.hand_quat = self.robot.data.xquat[self.hand].copy()

    def action(self) -> np.ndarray:
        m, d = self.robot.model, self.robot.data
        ee = self.robot.end_effector()
        target = self.waypoints[self.index]
        if np.linalg.norm(target - ee) < 0.04 and self.index < len(self.waypoints) - 1:
            self.index += 1
            self.integral[:] = 0.0
            target = self.waypoints[self.index]
        error = target - ee
        # The position servos sag under gravity: the integral term removes the offset.
        self.integral = np.clip(self.integral + error * self.robot.dt, -0.1, 0.1)
        v = self.kp * error + self.ki * self.integral
        speed = np.linalg.norm(v)
        if speed > self.v_max:
            v *= self.v_max / speed
        # orientation hold: rotate the hand back towards its pose at the start of the episode
        inverse, delta, w = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(inverse, d.xquat[self.hand])
        mujoco.mju_mulQuat(delta, self.hand_quat, inverse)
        mujoco.mju_quat2Vel(w, delta, 1.0)
        left, right = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        rot = np.zeros((3, m.nv))
        mujoco.mj_jacBody(m, d, left, None, self.robot._fingers[0])
        mujoco.mj_jacBody(m, d, right, None, self.robot._fingers[1])
        mujoco.mj_jacBody(m, d, None, rot, self.hand)
        jac = np.vstack([0.5 * (left + right)[:, :7], rot[:, :7]])  # [6, 7]
        twist = np.concatenate([v, 0.5 * w])
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), twist)
        action = np.zeros(9)
        action[:7] = dq / 2.0 + self.noise * self.rng.standard_normal(7)
        action[7:] = 1.0  # fingers open
        return np.clip(action, -1.0, 1.0)


KITCHEN_UNSCRIPTED = ("microwave", "kettle", "bottom burner", "top burner", "hinge cabinet")


class CarRacingExpert:
    def __init__(self, robot: CarRacing, rng: np.random.Generator, speed: float = 20.0,
                 lookahead: float = 10.0, steer_noise: float = 0.3, gain: float = 1.2):
        self.robot, self.rng = robot, rng
        self.speed, self.lookahead = speed, lookahead
        self.steer_noise, self.gain = steer_noise, gain
        self.track = np.zeros((0, 2))
        self.noise = 0.0

    def reset(self) -> None:
        """Call after the robot's reset (the track exists from then on)."""
        self.track = self.robot.centre_line()
        self.noise = 0.0

    def action(self) -> np.ndarray:
        x, y, yaw = self.robot.pose()
        forward, _, _ = self.robot.body_twist()
        distances = np.linalg.norm(self.track - np.array([x, y]), axis=1)
        nearest = int(np.argmin(distances))
        steps_ahead = max(1, int(round(self.lookahead / 3.5)))
        tx, ty = self.track[(nearest + steps_ahead) % len(self.track)]
        dx, dy = tx - x, ty - y
        local_y = -math.sin(yaw) * dx + math.cos(yaw) * dy
        distance_sq = dx * dx + dy * dy
        curvature = 2.0 * local_y / max(distance_sq, 1e-6)
        # slowly varying steering noise: a driver who wanders, not white noise the car filters out
        self.noise = 0.9 * self.noise + self.steer_noise * self.rng.standard_normal() * 0.44
        steer = self.gain * curvature * 5.0 + self.noise
        throttle = 0.5 * (self.speed - forward) / self.speed
        return np.clip(np.array([steer, throttle]), -1.0, 1.0)


def make_expert(robot, rng: np.random.Generator):
    if isinstance(robot, PointMaze):
        return PointMazeExpert(robot, rng)
    if isinstance(robot, FrankaKitchen):
        return KitchenExpert(robot, rng)
    if isinstance(robot, CarRacing):
        return CarRacingExpert(robot, rng)
    raise TypeError(f"no demonstrator for {type(robot).__name__}")

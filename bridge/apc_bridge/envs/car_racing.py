"""CarRacing: gymnasium CarRacing-v3 (continuous) on one fixed track, as a car-like robot.

- The track is the same at every reset (the simulator is reseeded with `track_seed`), and the
  96 x 96 pixel observation is never drawn: the node computes its 16-D symbolic observation from
  /odom and /track as a robot with a map would, and drawing costs about 30x in speed.
- /odom (nav_msgs/Odometry): pose of the car in the `map` frame with yaw = the hull's forward
  direction (Box2D's hull angle + pi/2, so the body's x axis points forward, as in ROS);
  twist in the body frame: linear.x forward, linear.y to the left, angular.z the yaw rate.
- /track (nav_msgs/Path, transient-local): the centre line, one pose per track point (about 3.5 m
  apart), yaw along the direction of travel. The half road width is TRACK_WIDTH = 6.667 m.
- Command: /cmd_vel, angular.z = steering in [-1, 1] (positive turns left, as ROS's yaw), linear.x
  = throttle in [-1, 1], negative values brake. The simulator's action is
  (steer, gas, brake) = (-angular.z, max(linear.x, 0), max(-linear.x, 0)).
- Reward: the simulator's own (-0.1 per frame, +1000/N per new tile, -100 off the playfield).
  Success = a lap finished. Truncated after 1000 steps (CarRacing-v3's limit).
"""

import math

import numpy as np
from gymnasium.envs.box2d.car_racing import FPS, TRACK_WIDTH
from gymnasium.envs.box2d.car_racing import CarRacing as GymCarRacing

from ..msgs import Header, Odometry, Path, PoseStamped, Twist, TwistStamped
from . import CommandError, SimRobot, StepOutcome, Topic, finite_values

HALF_ROAD_WIDTH = TRACK_WIDTH


def yaw_quaternion(yaw: float):
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class CarRacing(SimRobot):
    family = "car_racing"
    dt = 1.0 / FPS

    def __init__(self, track_seed: int = 0, seed: int = 0, max_episode_steps: int = 1000):
        del seed  # the track seed fixes everything; there is no other randomness
        self.track_seed = track_seed
        self.max_episode_steps = max_episode_steps
        self.env = GymCarRacing(continuous=True, render_mode=None)
        # step() would draw the 96 x 96 state image every frame; nothing here uses it.
        self.env._render = lambda *args, **kwargs: None
        self.steps = 0
        self.physics_steps = 0
        self.episode_return = 0.0

    def observation_topics(self) -> list[Topic]:
        return [Topic("/odom", Odometry), Topic("/track", Path, latched=True)]

    def command_topic(self, lockstep: bool) -> Topic:
        return Topic("/cmd_vel", TwistStamped if lockstep else Twist)

    def reset(self) -> None:
        self.env.reset(seed=self.track_seed)
        self.steps = 0
        self.episode_return = 0.0

    def step(self, action: np.ndarray) -> StepOutcome:
        steer, throttle = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        sim_action = np.array([-steer, max(throttle, 0.0), max(-throttle, 0.0)])
        _, reward, terminated, _, info = self.env.step(sim_action)
        self.physics_steps += 1
        self.steps += 1
        self.episode_return += reward
        success = bool(info.get("lap_finished", False))
        truncated = not terminated and self.steps >= self.max_episode_steps
        return StepOutcome(float(reward), bool(terminated), truncated, success)

    # --- state ----------------------------------------------------------------------------
    def pose(self) -> tuple[float, float, float]:
        hull = self.env.car.hull
        return float(hull.position[0]), float(hull.position[1]), float(hull.angle) + math.pi / 2

    def body_twist(self) -> tuple[float, float, float]:
        hull = self.env.car.hull
        _, _, yaw = self.pose()
        vx, vy = float(hull.linearVelocity[0]), float(hull.linearVelocity[1])
        forward = vx * math.cos(yaw) + vy * math.sin(yaw)
        left = -vx * math.sin(yaw) + vy * math.cos(yaw)
        return forward, left, float(hull.angularVelocity)

    def centre_line(self) -> np.ndarray:
        """[N, 2] track points in driving order."""
        return np.array([[x, y] for (_a, _b, x, y) in self.env.track])

    def observation_vector(self) -> np.ndarray:
        """(x, y, yaw, v_forward, v_left, yaw_rate): what /odom carries."""
        return np.array(self.pose() + self.body_twist())

    # --- messages -------------------------------------------------------------------------
    def observation_messages(self, header: Header) -> dict:
        x, y, yaw = self.pose()
        forward, left, yaw_rate = self.body_twist()
        odom = Odometry(header=Header(stamp=header.stamp, frame_id="map"), child_frame_id="base_link")
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        q = odom.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_quaternion(yaw)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = forward, left
        odom.twist.twist.angular.z = yaw_rate
        return {"/odom": odom}

    def latched_messages(self, header: Header) -> dict:
        points = self.centre_line()
        path = Path(header=Header(stamp=header.stamp, frame_id="map"))
        for i, (x, y) in enumerate(points):
            nx, ny = points[(i + 1) % len(points)]
            pose = PoseStamped(header=Header(stamp=header.stamp, frame_id="map"))
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            q = pose.pose.orientation
            q.x, q.y, q.z, q.w = yaw_quaternion(math.atan2(ny - y, nx - x))
            path.poses.append(pose)
        return {"/track": path}

    def action_from_command(self, msg) -> np.ndarray:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        if not isinstance(twist, Twist):
            raise CommandError(f"CarRacing takes Twist or TwistStamped, got {type(msg).__name__}")
        return finite_values([twist.angular.z, twist.linear.x], "cmd_vel (angular.z, linear.x)")

    def command_from_action(self, action, header: Header, lockstep: bool):
        twist = Twist()
        twist.angular.z, twist.linear.x = float(action[0]), float(action[1])
        return TwistStamped(header=header, twist=twist) if lockstep else twist

    def zero_action(self) -> np.ndarray:
        return np.zeros(2)

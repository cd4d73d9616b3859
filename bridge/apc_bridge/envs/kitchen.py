"""FrankaKitchen: gymnasium-robotics FrankaKitchen-v1 as a Franka arm plus a kitchen of objects.

Topics (what the simulator's 59-D observation is made of, split the way a real robot would
report it):
- /joint_states (sensor_msgs/JointState): the 9 robot joints by their simulator names
  (`robot:panda0_joint1..7`, `robot:panda0_finger_joint1/2`), position and velocity.
- /object_states (sensor_msgs/JointState): the 14 hinge and slide joints of the objects (knobs,
  burners, light, cabinets, microwave), position and velocity.
- /kettle/odom (nav_msgs/Odometry): the kettle's free joint: pose in the world frame, twist as
  MuJoCo reports a free joint's velocity (linear in the world frame, angular in the body frame).

The node rebuilds the simulator's observation, in this order (`assemble_observation`):
  joint_states.position (9), joint_states.velocity (9), object_states.position (14),
  kettle position (3), kettle orientation as (w, x, y, z) (MuJoCo's order; ROS sends x, y, z, w),
  object_states.velocity (14), kettle linear (3), kettle angular (3)  = 59 numbers.

Command: 9 joint velocities (rad/s for the arm, m/s for the fingers). Lock-step: JointState with
names and the velocity field on /joint_command; free-running: Float64MultiArray in joint order on
/velocity_controller/commands. The simulator's action is velocity / 2, clipped to [-1, 1]
(FrankaEnv scales its action by 2 and integrates it into position targets).

Reward (the paper's dense reward, App. A.2): r_ee = -0.5 |p_ee - p_obj| with p_ee the midpoint of
the two finger bodies and p_obj the task's handle / object site; r_task = -|g_ach - g_des|;
reward = 100 on success (|r_task| < 0.3, gymnasium's BONUS_THRESH), r_ee + r_task otherwise.
The episode terminates on success and is truncated after 280 steps.
"""

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
    BONUS_THRESH,
    OBS_ELEMENT_GOALS,
    OBS_ELEMENT_INDICES,
)

from ..msgs import Float64MultiArray, Header, JointState, MultiArrayDimension, Odometry
from . import CommandError, SimRobot, StepOutcome, Topic, finite_values

gym.register_envs(gymnasium_robotics)

ROBOT_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8)) + (
    "robot:panda0_finger_joint1",
    "robot:panda0_finger_joint2",
)

#: the site each task's end-effector distance is measured to
TASK_SITES = {
    "microwave": "microhandle_site",
    "kettle": "kettle_site",
    "bottom burner": "knob2_site",
    "top burner": "knob4_site",
    "light switch": "light_site",
    "slide cabinet": "slide_site",
    "hinge cabinet": "hinge_site2",
}
TASKS = tuple(TASK_SITES)
EE_DISTANCE_SCALE = 0.5
SUCCESS_BONUS = 100.0
#: FrankaEnv's action-to-velocity scale (act_rng)
VELOCITY_SCALE = 2.0


def task_name(name: str) -> str:
    """`slide_cabinet` or `slide cabinet` -> `slide cabinet`."""
    task = name.replace("_", " ")
    if task not in TASK_SITES:
        raise ValueError(f"unknown FrankaKitchen task {name!r}: expected one of {TASKS}")
    return task


def dense_reward(p_ee, p_obj, achieved, desired) -> tuple[float, bool]:
    """(reward, success) of the paper's dense FrankaKitchen reward."""
    r_ee = -EE_DISTANCE_SCALE * float(np.linalg.norm(np.asarray(p_ee) - np.asarray(p_obj)))
    r_task = -float(np.linalg.norm(np.asarray(achieved) - np.asarray(desired)))
    success = abs(r_task) < BONUS_THRESH
    return (SUCCESS_BONUS if success else r_ee + r_task), success


def assemble_observation(joint_states: JointState, object_states: JointState, kettle: Odometry):
    """The simulator's 59-D observation from the three topics (see the module doc)."""
    by_name = dict(zip(joint_states.name, range(len(joint_states.name))))
    order = [by_name[n] for n in ROBOT_JOINTS]
    q = [joint_states.position[i] for i in order]
    qd = [joint_states.velocity[i] for i in order]
    pose, twist = kettle.pose.pose, kettle.twist.twist
    return np.array(
        q
        + qd
        + list(object_states.position)
        + [pose.position.x, pose.position.y, pose.position.z]
        + [pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z]
        + list(object_states.velocity)
        + [twist.linear.x, twist.linear.y, twist.linear.z]
        + [twist.angular.x, twist.angular.y, twist.angular.z]
    )


class FrankaKitchen(SimRobot):
    family = "franka_kitchen"
    max_episode_steps = 280

    def __init__(self, task: str = "microwave", seed: int = 0, max_episode_steps: int = 280):
        self.task = task_name(task)
        self.max_episode_steps = max_episode_steps
        self.env = gym.make("FrankaKitchen-v1", tasks_to_complete=[self.task]).unwrapped
        self.model, self.data = self.env.model, self.env.data
        self.dt = float(self.env.robot_env.dt)
        m = self.model
        self.object_joints = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in range(m.njnt)
            if m.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
            and j >= len(ROBOT_JOINTS)
        ]
        assert len(self.object_joints) == 14, self.object_joints
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, TASK_SITES[self.task])
        self._fingers = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            for name in ("panda0_leftfinger", "panda0_rightfinger")
        ]
        self._seed = seed
        self._seeded = False
        self._obs = np.zeros(59)
        self.steps = 0
        self.physics_steps = 0

    def observation_topics(self) -> list[Topic]:
        return [
            Topic("/joint_states", JointState),
            Topic("/object_states", JointState),
            Topic("/kettle/odom", Odometry),
        ]

    def command_topic(self, lockstep: bool) -> Topic:
        if lockstep:
            return Topic("/joint_command", JointState)
        return Topic("/velocity_controller/commands", Float64MultiArray)

    def reset(self) -> None:
        obs, _ = self.env.reset(seed=None if self._seeded else self._seed)
        self._seeded = True
        self._obs = obs["observation"].copy()
        self.steps = 0

    def end_effector(self) -> np.ndarray:
        return 0.5 * (self.data.xpos[self._fingers[0]] + self.data.xpos[self._fingers[1]])

    def target(self) -> np.ndarray:
        return self.data.site_xpos[self._site].copy()

    def task_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[OBS_ELEMENT_INDICES[self.task]].copy(), OBS_ELEMENT_GOALS[self.task]

    def step(self, action: np.ndarray) -> StepOutcome:
        obs, _, _, _, _ = self.env.step(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0))
        self.physics_steps += 1
        self.steps += 1
        self._obs = obs["observation"].copy()
        achieved, desired = self.task_state()
        reward, success = dense_reward(self.end_effector(), self.target(), achieved, desired)
        truncated = not success and self.steps >= self.max_episode_steps
        return StepOutcome(reward, success, truncated, success)

    def observation_vector(self) -> np.ndarray:
        return self._obs.copy()

    def observation_messages(self, header: Header) -> dict:
        o = [float(v) for v in self._obs]
        joints = JointState(
            header=Header(stamp=header.stamp, frame_id=""),
            name=list(ROBOT_JOINTS),
            position=o[0:9],
            velocity=o[9:18],
        )
        objects = JointState(
            header=Header(stamp=header.stamp, frame_id=""),
            name=list(self.object_joints),
            position=o[18:32],
            velocity=o[39:53],
        )
        kettle = Odometry(header=Header(stamp=header.stamp, frame_id="world"), child_frame_id="kettle")
        p, q = kettle.pose.pose.position, kettle.pose.pose.orientation
        p.x, p.y, p.z = o[32:35]
        q.w, q.x, q.y, q.z = o[35:39]
        v, w = kettle.twist.twist.linear, kettle.twist.twist.angular
        v.x, v.y, v.z = o[53:56]
        w.x, w.y, w.z = o[56:59]
        return {"/joint_states": joints, "/object_states": objects, "/kettle/odom": kettle}

    def action_from_command(self, msg) -> np.ndarray:
        if isinstance(msg, JointState):
            if len(msg.velocity) != len(msg.name):
                raise CommandError(
                    f"joint command has {len(msg.name)} names but {len(msg.velocity)} velocities"
                )
            by_name = dict(zip(msg.name, msg.velocity))
            unknown = sorted(set(msg.name) - set(ROBOT_JOINTS))
            missing = [n for n in ROBOT_JOINTS if n not in by_name]
            if unknown or missing:
                raise CommandError(f"joint command: unknown joints {unknown}, missing {missing}")
            velocity = [by_name[n] for n in ROBOT_JOINTS]
        elif isinstance(msg, Float64MultiArray):
            if len(msg.data) != len(ROBOT_JOINTS):
                raise CommandError(
                    f"velocity command has {len(msg.data)} values, expected {len(ROBOT_JOINTS)}"
                )
            velocity = list(msg.data)
        else:
            raise CommandError(f"FrankaKitchen takes JointState or Float64MultiArray, got {type(msg).__name__}")
        velocity = finite_values(velocity, "joint velocity command")
        return np.clip(velocity / VELOCITY_SCALE, -1.0, 1.0)

    def command_from_action(self, action, header: Header, lockstep: bool):
        velocity = [float(v) * VELOCITY_SCALE for v in action]
        if lockstep:
            return JointState(header=header, name=list(ROBOT_JOINTS), velocity=velocity)
        layout_dim = MultiArrayDimension(label="joints", size=len(velocity), stride=len(velocity))
        msg = Float64MultiArray(data=velocity)
        msg.layout.dim = [layout_dim]
        return msg

    def zero_action(self) -> np.ndarray:
        return np.zeros(9)

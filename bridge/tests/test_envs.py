"""Each simulated robot publishes what the README documents, and its reward is the paper's."""

import math
import random

import mujoco
import numpy as np
import pytest

from apc_bridge import msgs
from apc_bridge.bag import typestore
from apc_bridge.envs import CommandError, make_robot
from apc_bridge.envs.car_racing import quaternion_yaw
from apc_bridge.envs.kitchen import ROBOT_JOINTS, assemble_observation
from apc_bridge.envs.pointmaze import dense_reward as maze_reward

HEADER = msgs.Header(stamp=msgs.Time(sec=12, nanosec=34))


def over_the_wire(msg):
    """What a subscriber decodes: serialise to CDR and back through rosbags' Jazzy types."""
    store = typestore()
    name = msgs.ros_type_name(type(msg))
    decoded = store.deserialize_cdr(msg.serialize(), name)
    return type(msg).deserialize(store.serialize_cdr(decoded, name))


# --- PointMaze -------------------------------------------------------------------------------


def test_pointmaze_odom_carries_position_and_velocity():
    robot = make_robot("pointmaze", goal="bottom_right", seed=3)
    robot.reset()
    for _ in range(15):
        robot.step(np.array([0.8, -0.4]))
    obs = robot.observation_vector()
    assert obs.shape == (4,)
    odom = over_the_wire(robot.observation_messages(HEADER)["/odom"])
    assert odom.header.stamp == HEADER.stamp and odom.header.frame_id == "odom"
    got = [odom.pose.pose.position.x, odom.pose.pose.position.y,
           odom.twist.twist.linear.x, odom.twist.twist.linear.y]
    assert got == pytest.approx(obs.tolist(), abs=0)
    assert obs[2] > 0.5 and obs[3] < -0.2, "the force moved the point the way it was pushed"


def test_pointmaze_starts_in_the_centre_cells():
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    for _ in range(10):
        robot.reset()
        row, col = robot.cell_of(robot.observation_vector()[:2])
        assert 4 <= row <= 6 and 4 <= col <= 6


def test_pointmaze_reward_is_exp_minus_distance_minus_one():
    assert maze_reward([0.0, 0.0], [3.0, 4.0]) == (pytest.approx(math.exp(-5.0) - 1.0), False)
    assert maze_reward([1.0, 1.0], [1.0, 1.49])[1] is True
    assert maze_reward([1.0, 1.0], [1.0, 1.51])[1] is False
    robot = make_robot("pointmaze", goal="top_right", seed=1)
    robot.reset()
    outcome = robot.step(np.array([1.0, 1.0]))
    x, y = robot.observation_vector()[:2]
    gx, gy = robot.goal
    assert outcome.reward == pytest.approx(math.exp(-math.hypot(x - gx, y - gy)) - 1.0)
    assert not outcome.terminated and not outcome.truncated


def test_pointmaze_truncates_after_200_steps():
    robot = make_robot("pointmaze", goal="top_left", seed=0)
    robot.reset()
    outcomes = [robot.step(np.zeros(2)) for _ in range(200)]
    assert not any(o.truncated for o in outcomes[:-1]) and outcomes[-1].truncated
    assert not outcomes[-1].terminated


def test_pointmaze_rejects_non_finite_commands():
    robot = make_robot("pointmaze")
    twist = msgs.Twist(linear=msgs.Vector3(x=float("nan")))
    with pytest.raises(CommandError, match="non-finite"):
        robot.action_from_command(twist)


# --- FrankaKitchen ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kitchen():
    robot = make_robot("franka_kitchen", task="slide_cabinet", seed=0)
    robot.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        robot.step(rng.uniform(-1, 1, 9))
    return robot


def test_kitchen_three_topics_assemble_to_the_simulators_observation(kitchen):
    published = kitchen.observation_messages(HEADER)
    assert sorted(published) == ["/joint_states", "/kettle/odom", "/object_states"]
    joints, objects, kettle = (over_the_wire(published[t])
                               for t in ("/joint_states", "/object_states", "/kettle/odom"))
    assert joints.name == list(ROBOT_JOINTS)
    assert len(joints.position) == len(joints.velocity) == 9
    assert len(objects.name) == len(objects.position) == len(objects.velocity) == 14
    assert "microwave" in objects.name and "slide_cabinet" in objects.name
    observation = assemble_observation(joints, objects, kettle)
    assert observation.shape == (59,)
    np.testing.assert_array_equal(observation, kitchen.observation_vector())


def test_kitchen_joint_states_are_matched_by_name_not_position(kitchen):
    joints = kitchen.observation_messages(HEADER)["/joint_states"]
    order = list(range(9))
    random.Random(1).shuffle(order)
    shuffled = msgs.JointState(
        name=[joints.name[i] for i in order],
        position=[joints.position[i] for i in order],
        velocity=[joints.velocity[i] for i in order],
    )
    published = kitchen.observation_messages(HEADER)
    a = assemble_observation(joints, published["/object_states"], published["/kettle/odom"])
    b = assemble_observation(shuffled, published["/object_states"], published["/kettle/odom"])
    np.testing.assert_array_equal(a, b)


def test_kitchen_joint_command_by_name_and_its_errors(kitchen):
    names = list(reversed(ROBOT_JOINTS))
    velocities = [0.1 * (i + 1) for i in range(9)]  # rad/s, in reversed order
    action = kitchen.action_from_command(msgs.JointState(name=names, velocity=velocities))
    expected = [v / 2.0 for v in reversed(velocities)]
    assert action.tolist() == pytest.approx(expected)
    with pytest.raises(CommandError, match="missing"):
        kitchen.action_from_command(msgs.JointState(name=names[:8], velocity=velocities[:8]))
    with pytest.raises(CommandError, match="unknown"):
        kitchen.action_from_command(
            msgs.JointState(name=names[:8] + ["elbow"], velocity=velocities))
    with pytest.raises(CommandError, match="8 values"):
        kitchen.action_from_command(msgs.Float64MultiArray(data=[0.0] * 8))
    with pytest.raises(CommandError, match="non-finite"):
        kitchen.action_from_command(msgs.Float64MultiArray(data=[0.0] * 8 + [float("inf")]))


def _hand_reward(robot):
    m, d = robot.model, robot.data
    left = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "panda0_leftfinger")]
    right = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "panda0_rightfinger")]
    handle = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "slide_site")]
    slide = d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "slide_cabinet")]]
    r_ee = -0.5 * np.linalg.norm((left + right) / 2 - handle)
    r_task = -abs(slide - 0.37)
    return (100.0, True) if abs(r_task) < 0.3 else (r_ee + r_task, False)


def test_kitchen_dense_reward_equals_a_hand_calculation():
    robot = make_robot("franka_kitchen", task="slide cabinet", seed=2)
    robot.reset()
    outcome = robot.step(np.full(9, 0.3))
    reward, success = _hand_reward(robot)
    assert not success and outcome.reward == pytest.approx(reward)
    assert -3.0 < outcome.reward < 0.0
    # open the cabinet by hand: the next step is a success, worth the bonus, and terminal
    joint = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_JOINT, "slide_cabinet")
    robot.data.qpos[robot.model.jnt_qposadr[joint]] = 0.36
    mujoco.mj_forward(robot.model, robot.data)
    outcome = robot.step(np.zeros(9))
    assert _hand_reward(robot) == (100.0, True)
    assert outcome.reward == 100.0 and outcome.success and outcome.terminated


# --- CarRacing -------------------------------------------------------------------------------


def test_car_track_is_identical_across_resets_and_instances():
    robot = make_robot("car_racing", track_seed=5)
    robot.reset()
    first = robot.centre_line()
    for _ in range(20):
        robot.step(np.array([0.3, 0.5]))
    robot.reset()
    np.testing.assert_array_equal(first, robot.centre_line())
    other = make_robot("car_racing", track_seed=5)
    other.reset()
    np.testing.assert_array_equal(first, other.centre_line())
    different = make_robot("car_racing", track_seed=6)
    different.reset()
    assert different.centre_line().shape != first.shape or not np.allclose(
        different.centre_line(), first)


def test_car_odom_is_the_pose_and_body_frame_twist():
    robot = make_robot("car_racing")
    robot.reset()
    for _ in range(40):
        robot.step(np.array([0.0, 0.6]))  # straight ahead
    for _ in range(10):
        robot.step(np.array([0.8, 0.2]))  # then left
    odom = over_the_wire(robot.observation_messages(HEADER)["/odom"])
    hull = robot.env.car.hull
    yaw = quaternion_yaw(odom.pose.pose.orientation)
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == pytest.approx(
        (hull.position[0], hull.position[1]))
    assert math.cos(yaw - (hull.angle + math.pi / 2)) == pytest.approx(1.0)
    vx, vy = hull.linearVelocity
    forward = odom.twist.twist.linear.x
    left = odom.twist.twist.linear.y
    assert forward == pytest.approx(vx * math.cos(yaw) + vy * math.sin(yaw))
    assert left == pytest.approx(-vx * math.sin(yaw) + vy * math.cos(yaw))
    assert forward > 5.0 and abs(left) < forward, "mostly forward after driving straight"
    assert odom.twist.twist.angular.z > 0.0, "positive steering turns left (counter-clockwise)"


def test_car_track_path_follows_the_centre_line():
    robot = make_robot("car_racing")
    robot.reset()
    path = over_the_wire(robot.latched_messages(HEADER)["/track"])
    line = robot.centre_line()
    assert len(path.poses) == len(line) > 100
    for i in (0, 10, 50):
        pose = path.poses[i].pose
        assert (pose.position.x, pose.position.y) == pytest.approx(tuple(line[i]))
        nxt = line[i + 1] - line[i]
        assert quaternion_yaw(pose.orientation) == pytest.approx(math.atan2(nxt[1], nxt[0]))


def test_car_reward_is_the_simulators_own():
    robot = make_robot("car_racing")
    robot.reset()
    first = robot.step(np.zeros(2))
    tiles = robot.env.tile_visited_count
    assert first.reward == pytest.approx(1000.0 * tiles / len(robot.env.track) - 0.1)
    assert [robot.step(np.zeros(2)).reward for _ in range(3)] == pytest.approx([-0.1] * 3)


def test_car_throttle_below_zero_brakes():
    robot = make_robot("car_racing")
    robot.reset()
    for _ in range(40):
        robot.step(np.array([0.0, 1.0]))
    fast = robot.body_twist()[0]
    for _ in range(20):
        robot.step(np.array([0.0, -1.0]))
    assert robot.body_twist()[0] < 0.5 * fast

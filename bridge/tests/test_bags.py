"""Every shipped demonstration bag opens with rosbags and holds what bags/bags.yaml lists."""

import pathlib

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from apc_bridge.bag import BagRecorder, typestore
from apc_bridge.msgs import Header, StepFeedback, Time, Twist, TwistStamped
from apc_bridge.shipped import SHIPPED
from apc_bridge.transport import RELIABLE

BAGS = pathlib.Path(__file__).resolve().parents[2] / "bags"
MANIFEST = yaml.safe_load((BAGS / "bags.yaml").read_text())


def test_the_manifest_lists_every_shipped_bag_and_they_fit_in_60_mb():
    assert sorted(MANIFEST) == sorted(SHIPPED)
    total = sum(f.stat().st_size for f in BAGS.rglob("*") if f.is_file())
    assert total < 60 * 1024 * 1024


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_bag_opens_and_holds_the_listed_topics_and_counts(name):
    entry = MANIFEST[name]
    path = BAGS / name
    metadata = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["version"] == 8 and metadata["storage_identifier"] == "mcap"
    assert "ros_distro" in metadata and metadata["compression_mode"] == ""
    with AnyReader([path], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == entry["messages"]
        feedback = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages([c for c in reader.connections if c.topic == "/apc/step"])
        ]
        command_topic = next(c for c in reader.connections
                             if c.topic in ("/cmd_vel", "/joint_command"))
        command_stamps = []
        for c, _, raw in reader.messages([command_topic]):
            msg = reader.deserialize(raw, c.msgtype)
            command_stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    starts = [f for f in feedback if f.step == 0]
    assert len(starts) == entry["episodes"]
    ends = [f for f in feedback if f.terminated or f.truncated]
    assert len(ends) == entry["episodes"]
    returns = np.zeros(entry["episodes"])
    for f in feedback:
        returns[f.episode] += f.reward
    assert returns.mean() == pytest.approx(entry["mean_return"], abs=1e-3)
    assert np.mean([f.success for f in ends]) == pytest.approx(entry["success_rate"], abs=1e-3)
    # every command answers an observation that is not the last of its episode
    answerable = {f.header.stamp.sec * 10**9 + f.header.stamp.nanosec
                  for f in feedback if not (f.terminated or f.truncated)}
    assert set(command_stamps) == answerable and len(command_stamps) == len(answerable)


def test_recorder_writes_a_bag_rosbags_reads_back(tmp_path):
    path = tmp_path / "small"
    recorder = BagRecorder(path, [("/cmd_vel", TwistStamped, RELIABLE),
                                  ("/apc/step", StepFeedback, RELIABLE)])
    for k in range(3):
        header = Header(stamp=Time.from_ns(1_000 + k))
        twist = Twist()
        twist.linear.x = 0.5 * k
        recorder.write("/cmd_vel", TwistStamped(header=header, twist=twist), 1_000 + k)
        recorder.write("/apc/step", StepFeedback(header=header, reward=-k, step=k), 1_000 + k)
    recorder.close()
    with AnyReader([path], default_typestore=typestore()) as reader:
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    twists = [m.twist.linear.x for topic, _, m in got if topic == "/cmd_vel"]
    rewards = [m.reward for topic, _, m in got if topic == "/apc/step"]
    assert twists == [0.0, 0.5, 1.0] and rewards == [0.0, -1.0, -2.0]
    assert [t for topic, t, _ in got if topic == "/cmd_vel"] == [1000, 1001, 1002]
    with pytest.raises(FileExistsError):
        BagRecorder(path, [])

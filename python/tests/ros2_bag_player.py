"""Publishes a ROS 2 bag to ``uibo-node`` with Eclipse Cyclone DDS, faster than real time and
with the stamps unchanged, for ``test_node.py``'s equivalence test (``uibo replay`` on the bag
and the node fed the same bag must make the same observations).

Like ``ros2_peer.py`` it runs inside a network namespace with only ``lo`` and starts the node
itself. The bag is read with ``rosbags`` from the schemas it carries; each message becomes the
Cyclone struct of its type and is published on the DDS topic of its ROS 2 topic, in log-time
order, paced at ``--rate`` times the bag's time. Both topics are reliable with the writer
keeping all samples, so nothing is lost on the way. When the node's state shows it has taken
every IMU message, the player sends ``shutdown`` and writes a JSON report.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros2_peer  # noqa: E402  (sets CYCLONEDDS_URI before cyclonedds is imported)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from ros2_types import (  # noqa: E402
    Header,
    Imu,
    Odometry,
    Point,
    Pose,
    PoseWithCovariance,
    Quaternion,
    String,
    Time,
    Twist,
    TwistWithCovariance,
    Vector3,
)


def header(h) -> Header:
    return Header(stamp=Time(sec=int(h.stamp.sec), nanosec=int(h.stamp.nanosec)),
                  frame_id=h.frame_id)


def vector3(v) -> Vector3:
    return Vector3(x=float(v.x), y=float(v.y), z=float(v.z))


def quaternion(q) -> Quaternion:
    return Quaternion(x=float(q.x), y=float(q.y), z=float(q.z), w=float(q.w))


def imu(m) -> Imu:
    return Imu(header=header(m.header), orientation=quaternion(m.orientation),
               orientation_covariance=[float(v) for v in m.orientation_covariance],
               angular_velocity=vector3(m.angular_velocity),
               angular_velocity_covariance=[float(v) for v in m.angular_velocity_covariance],
               linear_acceleration=vector3(m.linear_acceleration),
               linear_acceleration_covariance=[float(v) for v in m.linear_acceleration_covariance])


def odometry(m) -> Odometry:
    p = m.pose.pose
    return Odometry(
        header=header(m.header), child_frame_id=m.child_frame_id,
        pose=PoseWithCovariance(
            pose=Pose(position=Point(x=float(p.position.x), y=float(p.position.y),
                                     z=float(p.position.z)),
                      orientation=quaternion(p.orientation)),
            covariance=[float(v) for v in m.pose.covariance]),
        twist=TwistWithCovariance(
            twist=Twist(linear=vector3(m.twist.twist.linear), angular=vector3(m.twist.twist.angular)),
            covariance=[float(v) for v in m.twist.covariance]))


def main() -> int:
    from rosbags.highlevel import AnyReader

    ap = argparse.ArgumentParser()
    ap.add_argument("--node", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--bag", required=True)
    ap.add_argument("--imu-topic", required=True)
    ap.add_argument("--pose-topic", required=True)
    ap.add_argument("--report", required=True)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--node-arg", action="append", default=[])
    args = ap.parse_args()
    report: dict = {"interfaces": ros2_peer.only_loopback()}

    node = subprocess.Popen([args.node, "--config", args.config, *args.node_arg],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        dp = DomainParticipant(0)
        keep_all = Qos(Policy.Reliability.Reliable(max_blocking_time=10_000_000_000),
                       Policy.Durability.Volatile, Policy.History.KeepAll)
        latched = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
                      Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
        imu_w = DataWriter(dp, Topic(dp, "rt" + args.imu_topic, Imu), qos=keep_all)
        pose_w = DataWriter(dp, Topic(dp, "rt" + args.pose_topic, Odometry), qos=keep_all)
        control_w = DataWriter(dp, Topic(dp, "rt/uibo/control", String), qos=Qos(
            Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
            Policy.History.KeepLast(10)))
        state_r = DataReader(dp, Topic(dp, "rt/uibo/state", String), qos=latched)
        deadline = time.monotonic() + 30
        while not (imu_w.get_matched_subscriptions() and pose_w.get_matched_subscriptions()):
            if node.poll() is not None or time.monotonic() > deadline:
                raise SystemExit("the node did not appear within 30 s")
            time.sleep(0.05)
        sent = {"imu": 0, "poses": 0}
        start = time.monotonic()
        first = None
        last_stamp = 0.0
        with AnyReader([Path(args.bag)]) as reader:
            conns = [c for c in reader.connections if c.topic in (args.imu_topic, args.pose_topic)]
            for conn, log_ns, raw in reader.messages(connections=conns):
                m = reader.deserialize(raw, conn.msgtype)
                first = log_ns if first is None else first
                ahead = (log_ns - first) / 1e9 / args.rate - (time.monotonic() - start)
                if ahead > 0:
                    time.sleep(ahead)
                if conn.topic == args.imu_topic:
                    imu_w.write(imu(m))
                    sent["imu"] += 1
                else:
                    pose_w.write(odometry(m))
                    sent["poses"] += 1
                last_stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        report["wall_s"] = time.monotonic() - start
        # Wait until the node has taken every message, then stop it.
        state = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            for s in state_r.take(N=10):
                if isinstance(s, String):
                    state = json.loads(s.data)
            if state and state["counters"]["imu"] >= sent["imu"] \
                    and state["counters"]["poses"] >= sent["poses"]:
                break
            time.sleep(0.05)
        report.update({"sent": sent, "last_stamp": last_stamp, "state": state})
        control_w.write(String(data="shutdown"))
        node.wait(timeout=30)
    finally:
        ros2_peer.end_node(node, report, Path(args.report))
    return 0


if __name__ == "__main__":
    sys.exit(main())

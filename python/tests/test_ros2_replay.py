"""`uibo replay` on a ROS 2 bag written by the third-party `rosbags` package.

The bag holds a deterministic vertical acceleration, so the vibration estimates `uibo replay`
writes to observations.csv can be checked against RMS values computed here by hand, with the
estimator's rules (METHOD.md §7): a sliding window of `WINDOW` samples of `a_z - g`, posted at
`RATE` Hz once the window is full, only while the speed is within [0.4, 0.7] m/s.
"""

from __future__ import annotations

import csv
import math
import subprocess
from pathlib import Path

import pytest

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
G = 9.80665
WINDOW = 10
RATE = 2.0
IMU_HZ = 100
ODOM_HZ = 10
DURATION = 10.0
SPEED = 0.5
T0 = 1_700_000_000  # header stamp of the first message (s)
COV = (0.04, 0.01, 0.09)  # cov_xx, cov_xy, cov_yy


def accel(k: int) -> float:
    """A deterministic, non-periodic vertical acceleration minus gravity."""
    return 0.5 * math.sin(0.37 * k) + 0.05 * (k % 11) - 0.2


def stamp(typestore, ns: int):
    Time = typestore.types["builtin_interfaces/msg/Time"]
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_bag(path: Path) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header = T["std_msgs/msg/Header"]
    Imu = T["sensor_msgs/msg/Imu"]
    Odometry = T["nav_msgs/msg/Odometry"]
    Quaternion = T["geometry_msgs/msg/Quaternion"]
    Vector3 = T["geometry_msgs/msg/Vector3"]
    Point = T["geometry_msgs/msg/Point"]
    Pose = T["geometry_msgs/msg/Pose"]
    PoseWithCovariance = T["geometry_msgs/msg/PoseWithCovariance"]
    Twist = T["geometry_msgs/msg/Twist"]
    TwistWithCovariance = T["geometry_msgs/msg/TwistWithCovariance"]
    import numpy as np

    cov = np.zeros(36)
    cov[0], cov[1], cov[6], cov[7] = COV[0], COV[1], COV[1], COV[2]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        imu_conn = writer.add_connection("/imu", Imu.__msgtype__, typestore=ts)
        odom_conn = writer.add_connection("/odom", Odometry.__msgtype__, typestore=ts)
        n = int(DURATION * IMU_HZ)
        for k in range(n):
            ns = T0 * 1_000_000_000 + k * (1_000_000_000 // IMU_HZ)
            t = k / IMU_HZ
            if k % (IMU_HZ // ODOM_HZ) == 0:
                odom = Odometry(
                    header=Header(stamp=stamp(ts, ns), frame_id="map"),
                    child_frame_id="base_link",
                    pose=PoseWithCovariance(
                        pose=Pose(
                            position=Point(x=SPEED * t, y=1.0, z=0.0),
                            orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                        ),
                        covariance=cov,
                    ),
                    twist=TwistWithCovariance(
                        twist=Twist(
                            linear=Vector3(x=SPEED, y=0.0, z=0.0),
                            angular=Vector3(x=0.0, y=0.0, z=0.0),
                        ),
                        covariance=np.zeros(36),
                    ),
                )
                writer.write(odom_conn, ns, ts.serialize_cdr(odom, Odometry.__msgtype__))
            imu = Imu(
                header=Header(stamp=stamp(ts, ns), frame_id="imu_link"),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.zeros(9),
                angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=Vector3(x=0.0, y=0.0, z=G + accel(k)),
                linear_acceleration_covariance=np.zeros(9),
            )
            writer.write(imu_conn, ns, ts.serialize_cdr(imu, Imu.__msgtype__))


def expected_estimates() -> list[tuple[float, float]]:
    """(t since T0, RMS) of every posted estimate, by hand."""
    out = []
    last = None
    n = int(DURATION * IMU_HZ)
    # the last odometry pose is at t = (n - IMU_HZ/ODOM_HZ)/IMU_HZ; later estimates are unpaired
    last_pose = (n - IMU_HZ // ODOM_HZ) / IMU_HZ
    for k in range(WINDOW - 1, n):
        t = k / IMU_HZ
        if last is not None and t - last < 1.0 / RATE - 1e-9:
            continue
        last = t
        window = [accel(j) for j in range(k - WINDOW + 1, k + 1)]
        if t <= last_pose + 1e-9:
            out.append((t, math.sqrt(sum(a * a for a in window) / WINDOW)))
    return out


def test_replay_of_a_rosbags_bag_posts_the_hand_computed_rms_values(tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    write_bag(bag_dir)
    (mcap_file,) = sorted(bag_dir.glob("*.mcap"))
    out = tmp_path / "out"
    subprocess.run(
        [
            "cargo", "run", "-q", "-p", "uibo-cli", "--",
            "replay", str(mcap_file),
            "--imu-topic", "/imu",
            "--pose-topic", "/odom",
            "--window", str(WINDOW),
            "--rate-hz", str(RATE),
            "--out", str(out),
            "--quiet",
        ],
        cwd=ROOT,
        check=True,
    )
    with open(out / "observations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    expected = expected_estimates()
    # 10 s at 2 Hz from the first full window (0.09 s) to the last pose (9.9 s): 20 estimates
    assert len(expected) == 20
    assert len(rows) == len(expected)
    for row, (t, rms) in zip(rows, expected):
        assert float(row["t"]) - T0 == pytest.approx(t, abs=1e-6)
        assert float(row["vibration"]) == pytest.approx(rms, rel=1e-12)
        # poses move along x at SPEED: the interpolated mean at t is SPEED·t
        assert float(row["x"]) == pytest.approx(SPEED * t, abs=1e-9)
        assert float(row["y"]) == pytest.approx(1.0, abs=1e-12)
        assert (float(row["cov_xx"]), float(row["cov_xy"]), float(row["cov_yy"])) == pytest.approx(COV)
    with open(out / "map.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header == ["x", "y", "uncertain_mean", "uncertain_std", "standard_mean", "standard_std"]


def test_a_simulated_bag_is_read_by_rosbags_from_its_own_schemas_and_replays(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "sim.mcap"
    subprocess.run(
        [
            "cargo", "run", "-q", "-p", "uibo-cli", "--",
            "simulate-bag", "--out", str(bag), "--lanes", "1", "--single-pass",
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    counts: dict[str, int] = {}
    # no default typestore: rosbags must parse the ros2msg schemas the bag carries
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {
            "/imu/data": "sensor_msgs/msg/Imu",
            "/odometry/filtered": "nav_msgs/msg/Odometry",
            "/ground_truth/odom": "nav_msgs/msg/Odometry",
        }
        for conn, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert timestamp == stamp_ns
            if conn.topic == "/odometry/filtered":
                cov = msg.pose.covariance
                assert cov[0] == cov[7] > 0.0 and cov[1] == cov[6] == 0.0
                assert msg.twist.twist.linear.x == pytest.approx(0.55)
    # one 30 m lane at 0.55 m/s: 54.5 s, IMU at 200 Hz, odometry at 20 Hz
    assert counts["/imu/data"] == 10910
    assert counts["/odometry/filtered"] == counts["/ground_truth/odom"] == 1091

    out = tmp_path / "out"
    subprocess.run(
        [
            "cargo", "run", "-q", "-p", "uibo-cli", "--",
            "replay", str(bag), "--imu-topic", "/imu/data", "--pose-topic", "/odometry/filtered",
            "--out", str(out), "--quiet",
        ],
        cwd=ROOT,
        check=True,
    )
    from mcap.reader import make_reader

    with open(out / "map.mcap", "rb") as f:
        topics = {
            (channel.topic, schema.name)
            for schema, channel, _ in make_reader(f, validate_crcs=True).iter_messages()
        }
    assert topics == {
        ("/map", "foxglove.Grid"),
        ("/observations", "foxglove.PointCloud"),
        ("/path", "foxglove.PosesInFrame"),
    }

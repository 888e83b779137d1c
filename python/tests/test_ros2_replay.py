"""`uibo replay` on a ROS 2 bag written by the third-party `rosbags` package.

The bag holds a deterministic vertical acceleration, so the vibration estimates `uibo replay`
writes to observations.csv can be checked against RMS values computed here by hand, with the
estimator's rules (docs/method.md §7): a sliding window of `WINDOW` samples of `a_z - g`, posted at
`RATE` Hz once the window is full, only while the speed is within [0.4, 0.7] m/s.

The same data is also written with the pose as `geometry_msgs/msg/PoseWithCovarianceStamped`
and serialised big-endian (CDR_BE), which `uibo replay` must decode to the same outputs.

`rosbags` and `mcap` (requirements-test.txt) are imported where they are used, and a missing
cargo fails the tests: nothing here skips.
"""

from __future__ import annotations

import csv
import math
import subprocess
from pathlib import Path

import pytest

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
POSE_TYPES = {
    "odometry": "nav_msgs/msg/Odometry",
    "pose-with-covariance": "geometry_msgs/msg/PoseWithCovarianceStamped",
}


def uibo_cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    """Runs the uibo CLI of this checkout (rust_builds.py)."""
    from rust_builds import uibo_command

    return subprocess.run([*uibo_command(), *args], cwd=ROOT, check=True, **kwargs)


def accel(k: int) -> float:
    """A deterministic, non-periodic vertical acceleration minus gravity."""
    return 0.5 * math.sin(0.37 * k) + 0.05 * (k % 11) - 0.2


def stamp(typestore, ns: int):
    Time = typestore.types["builtin_interfaces/msg/Time"]
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_bag(
    path: Path,
    pose_type: str = "odometry",
    little_endian: bool = True,
    lead_pose: bool = False,
) -> None:
    """IMU at `IMU_HZ` on /imu and poses moving along x at `SPEED` at `ODOM_HZ` on /odom, as
    `pose_type` (see POSE_TYPES), every message CDR in the given byte order. `lead_pose` adds
    one pose a pose period before the first IMU sample, so the speed is known from the start
    also for a pose type without a twist (whose speed comes from consecutive poses)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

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
    PoseWithCovarianceStamped = T["geometry_msgs/msg/PoseWithCovarianceStamped"]
    Twist = T["geometry_msgs/msg/Twist"]
    TwistWithCovariance = T["geometry_msgs/msg/TwistWithCovariance"]
    import numpy as np

    cov = np.zeros(36)
    cov[0], cov[1], cov[6], cov[7] = COV[0], COV[1], COV[1], COV[2]
    pose_msgtype = POSE_TYPES[pose_type]

    def pose_message(ns: int, t: float):
        header = Header(stamp=stamp(ts, ns), frame_id="map")
        pose = PoseWithCovariance(
            pose=Pose(
                position=Point(x=SPEED * t, y=1.0, z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=cov,
        )
        if pose_type == "pose-with-covariance":
            return PoseWithCovarianceStamped(header=header, pose=pose)
        return Odometry(
            header=header,
            child_frame_id="base_link",
            pose=pose,
            twist=TwistWithCovariance(
                twist=Twist(
                    linear=Vector3(x=SPEED, y=0.0, z=0.0),
                    angular=Vector3(x=0.0, y=0.0, z=0.0),
                ),
                covariance=np.zeros(36),
            ),
        )

    def cdr(message, msgtype: str) -> bytes:
        raw = ts.serialize_cdr(message, msgtype, little_endian=little_endian)
        # encapsulation header: 0x0000 CDR_BE, 0x0001 CDR_LE
        assert bytes(raw[:2]) == (b"\x00\x01" if little_endian else b"\x00\x00")
        return raw

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        imu_conn = writer.add_connection("/imu", Imu.__msgtype__, typestore=ts)
        odom_conn = writer.add_connection("/odom", pose_msgtype, typestore=ts)
        n = int(DURATION * IMU_HZ)
        period = IMU_HZ // ODOM_HZ
        if lead_pose:
            ns = T0 * 1_000_000_000 - period * (1_000_000_000 // IMU_HZ)
            writer.write(odom_conn, ns, cdr(pose_message(ns, -period / IMU_HZ), pose_msgtype))
        for k in range(n):
            ns = T0 * 1_000_000_000 + k * (1_000_000_000 // IMU_HZ)
            t = k / IMU_HZ
            if k % period == 0:
                writer.write(odom_conn, ns, cdr(pose_message(ns, t), pose_msgtype))
            imu = Imu(
                header=Header(stamp=stamp(ts, ns), frame_id="imu_link"),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.zeros(9),
                angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=Vector3(x=0.0, y=0.0, z=G + accel(k)),
                linear_acceleration_covariance=np.zeros(9),
            )
            writer.write(imu_conn, ns, cdr(imu, Imu.__msgtype__))


def expected_estimates(speed_known_from: float = 0.0) -> list[tuple[float, float]]:
    """(t since T0, RMS) of every posted estimate, by hand; before `speed_known_from` (s) the
    speed is unknown, so nothing is posted."""
    out = []
    last = None
    n = int(DURATION * IMU_HZ)
    # the last odometry pose is at t = (n - IMU_HZ/ODOM_HZ)/IMU_HZ; later estimates are unpaired
    last_pose = (n - IMU_HZ // ODOM_HZ) / IMU_HZ
    for k in range(WINDOW - 1, n):
        t = k / IMU_HZ
        if t < speed_known_from - 1e-9:
            continue
        if last is not None and t - last < 1.0 / RATE - 1e-9:
            continue
        last = t
        window = [accel(j) for j in range(k - WINDOW + 1, k + 1)]
        if t <= last_pose + 1e-9:
            out.append((t, math.sqrt(sum(a * a for a in window) / WINDOW)))
    return out


def replay(bag_dir: Path, out: Path, pose_type: str = "odometry") -> dict[str, bytes]:
    """`uibo replay` of the bag in `bag_dir`; its output files by name."""
    (mcap_file,) = sorted(bag_dir.glob("*.mcap"))
    uibo_cli(
        "replay", str(mcap_file),
        "--imu-topic", "/imu",
        "--pose-topic", "/odom",
        "--pose-type", pose_type,
        "--window", str(WINDOW),
        "--rate-hz", str(RATE),
        "--out", str(out),
        "--quiet",
    )
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


def check_observations_by_hand(out: Path, expected: list | None = None) -> None:
    """observations.csv holds the hand-computed estimates, paired with the poses written."""
    with open(out / "observations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if expected is None:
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


def test_replay_of_a_rosbags_bag_posts_the_hand_computed_rms_values(tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    write_bag(bag_dir)
    replay(bag_dir, tmp_path / "out")
    check_observations_by_hand(tmp_path / "out")


def read_back(bag_dir: Path) -> dict[str, list]:
    """Every message of the bag by topic, as (encapsulation header, decoded message), read
    back by rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list] = {}
    with Reader(bag_dir) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (bytes(raw[:4]), conn.msgtype, ts.deserialize_cdr(raw, conn.msgtype))
            )
    return out


@pytest.fixture(scope="module")
def reference_replay(tmp_path_factory) -> dict[str, bytes]:
    """The outputs for the little-endian bag with nav_msgs/msg/Odometry poses (and a lead
    pose, as the bags compared with it)."""
    d = tmp_path_factory.mktemp("reference")
    write_bag(d / "bag", lead_pose=True)
    files = replay(d / "bag", d / "out")
    check_observations_by_hand(d / "out")
    return files


@pytest.mark.parametrize(
    "pose_type,little_endian",
    [("odometry", False), ("pose-with-covariance", True), ("pose-with-covariance", False)],
    ids=["odometry-cdr-be", "pose-with-covariance-cdr-le", "pose-with-covariance-cdr-be"],
)
def test_big_endian_cdr_and_pose_with_covariance_stamped_replay_like_little_endian_odometry(
    tmp_path: Path, reference_replay, pose_type: str, little_endian: bool
) -> None:
    bag_dir = tmp_path / "bag"
    write_bag(bag_dir, pose_type=pose_type, little_endian=little_endian, lead_pose=True)
    # The bag is what it claims to be, read back by rosbags: the pose type, the byte order
    # (encapsulation 0x0000 CDR_BE / 0x0001 CDR_LE) and the values written.
    messages = read_back(bag_dir)
    header = b"\x00\x01\x00\x00" if little_endian else b"\x00\x00\x00\x00"
    assert {h for topic in messages.values() for h, _, _ in topic} == {header}
    assert {t for _, t, _ in messages["/odom"]} == {POSE_TYPES[pose_type]}
    assert len(messages["/odom"]) == 1 + int(DURATION * ODOM_HZ)
    assert len(messages["/imu"]) == int(DURATION * IMU_HZ)
    for k, (_, _, m) in enumerate(messages["/odom"]):
        t = (k - 1) / ODOM_HZ
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == pytest.approx((SPEED * t, 1.0))
        c = m.pose.covariance
        assert (c[0], c[1], c[6], c[7]) == COV[:2] + COV[1:]
    assert [m.linear_acceleration.z for _, _, m in messages["/imu"]] == [
        G + accel(k) for k in range(int(DURATION * IMU_HZ))
    ]

    out = tmp_path / "out"
    files = replay(bag_dir, out, pose_type)
    check_observations_by_hand(out)
    assert sorted(files) == sorted(reference_replay)
    for name, data in reference_replay.items():
        assert files[name] == data, f"{name} differs from the little-endian Odometry bag's"


def test_pose_with_covariance_stamped_speed_comes_from_consecutive_poses(tmp_path: Path) -> None:
    """Without a twist the speed is unknown until the second pose (t = 0.1 s; at equal
    stamps the pose is written before the IMU sample), so the first estimate is posted then,
    not at the first full window (0.09 s), and every 1/RATE s after it."""
    bag_dir = tmp_path / "bag"
    write_bag(bag_dir, pose_type="pose-with-covariance")
    replay(bag_dir, tmp_path / "out", "pose-with-covariance")
    expected = expected_estimates(speed_known_from=1 / ODOM_HZ)
    assert [round(t, 9) for t, _ in expected] == [round(0.1 + 0.5 * j, 9) for j in range(20)]
    check_observations_by_hand(tmp_path / "out", expected)


def test_a_simulated_bag_is_read_by_rosbags_from_its_own_schemas_and_replays(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "sim.mcap"
    uibo_cli("simulate-bag", "--out", str(bag), "--lanes", "1", "--single-pass",
             capture_output=True)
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
    uibo_cli("replay", str(bag), "--imu-topic", "/imu/data", "--pose-topic", "/odometry/filtered",
             "--out", str(out), "--quiet")
    check_map_mcap(out)


def check_map_mcap(out: Path) -> None:
    """map.mcap, decoded by mcap-protobuf-support from the schemas it carries, holds map.csv's
    cells and observations.csv's points (as float32), all in frame `map`."""
    import struct

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(out / "map.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        decoded = {
            (channel.topic, schema.name): message
            for schema, channel, _, message in reader.iter_decoded_messages()
        }
    assert set(decoded) == {
        ("/map", "foxglove.Grid"),
        ("/observations", "foxglove.PointCloud"),
        ("/path", "foxglove.PosesInFrame"),
    }

    def f32(v: str) -> float:
        return struct.unpack("<f", struct.pack("<f", float(v)))[0]

    with open(out / "map.csv", newline="") as f:
        cells = list(csv.DictReader(f))
    grid = decoded[("/map", "foxglove.Grid")]
    assert grid.frame_id == "map"
    names = [field.name for field in grid.fields]
    assert names == ["uncertain_mean", "uncertain_std", "standard_mean", "standard_std"]
    values = struct.unpack(f"<{len(grid.data) // 4}f", grid.data)
    assert len(values) == len(names) * len(cells)
    for k, cell in enumerate(cells):
        r, c = divmod(k, grid.column_count)
        assert f32(cell["x"]) == pytest.approx(grid.pose.position.x + (c + 0.5) * grid.cell_size.x)
        assert f32(cell["y"]) == pytest.approx(grid.pose.position.y + (r + 0.5) * grid.cell_size.y)
        got = values[len(names) * k : len(names) * (k + 1)]
        assert list(got) == [f32(cell[n]) for n in names], k
    with open(out / "observations.csv", newline="") as f:
        observations = list(csv.DictReader(f))
    cloud = decoded[("/observations", "foxglove.PointCloud")]
    assert cloud.frame_id == "map" and cloud.point_stride == 16
    points = struct.unpack(f"<{len(cloud.data) // 4}f", cloud.data)
    assert len(points) == 4 * len(observations)
    for k, o in enumerate(observations):
        expected = [f32(o["x"]), f32(o["y"]), 0.0, f32(o["vibration"])]
        assert list(points[4 * k : 4 * k + 4]) == expected, k
    path = decoded[("/path", "foxglove.PosesInFrame")]
    assert path.frame_id == "map" and len(path.poses) > 0

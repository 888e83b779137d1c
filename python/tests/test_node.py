"""`uibo-node` against an independent ROS 2 implementation: Eclipse Cyclone DDS (the PyPI
``cyclonedds`` package) plays the robot (``ros2_peer.py``), with the ROS 2 type names and QoS
of the real messages.

Everything runs in a network namespace of its own (``unshare --net``) that has only ``lo``:
both DDS stacks bind their sockets to ``0.0.0.0`` (rustdds always does; Cyclone for its
discovery ports), and in that namespace ``0.0.0.0`` is loopback and nothing else. On top of
that, both are configured for 127.0.0.1 with unicast discovery and no multicast (the node:
``network = "loopback"``; Cyclone: ``NetworkInterface 127.0.0.1``, ``AllowMulticast false``,
``Peers 127.0.0.1``), and the peer checks that no multicast group was joined. Without
``unshare`` the test fails; it never falls back to the machine's interfaces.

The threshold on the map: the peer's IMU gives ``a_z = g + f(x)·ε``; the estimator's RMS over
100 samples has a relative error of about ``1/sqrt(200) ≈ 7 %``, 0.035 at the terrain's mean
0.45; the localisation error (0.15 m) against the terrain's largest slope (about 0.2 per m) adds
about 0.03; quantising into 0..100 adds 0.003. The GP averages several observations per cell,
so on the cells the robot passed within 1 m of, an RMSE below 0.07 (twice one observation's
error) and below half the prior's RMSE says the map is the terrain, not the prior.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rust_builds import node_command

HERE = Path(__file__).resolve().parent
BOUNDS = [0.0, 10.0, 0.0, 10.0]
DURATION = 200.0  # simulated seconds
RATE = 8.0  # simulated seconds per wall second

CONFIG = """
[ros]
network = "loopback"
[planner]
bounds = [[0.0, 10.0], [0.0, 10.0]]
lengthscale = 1.5
signal_std = 0.2
noise_std = 0.05
mean = 0.45
[mission]
goal_tolerance = 0.6
goal_timeout = 60.0
[map]
mean_range = [0.0, 1.0]
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> dict:
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.fail("unshare (util-linux) is needed to run the node on a loopback-only network")
    tmp = tmp_path_factory.mktemp("node")
    config = tmp / "node.toml"
    config.write_text(CONFIG)
    out = tmp / "report.json"
    # ip(8) brings lo up in the new namespace; then the peer replaces the shell.
    script = 'ip link set lo up && exec "$0" "$@"'
    cmd = [unshare, "--net", "--", "sh", "-c", script, sys.executable, str(HERE / "ros2_peer.py"),
           "--node", node_command()[0], "--config", str(config), "--report", str(out),
           "--duration", str(DURATION), "--rate", str(RATE),
           "--bounds", *map(str, BOUNDS)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and out.exists(), (done.stdout[-3000:], done.stderr[-3000:])
    r = json.loads(out.read_text())
    assert r["node_exit"] == 0, r["node_stderr"]
    assert r["node_counters"] is not None, r["node_stdout"]
    return r


def test_all_traffic_stays_on_loopback(report):
    assert report["interfaces"] == ["lo"]
    assert report["groups"] == [], "no multicast group joined"
    assert report["udp"], "the DDS sockets were seen"
    for address in report["udp"]:
        assert address.split(":")[0] in ("0.0.0.0", "127.0.0.1"), address


def test_the_node_keeps_up_with_200_hz_imu_faster_than_real_time(report):
    c = report["node_counters"]
    sent = report["sent"]
    # every well-formed IMU message sent was taken and accepted
    assert c["imu"] == sent["imu"]
    # one pass never took more than 1/8 s of this stream's messages (0.125 s x 200 Hz x 8)
    assert c["imu_batch_max"] <= 200, c["imu_batch_max"]
    # when the peer stopped, the node's clock reached its last stamp within 2 s of wall time
    assert report["catch_up_s"] < 2.0
    assert report["states"][-1]["clock"] >= report["final_t"] - 1.0
    # the peer itself kept the pace it claims
    assert report["peer_lag_max_s"] < 1.0
    assert report["wall_s"] < 2 * DURATION / RATE


def test_goals_are_sent_on_arrival_inside_the_bounds(report):
    goals = report["goals"]
    c = report["node_counters"]
    assert len(goals) >= 5
    assert len(goals) == c["goals_sent"]
    assert c["goals_reached"] >= len(goals) - 2
    assert c["plans_failed"] == 0
    x0, x1, y0, y1 = BOUNDS
    for g in goals:
        assert x0 <= g["x"] <= x1 and y0 <= g["y"] <= y1, g
        assert g["frame"] == "map"
        # stamped with message time: never later than the robot's time when it arrived
        assert g["stamp"] <= g["t"] + 1e-6, g
    # the first goal is the box's centre (no observation yet)
    assert (goals[0]["x"], goals[0]["y"]) == (5.0, 5.0)
    # goals after the first are planned from the robot's own position: they differ
    assert len({(round(g["x"], 6), round(g["y"], 6)) for g in goals}) >= len(goals) - 1


def test_the_published_map_matches_the_peers_terrain(report):
    m = report["map"]
    lo, hi = report["states"][-1]["mean_range"]
    assert m["frame"] == "map"
    assert m["width"] * m["height"] == len(m["data"]) == len(report["terrain"])
    assert all(0 <= v <= 100 for v in m["data"])
    values = [lo + v / 100 * (hi - lo) for v in m["data"]]
    w, r = m["width"], m["resolution"]
    path = report["path"]

    def distance_to_path(i: int) -> float:
        x = m["origin"][0] + (i % w + 0.5) * r
        y = m["origin"][1] + (i // w + 0.5) * r
        return min(math.hypot(x - p[0], y - p[1]) for p in path)

    seen = [i for i in range(len(values)) if distance_to_path(i) < 1.0]
    assert len(seen) > len(values) // 4, "the robot covered a good part of the box"

    def rmse(pred) -> float:
        return math.sqrt(sum((pred(i) - report["terrain"][i]) ** 2 for i in seen) / len(seen))

    mapped = rmse(lambda i: values[i])
    prior = rmse(lambda i: 0.45)
    assert mapped < 0.07, (mapped, prior)
    assert mapped < 0.5 * prior, (mapped, prior)


def test_bad_input_is_counted_logged_and_survived(report):
    skipped = report["node_counters"]["skipped"]
    sent = report["sent"]
    assert skipped.get("malformed") == sent["bad_imu"] == 5
    assert skipped.get("not-finite") == sent["nan_pose"] == 1
    assert skipped.get("from-the-future") == sent["future_pose"] == 1
    assert skipped.get("wrong-type") == sent["wrong_type"] == 1
    logs = report["rosout"]
    assert any("skipped (malformed #1)" in line and "truncated CDR" in line for line in logs)
    assert any("not-finite" in line and "pose.covariance" in line for line in logs)
    assert any("from-the-future" in line and "ahead of the latest" in line for line in logs)
    assert any("std_msgs::msg::dds_::String_" in line and "rt/imu" in line for line in logs)
    # warnings are logged at WARN (30)
    assert all(line.startswith("30 ") for line in logs if "skipped" in line)
    # and the node kept going: goals were still sent in the second half
    midway = 100.0 + DURATION / 2
    assert any(g["t"] > midway + 5 for g in report["goals"])
    assert report["node_counters"]["resets"] == 0, "one pose from the future is no jump"

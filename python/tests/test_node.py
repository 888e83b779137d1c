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

import bisect
import json
import re
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ros2_world import terrain
from rust_builds import node_command, uibo_command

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
[session]
grid = 20
[costmap_filter]
enabled = true
smooth = 0.4
rough = 0.8
min_speed_percent = 30.0
"""


def run_peer(tmp: Path, duration: float, *node_args: str, config: str = CONFIG,
             peer_args: tuple[str, ...] = ()) -> dict:
    """Runs ros2_peer.py (and through it the node) in a new network namespace with only lo."""
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.fail("unshare (util-linux) is needed to run the node on a loopback-only network")
    path = tmp / "node.toml"
    path.write_text(config)
    out = tmp / "report.json"
    # ip(8) brings lo up in the new namespace; then the peer replaces the shell.
    script = 'ip link set lo up && exec "$0" "$@"'
    cmd = [unshare, "--net", "--", "sh", "-c", script, sys.executable, str(HERE / "ros2_peer.py"),
           "--node", node_command()[0], "--config", str(path), "--report", str(out),
           "--duration", str(duration), "--rate", str(RATE),
           "--bounds", *map(str, BOUNDS), *peer_args]
    for a in node_args:
        cmd.append(f"--node-arg={a}")
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and out.exists(), (done.stdout[-3000:], done.stderr[-3000:])
    r = json.loads(out.read_text())
    assert r["node_exit"] == 0, r["node_stderr"]
    assert r["node_counters"] is not None, r["node_stdout"]
    return r


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("node")
    r = run_peer(tmp, DURATION, "--out", str(tmp / "session"))
    r["session"] = str(tmp / "session")
    return r


@pytest.fixture(scope="module")
def resumed(report, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("resumed")
    r = run_peer(tmp, 40.0, "--resume", report["session"], "--out", str(tmp / "session"))
    r["session"] = str(tmp / "session")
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
    # a goal is never where the robot already is (it would arrive at once and learn nothing):
    # each lies beyond the tolerance (0.6 m) from the pose estimate it was planned from, the
    # one whose stamp it carries
    stamps = [p[0] for p in report["published"]]
    for g in goals:
        k = bisect.bisect_left(stamps, g["stamp"] - 1e-6)
        assert abs(stamps[k] - g["stamp"]) < 1e-6, g
        _, ex, ey = report["published"][k]
        if g is not goals[0]:
            assert math.hypot(g["x"] - ex, g["y"] - ey) > 0.6, (g, report["published"][k])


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


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def expected_se_posterior(obs: np.ndarray, points: np.ndarray, lengthscale: float,
                          signal_std: float, noise_std: float, mean: float):
    """The uncertain-input GP's latent posterior at deterministic points, from the formulas
    (expected SE kernel between N(u_i, S_i), sf² on the same-input diagonal), in numpy."""
    u = obs[:, 1:3]
    S = np.stack([[[r[3], r[4]], [r[4], r[5]]] for r in obs])
    z = obs[:, 6]
    W = np.eye(2) * lengthscale ** 2
    sf2 = signal_std ** 2
    n = len(z)
    K = np.empty((n, n))
    for i in range(n):
        C = S[i] + S
        d = u[i] - u
        A = W + C
        quad = np.einsum("ni,nij,nj->n", d, np.linalg.inv(A), d)
        det = np.linalg.det(np.eye(2) + np.linalg.solve(W, C.transpose(1, 2, 0)).transpose(2, 0, 1))
        K[i] = sf2 * np.exp(-0.5 * quad) / np.sqrt(det)
    K[np.diag_indices(n)] = sf2
    Ky = K + noise_std ** 2 * np.eye(n)
    kstar = np.empty((len(points), n))
    Ainv = np.linalg.inv(W + S)
    dets = np.sqrt(np.linalg.det(np.eye(2) + np.linalg.solve(W, S.transpose(1, 2, 0)).transpose(2, 0, 1)))
    for j, x in enumerate(points):
        d = x - u
        kstar[j] = sf2 * np.exp(-0.5 * np.einsum("ni,nij,nj->n", d, Ainv, d)) / dets
    alpha = np.linalg.solve(Ky, z - mean)
    mu = mean + kstar @ alpha
    var = sf2 - np.einsum("jn,nj->j", kstar, np.linalg.solve(Ky, kstar.T))
    return mu, np.sqrt(np.maximum(var, 0.0))


def test_the_session_is_written_on_shutdown_in_replays_formats(report):
    session = Path(report["session"])
    names, obs = read_csv(session / "observations.csv")
    assert names == ["t", "x", "y", "cov_xx", "cov_xy", "cov_yy", "vibration"]
    c = report["node_counters"]
    assert len(obs) == c["observations"] - c["refused"]
    assert np.all(np.diff(obs[:, 0]) > 0), "in time order"
    names, grid = read_csv(session / "map.csv")
    assert names == ["x", "y", "uncertain_mean", "uncertain_std"]
    assert len(grid) == 20 * 20
    # the map is the uncertain-input GP on exactly these observations (numpy, from the formulas)
    mu, sd = expected_se_posterior(obs, grid[:, :2], 1.5, 0.2, 0.05, 0.45)
    np.testing.assert_allclose(grid[:, 2], mu, rtol=0, atol=1e-8)
    np.testing.assert_allclose(grid[:, 3], sd, rtol=0, atol=1e-6)
    # on the published grid's cells (the same 0.5 m cells over the same box) the last map
    # published is the session's map up to the observations made after it
    published = np.array(report["map"]["data"]) / 100.0
    assert np.mean(np.abs(published - np.clip(grid[:, 2], 0, 1)) <= 0.02) > 0.9
    # map.mcap is a valid MCAP file with the replay's three channels
    from mcap.reader import make_reader

    with open(session / "map.mcap", "rb") as f:
        reader = make_reader(f)
        topics = {ch.topic for ch in reader.get_summary().channels.values()}
    assert topics == {"/map", "/observations", "/path"}


def read_goals(session: Path) -> list[dict]:
    import csv

    with open(session / "goals.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_the_session_logs_every_goal_the_peer_received(report):
    """goals.csv: one row per goal, the same targets the peer received (f64 through CDR and
    CSV, bit for bit), stamped with the pose they were planned from, each outcome counted as
    the node counted it, and the latency split into parts that add up to at most the whole."""
    rows = read_goals(Path(report["session"]))
    goals = report["goals"]
    c = report["node_counters"]
    assert len(rows) == len(goals) == c["goals_sent"]
    for k, (row, g) in enumerate(zip(rows, goals)):
        assert int(row["goal"]) == k + 1
        assert (float(row["x"]), float(row["y"])) == (g["x"], g["y"]), (row, g)
        assert abs(float(row["t"]) - g["stamp"]) < 1e-6, (row, g)
        assert row["choice"] in ("first", "acquisition", "most_uncertain", "outside_exclusions")
        latency, queued, planning = (float(row[n]) for n in ("latency_ms", "queued_ms",
                                                             "planning_ms"))
        assert 0 <= queued and 0 < planning and queued + planning <= latency + 1e-3, row
        assert row["path_risk"] == ""
    assert rows[0]["choice"] == "first" and rows[0]["observations"] == "0"
    counts = [int(r["observations"]) for r in rows]
    assert counts == sorted(counts) and counts[-1] > 0
    outcomes = [r["outcome"] for r in rows]
    assert outcomes.count("reached") == c["goals_reached"]
    assert outcomes.count("timed_out") == c["goals_timed_out"]
    assert outcomes.count("failed") == c["goals_failed"] == 0
    assert set(outcomes[:-1]) <= {"reached", "timed_out"}, "only the last may be open"


def test_resume_starts_from_the_saved_session(report, resumed):
    _, first = read_csv(Path(report["session"]) / "observations.csv")
    _, second = read_csv(Path(resumed["session"]) / "observations.csv")
    c = resumed["node_counters"]
    assert c["resumed"] == len(first)
    assert len(second) == len(first) + c["observations"] - c["refused"]
    # the saved observations come first, bit for bit
    assert (Path(resumed["session"]) / "observations.csv").read_text().startswith(
        (Path(report["session"]) / "observations.csv").read_text())
    np.testing.assert_array_equal(second[: len(first)], first)
    # with observations in the GP from the start, the first goal is planned, not the centre
    goals = resumed["goals"]
    assert goals and (goals[0]["x"], goals[0]["y"]) != (5.0, 5.0)
    assert any("resumed" in line for line in resumed["rosout"])


def test_the_speed_mask_follows_the_mean_map_for_nav2s_speed_filter(report):
    info = report["filter_info"]
    assert info == {"type": 1, "mask_topic": "/uibo/speed_mask", "base": 100.0,
                    "multiplier": -1.0, "frame": "map"}
    mask = report["mask"]
    m = report["map"]
    assert (mask["width"], mask["height"]) == (m["width"], m["height"])
    # the mean cell is round(100 r): recompute the mask from it, within the rounding of both
    for mean_cell, mask_cell in zip(m["data"], mask["data"]):
        r = mean_cell / 100.0
        expected = 70.0 * min(1.0, max(0.0, (r - 0.4) / 0.4))
        assert abs(mask_cell - expected) <= 1.0 + 70.0 * 0.005 / 0.4, (mean_cell, mask_cell)
        assert 0 <= mask_cell <= 70  # Nav2's limit 100 - value stays within [30 %, 100 %]
    assert max(mask["data"]) > 0, "some ground is rough enough to slow down on"


def test_observations_and_diagnostics_are_published(report):
    cloud = report["cloud"]
    assert cloud["fields"] == [["x", 0, 7, 1], ["y", 4, 7, 1], ["z", 8, 7, 1],
                               ["vibration", 12, 7, 1]]
    assert (cloud["height"], cloud["point_step"]) == (1, 16)
    assert cloud["row_step"] == 16 * cloud["width"]
    assert not cloud["bigendian"] and cloud["dense"] and cloud["frame"] == "map"
    _, obs = read_csv(Path(report["session"]) / "observations.csv")
    n = cloud["width"]
    assert 0.8 * len(obs) <= n <= len(obs)
    expected = np.column_stack([obs[:n, 1], obs[:n, 2], np.zeros(n), obs[:n, 6]])
    np.testing.assert_array_equal(np.array(cloud["points"], dtype=np.float32),
                                  expected.astype(np.float32))
    diags = report["diagnostics"]
    assert diags and all(d["name"] == "uibo: roughness mapping" for d in diags)
    assert int(diags[-1]["values"]["imu"]) > 0.9 * report["sent"]["imu"]
    midway = 100.0 + DURATION / 2
    assert any(d["level"] == 1 and "skipped" in d["message"] for d in diags if d["t"] >= midway)
    assert any(d["level"] == 0 for d in diags)


BAG_CONFIG = """
[ros]
network = "loopback"
[topics]
imu = { name = "/imu/data", qos = { reliable = true, transient_local = false, depth = 5000 } }
pose = { name = "/odometry/filtered", qos = { reliable = true, transient_local = false, depth = 1000 } }
pose_type = "odometry"
[planner]
bounds = [[0.0, 30.0], [0.0, 30.0]]
lengthscale = 3.0
signal_std = 0.5
noise_std = 0.05
mean = 0.5
[mission]
start_paused = true
[session]
grid = 15
"""


def test_a_bag_replayed_and_the_same_bag_published_to_the_node_make_the_same_observations(tmp_path):
    """`uibo replay` on a simulated bag, and the same bag published over DDS by Cyclone to the
    node at 10x real time with the stamps unchanged: the observations are the same to the bit
    (observations.csv byte for byte), so the map is the same function of them (the session's
    equals the numpy posterior on replay's observations)."""
    bag = tmp_path / "sim.mcap"
    subprocess.run([*uibo_command(), "simulate-bag", "--out", str(bag), "--lanes", "1",
                    "--single-pass"], check=True, capture_output=True, timeout=300)
    replayed = tmp_path / "replay"
    subprocess.run([*uibo_command(), "replay", str(bag), "--imu-topic", "/imu/data",
                    "--pose-topic", "/odometry/filtered", "--out", str(replayed), "--quiet"],
                   check=True, capture_output=True, timeout=300)
    config = tmp_path / "node.toml"
    config.write_text(BAG_CONFIG)
    session = tmp_path / "session"
    report_path = tmp_path / "report.json"
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.fail("unshare (util-linux) is needed to run the node on a loopback-only network")
    cmd = [unshare, "--net", "--", "sh", "-c", 'ip link set lo up && exec "$0" "$@"',
           sys.executable, str(HERE / "ros2_bag_player.py"), "--node", node_command()[0],
           "--config", str(config), "--bag", str(bag), "--imu-topic", "/imu/data",
           "--pose-topic", "/odometry/filtered", "--report", str(report_path), "--rate", "10",
           f"--node-arg=--out={session}"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and report_path.exists(), (done.stdout[-3000:], done.stderr[-3000:])
    report = json.loads(report_path.read_text())
    assert report["node_exit"] == 0, report["node_stderr"]
    c = report["node_counters"]
    # one 30 m lane at 0.55 m/s, IMU at 200 Hz, odometry at 20 Hz, all delivered
    assert report["sent"] == {"imu": 10910, "poses": 1091}
    assert (c["imu"], c["poses"]) == (10910, 1091)
    assert c["skipped"] == {} and c["resets"] == 0 and c["goals_sent"] == 0
    assert report["wall_s"] < 54.5 / 10 * 2, "published faster than real time"
    ours = (session / "observations.csv").read_text()
    theirs = (replayed / "observations.csv").read_text()
    assert len(theirs.splitlines()) > 50
    assert ours == theirs
    _, obs = read_csv(replayed / "observations.csv")
    _, grid = read_csv(session / "map.csv")
    mu, sd = expected_se_posterior(obs, grid[:, :2], 3.0, 0.5, 0.05, 0.5)
    np.testing.assert_allclose(grid[:, 2], mu, rtol=0, atol=1e-8)
    np.testing.assert_allclose(grid[:, 3], sd, rtol=0, atol=1e-6)


ACTION_CONFIG = CONFIG.replace("goal_tolerance = 0.6", "goal_tolerance = 0.05").replace(
    "mean = 0.45", "mean = 0.45\nrelearn_every = 60\n[planner.safety]\nthreshold = 0.75") + """
[navigation]
mode = "action"
service_mapping = "cyclone"
exclusion_radius = 1.0
"""


@pytest.fixture(scope="module")
def action_report(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("action")
    r = run_peer(tmp, 150.0, "--out", str(tmp / "session"), config=ACTION_CONFIG,
                 peer_args=("--action",))
    r["session"] = str(tmp / "session")
    return r


def test_navigate_to_pose_results_feedback_and_failures(action_report):
    """Goals through Nav2's NavigateToPose action, served by the Cyclone peer as
    rmw_cyclonedds maps it (ros2_peer.ActionServer): it rejects goals in one corner, aborts
    those in another after 1 s, succeeds on arrival and sends feedback on the way. With a goal
    tolerance of 5 cm the node moves on only when the result arrives."""
    r = action_report
    c = r["node_counters"]
    goals = r["goals"]
    assert len(goals) >= 10 and all("accepted" in g for g in goals), "all through the action"
    assert c["goals_sent"] == len(goals)
    statuses = r["results"]
    succeeded = sum(1 for s in statuses.values() if s == 4)
    aborted = sum(1 for s in statuses.values() if s == 6)
    rejected = sum(1 for g in goals if not g["accepted"])
    assert aborted + rejected >= 1, "the run met a failure"
    canceled = sum(1 for s in statuses.values() if s == 5)
    # every failure the server reported reached the node, and each goal ended once: by its
    # result, or (rarely, with 5 cm) by the tolerance, after which the next goal preempted it
    # (the server's CANCELED); the last goal may still be in flight
    assert c["goals_failed"] == aborted + rejected
    assert c["goals_timed_out"] == 0
    ended = c["goals_reached"] + c["goals_failed"]
    assert ended in (len(goals), len(goals) - 1)
    assert c["goals_reached"] in (succeeded + canceled, succeeded + canceled - 1,
                                  succeeded + canceled + 1)
    assert succeeded >= 0.7 * c["goals_reached"], "mostly ended by the action's result"
    assert c["feedback"] >= 0.9 * r["feedback_sent"] > 0
    # a failed goal's surroundings are never planned again
    failed = [g for g in goals if not g["accepted"] or statuses.get(g["id"]) == 6]
    for f in failed:
        later = [g for g in goals if g["t"] > f["t"]]
        for g in later:
            assert math.hypot(g["x"] - f["x"], g["y"] - f["y"]) > 1.0, (f, g)
    x0, x1, y0, y1 = BOUNDS
    for g in goals:
        assert x0 <= g["x"] <= x1 and y0 <= g["y"] <= y1 and g["frame"] == "map", g
    logs = r["rosout"]
    if aborted:
        assert any("Aborted (error 104: goal in a keep-out zone)" in line for line in logs)
    if rejected:
        assert any("rejected by the server" in line for line in logs)
    assert any("excluded" in line for line in logs)
    rows = read_goals(Path(r["session"]))
    assert [r["outcome"] for r in rows].count("failed") == c["goals_failed"]
    # with safety on, each acquisition goal carries its path risk (the fallbacks none), and
    # those above the threshold are the goals the node counted unsafe
    risks = [float(row["path_risk"]) for row in rows if row["choice"] == "acquisition"]
    assert all(row["path_risk"] == "" for row in rows if row["choice"] != "acquisition")
    assert risks and sum(v > 0.75 for v in risks) == c["goals_unsafe"]


def test_relearning_and_path_safety_run_live(action_report):
    """The action run relearns every 60 observations off the control path and plans with
    path-aware safety (threshold 0.75 on m + 2 sqrt(v)); the IMU is still taken in full."""
    r = action_report
    c = r["node_counters"]
    assert c["relearns"] >= 1
    assert any("hyperparameters relearnt on" in line for line in r["rosout"])
    assert c["imu"] == r["sent"]["imu"]
    # safe goals: the peer's own terrain along the straight path there stays below the
    # threshold (the bound holds the true roughness with high probability)
    pattern = re.compile(r"goal (\d+) \(acquisition maximiser\) at .*, path risk ([0-9.]+)")
    safe = [int(m.group(1)) for line in r["rosout"] if (m := pattern.search(line))]
    assert len(safe) >= 5, r["rosout"][-20:]
    below = 0
    for gid in safe:
        g = r["goals"][gid - 1]
        (x0, y0), (x1, y1) = g["from"], (g["x"], g["y"])
        worst = max(terrain(x0 + u * (x1 - x0), y0 + u * (y1 - y0))
                    for u in np.linspace(0.0, 1.0, 50))
        below += worst <= 0.75
    assert below >= 0.9 * len(safe), (below, len(safe))

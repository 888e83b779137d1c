"""The robot ``test_node.py`` runs ``uibo-node`` against, played by Eclipse Cyclone DDS.

Run inside a network namespace that has only ``lo`` (``test_node.py`` starts it under
``unshare --net``): the peer checks that, starts the node with the configuration it is given,
and then owns the world. It drives a kinematic robot of its own (straight to each goal at a
constant speed in the estimator's band) over a terrain of its own, publishes
``sensor_msgs/msg/Imu`` at 200 Hz of simulated time (sensor-data QoS) and AMCL-style
``geometry_msgs/msg/PoseWithCovarianceStamped`` (reliable, transient local, keep last 1,
published only after the robot has moved), with simulated time running ``--rate`` times faster
than real time. Midway it sends the bad input the node must survive. At the end it sends
``shutdown`` on the control topic and writes a JSON report of what it saw.

Cyclone is configured for loopback only: the 127.0.0.1 interface, multicast disallowed,
unicast discovery to the peers at 127.0.0.1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import time
from pathlib import Path

CYCLONE_CONFIG = (
    "<CycloneDDS><Domain id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)
os.environ["CYCLONEDDS_URI"] = CYCLONE_CONFIG

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros2_world import terrain  # noqa: E402
from ros2_types import (  # noqa: E402
    UUID,
    CostmapFilterInfo,
    FeedbackMessage,
    GetResultRequest,
    GetResultResponse,
    NavigateToPoseFeedback,
    NavigateToPoseResult,
    SendGoalRequest,
    SendGoalResponse,
    DiagnosticArray,
    Header,
    Imu,
    Log,
    OccupancyGrid,
    PointCloud2,
    PoseStamped,
    PoseWithCovarianceStamped,
    String,
    Time,
    TruncatedImu,
)

GRAVITY = 9.80665
IMU_DT = 0.005  # 200 Hz
SPEED = 0.55  # m/s, inside the estimator's default band [0.4, 0.7]
LOC_STD = 0.15  # m: stationary std of the localisation error
LOC_TAU = 5.0  # s: its correlation time (an AMCL estimate wanders, it does not jitter)
POSE_EVERY = 0.1  # m: AMCL publishes after the robot has moved this far


def only_loopback() -> list[str]:
    """The network interfaces here (must be just lo) and the multicast groups joined."""
    # /proc/net/dev belongs to this process's network namespace (/sys/class/net would be the
    # host's unless sysfs were mounted again).
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    interfaces = sorted(line.split(":")[0].strip() for line in lines)
    if interfaces != ["lo"]:
        raise SystemExit(f"the peer must run in a namespace with only lo, found {interfaces}")
    return interfaces


def joined_groups() -> list[str]:
    """IPv4 multicast groups joined on any interface (/proc/net/igmp), beyond all-hosts."""
    groups = []
    for line in Path("/proc/net/igmp").read_text().splitlines()[1:]:
        parts = line.split()
        if len(parts) >= 1 and len(parts[0]) == 8 and parts[0] != "010000E0":
            groups.append(parts[0])
    return groups


def udp_bindings() -> list[str]:
    """Local addresses of every UDP socket in this namespace (/proc/net/udp)."""
    out = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        local = line.split()[1]
        ip_hex, port_hex = local.split(":")
        ip = ".".join(str(int(ip_hex[i:i + 2], 16)) for i in (6, 4, 2, 0))
        out.append(f"{ip}:{int(port_hex, 16)}")
    return out


class Robot:
    """A point robot that drives straight to its goal at SPEED and stops there."""

    def __init__(self, x: float, y: float, rng: random.Random):
        self.x, self.y = x, y
        self.goal: tuple[float, float] | None = None
        self.rng = rng
        self.err = [0.0, 0.0]
        self.path: list[tuple[float, float]] = [(x, y)]
        self.moved = math.inf

    def step(self, dt: float) -> bool:
        """Advance dt; returns whether it moved."""
        a = math.exp(-dt / LOC_TAU)
        s = LOC_STD * math.sqrt(1 - a * a)
        self.err = [a * e + s * self.rng.gauss(0, 1) for e in self.err]
        if self.goal is None:
            return False
        dx, dy = self.goal[0] - self.x, self.goal[1] - self.y
        d = math.hypot(dx, dy)
        if d < 0.02:
            return False
        step = min(d, SPEED * dt)
        self.x += step * dx / d
        self.y += step * dy / d
        self.moved += step
        if len(self.path) == 0 or math.hypot(self.x - self.path[-1][0], self.y - self.path[-1][1]) > 0.2:
            self.path.append((self.x, self.y))
        return True

    def speed(self) -> float:
        return SPEED if self.goal is not None and math.hypot(
            self.goal[0] - self.x, self.goal[1] - self.y) >= 0.02 else 0.0


# action_msgs/msg/GoalStatus
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6


def keep_out(x: float, y: float) -> bool:
    """Where the action server aborts goals: a corner of the box Nav2 'cannot reach'."""
    return x > 8.0 and y > 8.0


def refused(x: float, y: float) -> bool:
    """Where the action server rejects goals outright."""
    return x < 1.5 and y < 1.5


class ActionServer:
    """Nav2's ``navigate_to_pose`` action as ``rmw_cyclonedds`` puts it on DDS (the services'
    request header echoed in the reply). Accepts goals (rejects those in `refused`), drives
    the robot to the latest (a new goal preempts: the old one's result is CANCELED), publishes
    feedback every 0.5 s, succeeds on arrival, aborts goals in `keep_out` after 1 s."""

    def __init__(self, dp, name: str = "navigate_to_pose"):
        q = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
                Policy.Durability.Volatile, Policy.History.KeepLast(10))
        base = f"{name}/_action"
        self.goal_r = DataReader(dp, Topic(dp, f"rq/{base}/send_goalRequest", SendGoalRequest), qos=q)
        self.goal_w = DataWriter(dp, Topic(dp, f"rr/{base}/send_goalReply", SendGoalResponse), qos=q)
        self.result_r = DataReader(dp, Topic(dp, f"rq/{base}/get_resultRequest", GetResultRequest),
                                   qos=q)
        self.result_w = DataWriter(dp, Topic(dp, f"rr/{base}/get_resultReply", GetResultResponse),
                                   qos=q)
        self.feedback_w = DataWriter(dp, Topic(dp, f"rt/{base}/feedback", FeedbackMessage), qos=q)
        self.goals: dict[bytes, dict] = {}  # goal id -> {target, status, waiting requests}
        self.current: bytes | None = None
        self.next_feedback = 0.0
        self.feedback_sent = 0

    def ready(self) -> bool:
        return bool(self.goal_r.get_matched_publications()
                    and self.result_r.get_matched_publications())

    def finish(self, gid: bytes, status: int, code: int = 0, msg: str = "") -> None:
        g = self.goals[gid]
        if g["status"] is None:
            g["status"], g["code"], g["msg"] = status, code, msg
        for req in g["waiting"]:
            self.reply_result(req, g)
        g["waiting"] = []

    def reply_result(self, req: GetResultRequest, g: dict) -> None:
        self.result_w.write(GetResultResponse(
            guid=req.guid, seq_high=req.seq_high, seq_low=req.seq_low, status=g["status"],
            result=NavigateToPoseResult(error_code=g["code"], error_msg=g["msg"])))

    def poll(self, t: float, robot, record: list) -> None:
        for req in self.goal_r.take(N=10):
            if not isinstance(req, SendGoalRequest):
                continue
            gid = bytes(req.goal_id.uuid)
            p = req.goal.pose.pose.position
            accepted = not refused(p.x, p.y)
            self.goal_w.write(SendGoalResponse(guid=req.guid, seq_high=req.seq_high,
                                               seq_low=req.seq_low, accepted=accepted,
                                               stamp=Time.of(t)))
            record.append({"t": t, "x": p.x, "y": p.y, "frame": req.goal.pose.header.frame_id,
                           "stamp": req.goal.pose.header.stamp.seconds(),
                           "from": [robot.x, robot.y], "accepted": accepted,
                           "keep_out": keep_out(p.x, p.y), "id": gid.hex()})
            if not accepted:
                continue
            if self.current is not None:
                self.finish(self.current, CANCELED)
            self.goals[gid] = {"target": (p.x, p.y), "status": None, "code": 0, "msg": "",
                               "waiting": [], "since": t}
            self.current = gid
            robot.goal = None if keep_out(p.x, p.y) else (p.x, p.y)
        for req in self.result_r.take(N=10):
            if not isinstance(req, GetResultRequest):
                continue
            g = self.goals.get(bytes(req.goal_id.uuid))
            if g is None:
                continue
            if g["status"] is None:
                g["waiting"].append(req)
            else:
                self.reply_result(req, g)

    def step(self, t: float, robot) -> None:
        if self.current is None:
            return
        g = self.goals[self.current]
        if g["status"] is not None:
            return
        x, y = g["target"]
        if keep_out(x, y):
            if t - g["since"] >= 1.0:
                self.finish(self.current, ABORTED, 104, "goal in a keep-out zone")
            return
        d = math.hypot(x - robot.x, y - robot.y)
        if d < 0.02:
            self.finish(self.current, SUCCEEDED)
        elif t >= self.next_feedback:
            self.next_feedback = t + 0.5
            self.feedback_w.write(FeedbackMessage(
                goal_id=UUID(uuid=list(self.current)),
                feedback=NavigateToPoseFeedback(distance_remaining=d)))
            self.feedback_sent += 1


def pose_message(t: float, x: float, y: float, var: float) -> PoseWithCovarianceStamped:
    m = PoseWithCovarianceStamped(header=Header(stamp=Time.of(t), frame_id="map"))
    m.pose.pose.position.x = x
    m.pose.pose.position.y = y
    cov = [0.0] * 36
    cov[0] = cov[7] = var
    cov[35] = 0.01
    m.pose.covariance = cov
    return m


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--node", required=True, help="the uibo-node binary")
    ap.add_argument("--config", required=True, help="its node.toml")
    ap.add_argument("--report", required=True, help="where to write the JSON report")
    ap.add_argument("--duration", type=float, default=300.0, help="simulated seconds")
    ap.add_argument("--rate", type=float, default=8.0, help="simulated seconds per wall second")
    ap.add_argument("--bounds", type=float, nargs=4, default=[0.0, 10.0, 0.0, 10.0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--action", action="store_true",
                    help="serve nav2's navigate_to_pose action instead of reading /goal_pose")
    ap.add_argument("--rss-every", type=float, default=0.0,
                    help="sample the node's resident memory every this many wall seconds")
    ap.add_argument("--node-arg", action="append", default=[],
                    help="an argument passed on to the node (repeatable)")
    args = ap.parse_args()

    report: dict = {"interfaces": only_loopback()}
    rng = random.Random(args.seed)
    node = subprocess.Popen([args.node, "--config", args.config, *args.node_arg],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        run(args, rng, report, node)
    finally:
        end_node(node, report, Path(args.report))
    return 0


def end_node(node: subprocess.Popen, report: dict, path: Path) -> None:
    """Stops the node if it still runs (SIGTERM, then SIGKILL after 20 s), adds its exit code,
    output and final counters (the JSON line it prints) to `report` and writes it to `path`."""
    if node.poll() is None:
        node.terminate()
    try:
        out, err = node.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        node.kill()
        out, err = node.communicate()
    report["node_exit"] = node.returncode
    report["node_stdout"] = out[-4000:]
    report["node_stderr"] = err[-4000:]
    try:
        report["node_counters"] = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        report["node_counters"] = None
    path.write_text(json.dumps(report, indent=1))


def run(args, rng: random.Random, report: dict, node: subprocess.Popen) -> None:
    dp = DomainParticipant(0)
    sensor = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile,
                 Policy.History.KeepLast(5))
    amcl = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
               Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
    latched = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
                  Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
                   Policy.Durability.Volatile, Policy.History.KeepLast(100))
    imu_w = DataWriter(dp, Topic(dp, "rt/imu", Imu), qos=sensor)
    pose_w = DataWriter(dp, Topic(dp, "rt/amcl_pose", PoseWithCovarianceStamped), qos=amcl)
    control_w = DataWriter(dp, Topic(dp, "rt/uibo/control", String), qos=reliable)
    goal_r = DataReader(dp, Topic(dp, "rt/goal_pose", PoseStamped), qos=reliable)
    map_r = DataReader(dp, Topic(dp, "rt/uibo/roughness", OccupancyGrid), qos=latched)
    std_r = DataReader(dp, Topic(dp, "rt/uibo/roughness_std", OccupancyGrid), qos=latched)
    state_r = DataReader(dp, Topic(dp, "rt/uibo/state", String), qos=latched)
    mask_r = DataReader(dp, Topic(dp, "rt/uibo/speed_mask", OccupancyGrid), qos=latched)
    info_r = DataReader(dp, Topic(dp, "rt/uibo/costmap_filter_info", CostmapFilterInfo),
                        qos=latched)
    cloud_r = DataReader(dp, Topic(dp, "rt/uibo/observations", PointCloud2), qos=latched)
    diag_r = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray), qos=reliable)
    rosout_r = DataReader(dp, Topic(dp, "rt/rosout", Log),
                          qos=Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000),
                                  Policy.Durability.TransientLocal, Policy.History.KeepLast(1000)))
    # Malformed CDR under the IMU's type name, from a second participant (a second writer of
    # the same topic name with another structure).
    bad_dp = DomainParticipant(0)
    bad_imu_w = DataWriter(bad_dp, Topic(bad_dp, "rt/imu", TruncatedImu), qos=sensor)
    # And a writer of another type (std_msgs/String) on the IMU topic, from a third: DDS does
    # not match it with the node's reader, the node must notice it in discovery.
    wrong_dp = DomainParticipant(0)
    wrong_w = None

    server = ActionServer(dp) if args.action else None

    def goals_ready() -> bool:
        return server.ready() if server else len(goal_r.get_matched_publications()) > 0

    # Wait for the node's readers (discovery over unicast on loopback).
    deadline = time.monotonic() + 30
    while (len(imu_w.get_matched_subscriptions()) == 0
           or len(pose_w.get_matched_subscriptions()) == 0
           or not goals_ready()):
        if node.poll() is not None or time.monotonic() > deadline:
            raise SystemExit("the node did not appear within 30 s")
        time.sleep(0.05)
    report["discovery_s"] = 30 - (deadline - time.monotonic())

    b = args.bounds
    robot = Robot(0.5 * (b[0] + b[1]) - 2.0, 0.5 * (b[2] + b[3]) - 2.0, rng)
    goals: list[dict] = []
    rosout: list[str] = []
    states: list[dict] = []
    sent = {"imu": 0, "poses": 0, "bad_imu": 0, "nan_pose": 0, "future_pose": 0}
    last_map = None
    published: list[list[float]] = []  # the pose estimates sent, latest last
    last = {"mask": None, "info": None, "cloud": None}
    diagnostics: list[dict] = []

    def est() -> tuple[float, float]:
        return robot.x + robot.err[0], robot.y + robot.err[1]

    def drain(t: float) -> None:
        nonlocal last_map
        if server:
            server.poll(t, robot, goals)
        # (After the node leaves, its writers' disposals arrive as InvalidSample: skipped.)
        for g in goal_r.take(N=100):
            if not isinstance(g, PoseStamped):
                continue
            p = g.pose.position
            goals.append({"t": t, "x": p.x, "y": p.y, "frame": g.header.frame_id,
                          "stamp": g.header.stamp.seconds(), "from": [robot.x, robot.y]})
            robot.goal = (p.x, p.y)
        for m in map_r.take(N=10):
            if isinstance(m, OccupancyGrid):
                last_map = m
        for name, reader, kind in (("mask", mask_r, OccupancyGrid),
                                   ("info", info_r, CostmapFilterInfo),
                                   ("cloud", cloud_r, PointCloud2)):
            for m in reader.take(N=10):
                if isinstance(m, kind):
                    last[name] = m
        for d in diag_r.take(N=100):
            if isinstance(d, DiagnosticArray):
                for st in d.status:
                    diagnostics.append({"t": t, "level": st.level, "name": st.name,
                                        "message": st.message,
                                        "values": {kv.key: kv.value for kv in st.values}})
        for s in state_r.take(N=10):
            if isinstance(s, String):
                states.append(json.loads(s.data))
        for log in rosout_r.take(N=1000):
            if isinstance(log, Log):
                rosout.append(f"{log.level} {log.name}: {log.msg}")

    # The initial pose (AMCL publishes one at start-up), then the drive.
    t = 100.0
    ex, ey = est()
    pose_w.write(pose_message(t, ex, ey, LOC_STD ** 2))
    published.append([t, ex, ey])
    sent["poses"] += 1
    start = time.monotonic()
    steps = int(args.duration / IMU_DT)
    imu = Imu(header=Header(frame_id="imu_link"))
    lag_max = 0.0
    rss: list[dict] = []
    rss_next = time.monotonic()
    for k in range(steps):
        t = 100.0 + k * IMU_DT
        robot.step(IMU_DT)
        if server:
            server.step(t, robot)
        imu.header.stamp = Time.of(t)
        imu.linear_acceleration.z = GRAVITY + terrain(robot.x, robot.y) * rng.gauss(0, 1)
        imu_w.write(imu)
        sent["imu"] += 1
        if robot.moved >= POSE_EVERY:
            robot.moved = 0.0
            ex, ey = est()
            pose_w.write(pose_message(t, ex, ey, LOC_STD ** 2))
            published.append([t, ex, ey])
            sent["poses"] += 1
        if k == steps // 2:
            # The bad input, midway: malformed CDR, a NaN covariance, a pose from the future.
            for _ in range(5):
                bad_imu_w.write(TruncatedImu(header=Header(stamp=Time.of(t), frame_id="imu_link")))
                sent["bad_imu"] += 1
            m = pose_message(t, ex, ey, float("nan"))
            pose_w.write(m)
            sent["nan_pose"] += 1
            pose_w.write(pose_message(t + 1000.0, ex, ey, LOC_STD ** 2))
            sent["future_pose"] += 1
            wrong_w = DataWriter(wrong_dp, Topic(wrong_dp, "rt/imu", String), qos=sensor)
            wrong_w.write(String(data="not an IMU sample"))
            sent["wrong_type"] = 1
            report["udp"] = udp_bindings()
        if args.rss_every > 0 and time.monotonic() >= rss_next:
            rss_next += args.rss_every
            status = Path(f"/proc/{node.pid}/status").read_text()
            kb = next(int(line.split()[1]) for line in status.splitlines()
                      if line.startswith("VmRSS:"))
            rss.append({"t": t, "rss_mb": kb / 1024,
                        "observations": states[-1]["gp_observations"] if states else 0,
                        "goal_latency_ms_max": states[-1]["counters"]["goal_latency_ms_max"]
                        if states else 0.0})
        if k % 20 == 0:
            drain(t)
            ahead = (t - 100.0) / args.rate - (time.monotonic() - start)
            if ahead > 0:
                time.sleep(ahead)
            else:
                lag_max = max(lag_max, -ahead)
    final_t = t
    # Let the node catch up, ask for the last map, then shut it down.
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        drain(final_t)
        if states and states[-1]["clock"] >= final_t - 1.0 and states[-1]["counters"]["maps"] > 0:
            break
        time.sleep(0.05)
    caught_up = time.monotonic() - (deadline - 15)
    # One more pose so that the node publishes a map and state at the very end.
    ex, ey = est()
    pose_w.write(pose_message(final_t + IMU_DT, ex, ey, LOC_STD ** 2))
    published.append([final_t + IMU_DT, ex, ey])
    time.sleep(1.0)
    drain(final_t + IMU_DT)
    control_w.write(String(data="shutdown"))
    node.wait(timeout=20)
    drain(final_t + IMU_DT)

    report.update({
        "sent": sent,
        "final_t": final_t,
        "wall_s": time.monotonic() - start,
        "peer_lag_max_s": lag_max,
        "catch_up_s": caught_up,
        "goals": goals,
        "states": states[-3:],
        "rosout": rosout,
        "path": robot.path,
        "published": published,
        "rss": rss,
        "feedback_sent": server.feedback_sent if server else 0,
        "results": {gid.hex(): g["status"] for gid, g in server.goals.items()} if server else {},
        "groups": joined_groups(),
        "bounds": args.bounds,
    })
    report["diagnostics"] = diagnostics
    if last["info"] is not None:
        i = last["info"]
        report["filter_info"] = {"type": i.type, "mask_topic": i.filter_mask_topic,
                                 "base": i.base, "multiplier": i.multiplier,
                                 "frame": i.header.frame_id}
    if last["mask"] is not None:
        report["mask"] = {"width": last["mask"].info.width, "height": last["mask"].info.height,
                          "data": list(last["mask"].data)}
    if last["cloud"] is not None:
        c = last["cloud"]
        raw = bytes(c.data)
        n = c.width
        import struct
        points = [list(struct.unpack_from("<4f", raw, k * c.point_step)) for k in range(n)]
        report["cloud"] = {"fields": [(f.name, f.offset, f.datatype, f.count) for f in c.fields],
                           "point_step": c.point_step, "row_step": c.row_step,
                           "height": c.height, "width": n, "bigendian": c.is_bigendian,
                           "dense": c.is_dense, "frame": c.header.frame_id, "points": points}
    if last_map is not None:
        info = last_map.info
        report["map"] = {
            "width": info.width, "height": info.height, "resolution": info.resolution,
            "origin": [info.origin.position.x, info.origin.position.y],
            "frame": last_map.header.frame_id, "stamp": last_map.header.stamp.seconds(),
            "data": list(last_map.data),
        }
        report["terrain"] = [
            terrain(info.origin.position.x + (i % info.width + 0.5) * info.resolution,
                    info.origin.position.y + (i // info.width + 0.5) * info.resolution)
            for i in range(info.width * info.height)
        ]


if __name__ == "__main__":
    sys.exit(main())

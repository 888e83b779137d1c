#!/usr/bin/env python3
"""A long simulated mission of `uibo-node` against the Cyclone DDS robot of
python/tests/ros2_peer.py (run in a network namespace with only lo): the node's resident memory
over the mission, its goal latency as the GP grows, and whether it keeps up with the IMU.

    python3 bench/node_mission.py --node target/release/uibo-node --duration 7200 --rate 20

Prints one row per sample (simulated time, observations in the GP, RSS, largest goal latency
so far), the goal latency distribution per bin of observations (from the session's goals.csv:
arrival to publication, and the planning part of it), and the node's final counters. The node runs with the default configuration on a 20 m
box (sparse GP above 3,000 observations), network "loopback".
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """
[ros]
network = "loopback"
[planner]
bounds = [[0.0, 20.0], [0.0, 20.0]]
lengthscale = 1.5
signal_std = 0.2
noise_std = 0.05
mean = 0.45
[mission]
goal_tolerance = 0.6
goal_timeout = 60.0
"""


def quantile(values: list[float], q: float) -> float:
    """The q-quantile by linear interpolation between order statistics (numpy's default)."""
    v = sorted(values)
    h = (len(v) - 1) * q
    lo = int(h)
    return v[lo] + (h - lo) * (v[min(lo + 1, len(v) - 1)] - v[lo])


def print_latency(goals: list[dict], width: int) -> None:
    """Goal latency (arrival to publication), and its planning part, per bin of observations
    in the GP, from the session's goals.csv."""
    print(f"{'obs':>11} {'goals':>5} {'latency p50':>11} {'p90':>7} {'max':>7}"
          f" {'planning p50':>12} {'p90':>7} {'max':>7} {'queued max':>10}")
    bins: dict[int, list[dict]] = {}
    for g in goals:
        bins.setdefault(int(g["observations"]) // width, []).append(g)
    for b in sorted(bins):
        rows = bins[b]
        lat = [float(g["latency_ms"]) for g in rows]
        plan = [float(g["planning_ms"]) for g in rows]
        queued = [float(g["queued_ms"]) for g in rows]
        print(f"{b * width:5d}-{(b + 1) * width - 1:<5d} {len(rows):5d} {quantile(lat, 0.5):11.1f}"
              f" {quantile(lat, 0.9):7.1f} {max(lat):7.1f} {quantile(plan, 0.5):12.1f}"
              f" {quantile(plan, 0.9):7.1f} {max(plan):7.1f} {max(queued):10.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--node", default=str(ROOT / "target/release/uibo-node"))
    ap.add_argument("--duration", type=float, default=7200.0, help="simulated seconds")
    ap.add_argument("--rate", type=float, default=20.0, help="simulated seconds per wall second")
    ap.add_argument("--rss-every", type=float, default=5.0, help="wall seconds between samples")
    ap.add_argument("--bin", type=int, default=500, help="observations per latency row")
    ap.add_argument("--keep", help="copy the node's session (goals.csv, ...) here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "node.toml").write_text(CONFIG)
        cmd = ["unshare", "--net", "--", "sh", "-c", 'ip link set lo up && exec "$0" "$@"',
               sys.executable, str(ROOT / "python/tests/ros2_peer.py"), "--node", args.node,
               "--config", str(tmp / "node.toml"), "--report", str(tmp / "report.json"),
               "--duration", str(args.duration), "--rate", str(args.rate),
               "--bounds", "0", "20", "0", "20", "--rss-every", str(args.rss_every),
               f"--node-arg=--out={tmp / 'session'}"]
        if shutil.which("unshare") is None:
            raise SystemExit("needs unshare (util-linux)")
        subprocess.run(cmd, check=True, timeout=args.duration / args.rate * 3 + 120)
        r = json.loads((tmp / "report.json").read_text())
        with open(tmp / "session" / "goals.csv", newline="") as f:
            goals = list(csv.DictReader(f))
        if args.keep:
            shutil.copytree(tmp / "session", args.keep, dirs_exist_ok=True)
    print(f"{'sim s':>8} {'obs':>6} {'RSS MB':>8} {'goal ms max':>12}")
    for row in r["rss"]:
        print(f"{row['t'] - 100:8.0f} {row['observations']:6d} {row['rss_mb']:8.1f} "
              f"{row['goal_latency_ms_max']:12.2f}")
    print_latency(goals, args.bin)
    c = r["node_counters"]
    print(json.dumps({"sent_imu": r["sent"]["imu"], "node": c, "peer_lag_max_s": r["peer_lag_max_s"],
                      "wall_s": r["wall_s"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""A long simulated mission of `uibo-node` against the Cyclone DDS robot of
python/tests/ros2_peer.py (run in a network namespace with only lo): the node's resident memory
over the mission, its goal latency as the GP grows, and whether it keeps up with the IMU.

    python3 bench/node_mission.py --node target/release/uibo-node --duration 7200 --rate 20

Prints one row per sample (simulated time, observations in the GP, RSS, largest goal latency
so far) and the node's final counters. The node runs with the default configuration on a 20 m
box (sparse GP above 3,000 observations), network "loopback".
"""

from __future__ import annotations

import argparse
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--node", default=str(ROOT / "target/release/uibo-node"))
    ap.add_argument("--duration", type=float, default=7200.0, help="simulated seconds")
    ap.add_argument("--rate", type=float, default=20.0, help="simulated seconds per wall second")
    ap.add_argument("--rss-every", type=float, default=5.0, help="wall seconds between samples")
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
    print(f"{'sim s':>8} {'obs':>6} {'RSS MB':>8} {'goal ms max':>12}")
    for row in r["rss"]:
        print(f"{row['t'] - 100:8.0f} {row['observations']:6d} {row['rss_mb']:8.1f} "
              f"{row['goal_latency_ms_max']:12.2f}")
    c = r["node_counters"]
    print(json.dumps({"sent_imu": r["sent"]["imu"], "node": c, "peer_lag_max_s": r["peer_lag_max_s"],
                      "wall_s": r["wall_s"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

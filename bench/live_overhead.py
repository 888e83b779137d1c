#!/usr/bin/env python3
"""Wall time of the default main job with and without `--live` (a client connecting as soon
as the server listens and subscribing to every channel), and of CSV-only output, runs
alternating side by side.

    python3 bench/live_overhead.py [--uibo target/release/uibo] [--rounds 3]

Prints one line per run and the ratios of the medians. The client is the protocol client of
python/tests/test_live.py (Foxglove's WebSocket protocol, loopback only).
"""

from __future__ import annotations

import argparse
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python" / "tests"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def timed(cmd: list[str], client_port: int | None = None) -> tuple[float, int]:
    from test_live import FoxgloveClient

    received = []
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    thread = None
    if client_port is not None:
        def listen() -> None:
            client = FoxgloveClient(client_port, time.monotonic() + 3600)
            client.read_until_closed()
            received.append(len(client.messages))
        thread = threading.Thread(target=listen)
        thread.start()
    _, err = proc.communicate(timeout=3600)
    seconds = time.monotonic() - start
    if proc.returncode != 0:
        raise SystemExit(err.decode())
    if thread is not None:
        thread.join(timeout=60)
    return seconds, (received[0] if received else 0)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--uibo", default=str(REPO / "target" / "release" / "uibo"))
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    times: dict[str, list[float]] = {"csv": [], "csv+mcap": [], "csv+mcap --live": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name in times:
                out = Path(tmp) / f"{r}-{name.replace(' ', '_')}"
                cmd = [args.uibo, "run", "--quiet", "--out", str(out)]
                port = None
                if name == "csv":
                    cmd += ["--format", "csv"]
                if name.endswith("--live"):
                    port = free_port()
                    # no --live-wait: waiting for the viewer is not the server's cost
                    cmd += ["--live", f"127.0.0.1:{port}"]
                seconds, messages = timed(cmd, port)
                size = sum(p.stat().st_size for p in out.rglob("*.mcap")) / 1e6
                extra = f", {messages} messages received" if port else ""
                print(f"round {r}: {name:16} {seconds:6.2f} s, {size:6.1f} MB of MCAP{extra}",
                      flush=True)
                times[name].append(seconds)
                shutil.rmtree(out)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"median: csv {med['csv']:.2f} s, csv+mcap {med['csv+mcap']:.2f} s "
          f"({med['csv+mcap'] / med['csv']:.2f}x), with --live {med['csv+mcap --live']:.2f} s "
          f"({med['csv+mcap --live'] / med['csv+mcap']:.3f}x of csv+mcap)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

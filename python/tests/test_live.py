"""`uibo run --live` and `uibo replay --live` against a client of Foxglove's WebSocket protocol
written here from its published specification (docs/outputs.md, "Live view"), on loopback only.

The client (subprotocol `foxglove.sdk.v1`, the Foxglove SDK's name for protocol v1) reads the
server's `serverInfo` and `advertise` JSON messages, subscribes to every channel, and decodes
the binary `messageData` (opcode 1: subscription id u32, log time u64, payload) and `time`
(opcode 2: u64) frames; payloads are decoded by `mcap-protobuf-support` from the schema the
advertisement carries (a base64 FileDescriptorSet). What arrives is compared with the MCAP
file the same run writes, and that file with the file of a run without `--live`.

`websockets`, `mcap` and `mcap-protobuf-support` come from requirements-test.txt. Every
process and every receive is bounded in time; everything binds 127.0.0.1.
"""

from __future__ import annotations

import base64
import contextlib
import json
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

from test_planner_experiment import REPO, cli_command

RUN = ["--trials", "1", "--iterations", "5", "--seed", "11", "--methods", "uibo-ducb",
       "--set", "mcap.grid=12", "--quiet"]
TIMEOUT = 600


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*cli_command(), *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def streamed(args: list[str], act=None) -> "FoxgloveClient":
    """Runs `uibo *args --live 127.0.0.1:PORT --live-wait`, connects a client, lets `act(client)`
    talk to it (default: read until the server closes), and checks the process ended well."""
    port = free_port()
    proc = start(*args, "--live", f"127.0.0.1:{port}", "--live-wait")
    try:
        client = FoxgloveClient(port, time.monotonic() + TIMEOUT)
        (act or FoxgloveClient.read_until_closed)(client)
        _, stderr = proc.communicate(timeout=TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr.decode()
    return client


class FoxgloveClient:
    """A minimal Foxglove WebSocket protocol client: connect, subscribe to everything, read."""

    def __init__(self, port: int, deadline: float):
        from websockets.sync.client import connect

        last = None
        self.stack = contextlib.ExitStack()
        while time.monotonic() < deadline:
            try:
                self.ws = self.stack.enter_context(connect(
                    f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                    open_timeout=5, max_size=None))
                break
            except OSError as e:  # not listening yet
                last = e
                time.sleep(0.05)
        else:
            raise TimeoutError(f"no server on 127.0.0.1:{port}: {last}")
        assert self.ws.subprotocol == "foxglove.sdk.v1"
        self.deadline = deadline
        self.server_info: dict = {}
        self.channels: dict[int, dict] = {}
        self.subscriptions: dict[int, int] = {}
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time, payload)
        self.times: list[int] = []

    def recv(self, timeout: float | None = None) -> bool:
        """Handles one frame (or none within `timeout` s); False once the server has closed the
        connection."""
        from websockets.exceptions import ConnectionClosed

        wait = max(0.1, self.deadline - time.monotonic()) if timeout is None else timeout
        try:
            frame = self.ws.recv(timeout=wait)
        except ConnectionClosed:
            return False
        except TimeoutError:
            return True
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                new = []
                for channel in msg["channels"]:
                    self.channels[channel["id"]] = channel
                    new.append(channel["id"])
                subs = []
                for cid in new:
                    sid = len(self.subscriptions) + 1
                    self.subscriptions[sid] = cid
                    subs.append({"id": sid, "channelId": cid})
                self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            return True
        opcode = frame[0]
        if opcode == 1:
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = self.channels[self.subscriptions[sid]]["topic"]
            self.messages.append((topic, log_time, bytes(frame[13:])))
        elif opcode == 2:
            (stamp,) = struct.unpack_from("<Q", frame, 1)
            self.times.append(stamp)
        return True

    def read_until_closed(self) -> None:
        while self.recv():
            assert time.monotonic() < self.deadline, "the server never closed the connection"
        self.stack.close()

    def decode(self, topic: str) -> list:
        from mcap.records import Schema
        from mcap_protobuf.decoder import DecoderFactory

        (channel,) = [c for c in self.channels.values() if c["topic"] == topic]
        assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
        schema = Schema(id=1, name=channel["schemaName"], encoding="protobuf",
                        data=base64.b64decode(channel["schema"]))
        decoder = DecoderFactory().decoder_for("protobuf", schema)
        return [decoder(p) for t, _, p in self.messages if t == topic]


def file_messages(path: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The MCAP file of the sample run without a live view."""
    out = tmp_path_factory.mktemp("live") / "reference"
    subprocess.run([*cli_command(), "run", *RUN, "--out", str(out)], cwd=REPO, check=True,
                   timeout=TIMEOUT)
    return out / "mcap" / "uibo-ducb" / "trial-0.mcap"


def test_a_live_run_streams_every_message_of_its_file_and_the_file_is_unchanged(
    tmp_path, reference
):
    out = tmp_path / "live"
    client = streamed(["run", *RUN, "--out", str(out)])
    assert "time" in client.server_info["capabilities"]
    written = out / "mcap" / "uibo-ducb" / "trial-0.mcap"
    assert written.read_bytes() == reference.read_bytes(), "--live changed the file"

    in_file = file_messages(written)
    topics = {c["topic"]: c["schemaName"] for c in client.channels.values()}
    assert set(topics) == set(in_file)
    # --live-wait: subscribed before the first message, so every message arrived, in order
    for topic, messages in in_file.items():
        live_times = [t for tp, t, _ in client.messages if tp == topic]
        assert live_times == [t for t, _ in messages], topic
        live = [m.SerializeToString() for m in client.decode(topic)]
        assert live == [m.SerializeToString() for _, m in messages], topic
    grids = client.decode("/gp/posterior")
    assert len(grids) == 6 and [f.name for f in grids[-1].fields] == ["mean", "std",
                                                                     "acquisition"]
    assert grids[-1].data == in_file["/gp/posterior"][-1][1].data
    # the server's clock follows the simulation
    assert client.times == sorted(client.times) and client.times[0] == 0
    assert client.times[-1] == max(t for _, t, _ in client.messages)


def test_a_client_that_leaves_mid_run_does_not_stop_or_change_the_run(tmp_path, reference):
    def leave(client: FoxgloveClient) -> None:
        while len(client.messages) < 3:
            assert client.recv()
        client.stack.close()

    out = tmp_path / "leaves"
    streamed(["run", *RUN, "--out", str(out)], leave)
    written = out / "mcap" / "uibo-ducb" / "trial-0.mcap"
    assert written.read_bytes() == reference.read_bytes()


def test_a_port_in_use_is_an_error_naming_the_address_before_any_work(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = tmp_path / "never"
        result = subprocess.run(
            [*cli_command(), "run", *RUN, "--out", str(out), "--live", f"127.0.0.1:{port}"],
            cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT,
        )
    assert result.returncode == 1
    assert f"127.0.0.1:{port}" in result.stderr
    assert not out.exists(), "work started before the address was bound"


def test_live_options_are_checked_before_any_work(tmp_path):
    out = tmp_path / "never"
    result = subprocess.run(
        [*cli_command(), "run", *RUN, "--out", str(out), "--live", f"127.0.0.1:{free_port()}",
         "--live-trial", "7"],
        cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT,
    )
    assert result.returncode == 1
    assert "trial 7" in result.stderr and "uibo-ducb" in result.stderr
    assert not (out / "iterations.csv").exists() and not list(out.glob("mcap/**/*.mcap"))
    result = subprocess.run(
        [*cli_command(), "run", *RUN, "--out", str(out), "--live-wait"],
        cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT,
    )
    assert result.returncode == 2 and "--live" in result.stderr


def test_a_live_replay_streams_the_growing_track_then_the_map_of_map_mcap(tmp_path):
    bag = tmp_path / "sim.mcap"
    subprocess.run([*cli_command(), "simulate-bag", "--out", str(bag), "--lanes", "1",
                    "--single-pass"], cwd=REPO, check=True, capture_output=True,
                   timeout=TIMEOUT)
    out = tmp_path / "replay"
    client = streamed(["replay", str(bag), "--imu-topic", "/imu/data", "--pose-topic",
                       "/odometry/filtered", "--grid", "20", "--out", str(out), "--quiet"])
    in_file = file_messages(out / "map.mcap")
    (live_map,) = client.decode("/map")
    (file_map,) = [m for _, m in in_file["/map"]]
    assert live_map.SerializeToString() == file_map.SerializeToString()
    clouds = client.decode("/observations")
    sizes = [len(c.data) // c.point_stride for c in clouds]
    assert len(clouds) > 2 and sizes[:-1] == sorted(sizes[:-1]), "the track grows"
    assert clouds[-1].SerializeToString() == in_file["/observations"][0][1].SerializeToString()
    paths = client.decode("/path")
    assert paths[-1].SerializeToString() == in_file["/path"][0][1].SerializeToString()


def test_live_speed_paces_the_streamed_trial_at_simulated_seconds_per_second(tmp_path,
                                                                            reference):
    times = [t for ts in file_messages(reference).values() for t, _ in ts]
    span = (max(times) - min(times)) / 1e9  # simulated seconds of the trial
    speed = span / 2.0  # so the stream should take about 2 s of wall clock
    arrivals: list[tuple[float, int]] = []

    def clock(client: FoxgloveClient) -> None:
        while client.recv():
            while len(arrivals) < len(client.messages):
                arrivals.append((time.monotonic(), client.messages[len(arrivals)][1]))

    streamed(["run", *RUN, "--out", str(tmp_path / "paced"), "--live-speed", repr(speed)],
             clock)
    (w0, t0), (w1, t1) = arrivals[0], arrivals[-1]
    # wall time between the first and the last message ≥ their simulated time apart / speed
    assert w1 - w0 >= 0.9 * (t1 - t0) / 1e9 / speed, (w1 - w0, (t1 - t0) / 1e9 / speed)
    assert w1 - w0 >= 1.5


def test_live_hold_keeps_serving_after_the_run_until_interrupted(tmp_path):
    import signal

    port = free_port()
    out = tmp_path / "held"
    proc = start("run", *RUN, "--out", str(out), "--live", f"127.0.0.1:{port}", "--live-wait",
                 "--live-hold")
    try:
        client = FoxgloveClient(port, time.monotonic() + TIMEOUT)
        deadline = time.monotonic() + TIMEOUT
        while not (out / "summary.csv").exists():
            assert time.monotonic() < deadline and proc.poll() is None
            assert client.recv(timeout=0.1)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            assert client.recv(timeout=0.1), "the server closed the connection"
        assert proc.poll() is None, "ended although --live-hold"
        assert client.ws.ping().wait(timeout=10), "the connection is no longer served"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        client.stack.close()
    finally:
        proc.kill()
    assert proc.returncode != 0  # ended by the interrupt
    assert (out / "mcap" / "uibo-ducb" / "trial-0.mcap").is_file()

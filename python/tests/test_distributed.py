"""uibo.distributed.run_sweep on a local Ray instance gives exactly the CLI's files.

The reference is the real `uibo` binary (`uibo run`, rust_builds.py), run on the same
configuration and seed; the sweep's folders must match it byte for byte.
"""

from __future__ import annotations

import csv
import ipaddress
import os
import subprocess
import types
from pathlib import Path

import numpy as np
import pytest

import uibo
from uibo import distributed

ROOT = Path(__file__).resolve().parents[2]
# Includes a localisation-aware method (docs/method.md §9): Ray runs every method the CLI runs.
SMALL = [
    "--trials", "3", "--iterations", "5", "--methods", "bo-ducb,uibo-ducb,uibo-ducb-aware",
    "--seed", "4",
]  # fmt: skip


def cli_run(out: Path, *extra: str) -> None:
    from rust_builds import uibo_command

    subprocess.run(
        [*uibo_command(), "run", "--out", str(out), "--quiet", *SMALL, *extra],
        cwd=ROOT,
        check=True,
    )


def tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def local_ray():
    import ray

    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def descendants(root: int) -> set[int]:
    """`root` and every process below it, from the parent ids in /proc/<pid>/stat."""
    parent = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:  # the process ended meanwhile
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = {root}, [root]
    while frontier:
        p = frontier.pop()
        children = [c for c, pp in parent.items() if pp == p and c not in found]
        found.update(children)
        frontier.extend(children)
    return found


def socket_inodes(pids: set[int]) -> set[str]:
    inodes = set()
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    return inodes


def listening_addresses(inodes: set[str]) -> list[str]:
    """Local addresses of the listening TCP sockets among `inodes` (/proc/net/tcp, tcp6)."""
    out = []
    for table, width in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 16)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            host, port = local.split(":")
            raw = bytes.fromhex(host)
            # the kernel prints each 32-bit word in host (little-endian) order
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, width, 4))
            ip = ipaddress.ip_address(raw)
            if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped:
                ip = ip.ipv4_mapped
            out.append(f"{ip}:{int(port, 16)}")
    return out


def test_the_local_ray_instance_stays_on_loopback(local_ray):
    """conftest.py's environment keeps the node, its workers and every server Ray starts on
    127.0.0.1, and turns usage reporting off (without it Ray 2.61 takes the eth0 address,
    listens on all interfaces and posts usage statistics)."""
    ray = local_ray
    from ray._common.usage import usage_lib

    assert not usage_lib.usage_stats_enabled()
    (node,) = ray.nodes()
    assert node["NodeManagerAddress"] == "127.0.0.1"
    assert ray.util.get_node_ip_address() == "127.0.0.1"
    assert ray.get_runtime_context().gcs_address.rsplit(":", 1)[0] == "127.0.0.1"
    worker_ip = ray.get(ray.remote(lambda: ray.util.get_node_ip_address()).remote())
    assert worker_ip == "127.0.0.1"
    addresses = listening_addresses(socket_inodes(descendants(os.getpid())))
    # the GCS, the raylet, the driver's and each worker's core worker server at least
    assert len(addresses) >= 4, addresses
    host = [ipaddress.ip_address(a.rsplit(":", 1)[0]) for a in addresses]
    not_loopback = [a for a, ip in zip(addresses, host) if not ip.is_loopback]
    assert not not_loopback, f"Ray listens beyond loopback: {not_loopback} (all: {addresses})"


def test_a_ray_sweep_writes_the_cli_files_byte_for_byte(tmp_path, local_ray):
    cli_run(tmp_path / "cli", "--format", "csv,mcap")
    summary = distributed.run_sweep(
        trials=3,
        iterations=5,
        seed=4,
        methods=["bo-ducb", "uibo-ducb", "uibo-ducb-aware"],
        out=tmp_path / "ray",
        formats=["csv", "mcap"],
    )
    want, got = tree(tmp_path / "cli"), tree(tmp_path / "ray")
    assert sorted(got) == sorted(want)
    assert sum(name.endswith(".mcap") for name in got) == 9
    for name in want:
        assert got[name] == want[name], f"{name} differs from the CLI's"
    # The returned columns are summary.csv's.
    with open(tmp_path / "cli" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(summary["method"]) == [r["method"] for r in rows]
    np.testing.assert_array_equal(summary["rmse_mean"], [float(r["rmse_mean"]) for r in rows])


def test_a_grid_gives_one_cli_folder_per_point_and_a_combined_summary(tmp_path, local_ray):
    values = [0.03, 0.12]
    summary = distributed.run_sweep(
        trials=3,
        iterations=5,
        seed=4,
        methods=["bo-ducb", "uibo-ducb", "uibo-ducb-aware"],
        out=tmp_path / "grid",
        grid={"noise.localisation_std": values},
    )
    for v in values:
        point = tmp_path / "grid" / f"noise.localisation_std={v}"
        cli_run(tmp_path / f"cli-{v}", "--format", "csv", "--set", f"noise.localisation_std={v}")
        assert tree(point) == tree(tmp_path / f"cli-{v}")
    with open(tmp_path / "grid" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["noise.localisation_std"] for r in rows] == ["0.03"] * 3 + ["0.12"] * 3
    assert [r["method"] for r in rows] == ["bo-ducb", "uibo-ducb", "uibo-ducb-aware"] * 2
    np.testing.assert_array_equal(summary["noise.localisation_std"], [0.03] * 3 + [0.12] * 3)
    np.testing.assert_array_equal(summary["wrmse_mean"], [float(r["wrmse_mean"]) for r in rows])
    # More localisation noise cannot leave every method's result unchanged.
    assert not np.array_equal(summary["rmse_mean"][:3], summary["rmse_mean"][3:])


def test_resume_runs_only_the_missing_trials(tmp_path, local_ray):
    out = tmp_path / "resume"
    distributed.run_sweep(trials=3, iterations=5, seed=4, methods=["uibo-ducb"], out=out)
    before = tree(out)
    config = (out / "config.toml").read_text()
    folder = uibo._uibo._RunFolder(str(out), config, ["csv"], True)
    # A finished run keeps no parts: everything would run again; store two by hand, then
    # resume runs only the rest.
    jobs = folder.pending()
    assert len(jobs) == 6  # 3 uibo-ducb + 3 hidden bo-es reference runs
    for method, trial, hidden in jobs[:2]:
        part, _ = uibo._uibo.run_job(config, method, trial, hidden, False)
        folder.store(method, trial, hidden, part)
    assert len(folder.pending()) == 4
    distributed.run_sweep(
        trials=3, iterations=5, seed=4, methods=["uibo-ducb"], out=out, resume=True
    )
    assert tree(out) == before


def test_bad_sweeps_fail_before_any_task_with_the_key_named(tmp_path):
    with pytest.raises(uibo.ConfigError, match="localisaton_std"):
        distributed.run_sweep(out=tmp_path / "a", grid={"noise.localisaton_std": [0.1]})
    with pytest.raises(uibo.ConfigError, match="non-empty list"):
        distributed.run_sweep(out=tmp_path / "b", grid={"noise.localisation_std": []})
    with pytest.raises(uibo.ConfigError, match="trials"):
        distributed.run_sweep(out=tmp_path / "c", grid={"trials": ["many"]})
    with pytest.raises(uibo.ConfigError, match="trials"):
        distributed.run_sweep(out=tmp_path / "d", trials=0)
    # any Mapping is a configuration (the annotation says so), not only a dict
    with pytest.raises(uibo.ConfigError, match="execution_sd"):
        distributed.run_sweep(
            types.MappingProxyType({"noise": {"execution_sd": 0.1}}), out=tmp_path / "m"
        )
    with pytest.raises(uibo.InvalidInputError, match="format"):
        distributed.run_sweep(out=tmp_path / "e", formats=["parquet"])
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(uibo.UiboError, match="not a directory"):
        distributed.run_sweep(out=tmp_path / "file", trials=1, iterations=1)


def test_grid_points_are_the_cartesian_product_in_key_order():
    points = distributed.grid_points({"a.b": [1, 2], "c": ["x", "y", "z"]})
    assert points[:2] == [{"a.b": 1, "c": "x"}, {"a.b": 1, "c": "y"}]
    assert len(points) == 6
    assert distributed.point_name(points[-1]) == "a.b=2,c=z"
    assert distributed.grid_points(None) == [{}]

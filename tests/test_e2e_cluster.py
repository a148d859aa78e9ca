"""A two-node Ray cluster on the loopback interface whose nodes cannot see the output folder:
`pipeline run --address` runs the smoke study on both nodes, and only the driver writes the
store (docs/architecture.md, "The pipeline": Executor, on a cluster; workers hand a segment's files
back through Ray's object store).

Each node is a `ray start --block` in a mount namespace of its own (`unshare -m`, as root, as CI
runs) where an empty tmpfs hides the output folder; the driver, this test's process, sees the
real one. A worker that wrote into the store would write into its tmpfs, and the driver's folder
would miss those files.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import cli_env, run_pipeline

from pipeline.study import spec as studies

pytestmark = pytest.mark.slow

CLUSTER_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "1", "RAY_AUTH_MODE": "disabled"}
"""`ray start` refuses a second node on one machine unless multi-node clusters are enabled (the
switch Ray reads for Windows and macOS); every node is given --node-ip-address=127.0.0.1. A
loopback cluster needs no token."""

MARKER = "visible-to-the-driver-only"

CHECK_NODES = """
import os, sys, time, ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
ray.init(address=sys.argv[1])
deadline = time.time() + 60
while len([n for n in ray.nodes() if n["Alive"]]) < 2:
    assert time.time() < deadline, "the second node did not join"
    time.sleep(0.5)
@ray.remote(num_cpus=1)
def sees(path):
    return os.path.exists(path)
nodes = [n["NodeID"] for n in ray.nodes() if n["Alive"]]
print([ray.get(sees.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False))
       .remote(sys.argv[2])) for n in nodes])
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _masked_node(hidden: Path, *ray_args: str) -> subprocess.Popen[bytes]:
    """`ray start --block ARGS` in a mount namespace where `hidden` is an empty tmpfs."""
    ray = str(Path(sys.executable).with_name("ray"))
    script = f'mount -t tmpfs tmpfs "{hidden}" && exec "{ray}" start --block "$@"'
    return subprocess.Popen(
        ["unshare", "-m", "sh", "-c", script, "node", "--num-cpus=1",
         "--node-ip-address=127.0.0.1", *ray_args],
        env=cli_env(**CLUSTER_ENV), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _wait_for_port(port: int, node: subprocess.Popen[bytes], timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while True:
        assert node.poll() is None, "the head node did not start"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            assert time.monotonic() < deadline, "the head node did not open its port"
            time.sleep(0.2)


@pytest.fixture
def private_cluster(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    """A head node and a second node, one CPU each, on 127.0.0.1, neither seeing `out`."""
    if os.geteuid() != 0:
        pytest.skip("mount namespaces need root (CI runs as root)")
    out = tmp_path / "out"
    out.mkdir()
    (out / MARKER).write_text("the driver's disk")
    port = _free_port()
    nodes = [_masked_node(out, "--head", f"--port={port}", "--include-dashboard=false")]
    try:
        _wait_for_port(port, nodes[0])
        nodes.append(_masked_node(out, f"--address=127.0.0.1:{port}"))
        yield f"127.0.0.1:{port}", out
    finally:
        for node in nodes:
            try:
                os.killpg(node.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            node.wait()


def test_smoke_on_a_two_node_cluster_without_a_shared_folder(
    private_cluster: tuple[str, Path],
) -> None:
    address, out = private_cluster
    seen = subprocess.run([sys.executable, "-c", CHECK_NODES, address, str(out / MARKER)],
                          env=cli_env(**CLUSTER_ENV), capture_output=True, text=True,
                          timeout=120)
    assert seen.returncode == 0, seen.stderr
    assert seen.stdout.split("\n")[-2] == "[False, False]"  # no node sees the driver's folder

    result = run_pipeline("run", "smoke", "--out", str(out), "--address", address,
                          **CLUSTER_ENV)
    assert result.returncode == 0, result.stdout
    assert "on 2 CPUs" in result.stdout
    folder = out / "smoke"
    summaries = [json.loads(p.read_text()) for p in folder.glob("checkpoints/*/segment-*.json")]
    assert len({s["node"] for s in summaries}) == 2
    answer = run_pipeline(
        "query", str(folder), "SELECT count(*) AS n FROM trials", "--format", "csv"
    )
    assert answer.stdout.split() == ["n", str(studies.load("smoke").total_trials())]
    status = run_pipeline("status", str(folder), "--verify", "--json")
    assert json.loads(status.stdout)["state"] == "complete", status.stdout
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["starts"][0]["address"] == address

"""A two-node Ray cluster on the loopback interface: `pipeline run --address` runs the smoke
study on both nodes (ARCHITECTURE.md, "The pipeline": Executor, on a cluster)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import run_pipeline
from ray.cluster_utils import Cluster

from pipeline import study as studies

pytestmark = pytest.mark.slow

LOOPBACK_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
"""Ray rewrites a 127.0.0.1 address to the machine's outward IP unless clusters are marked
loopback-only (the switch Ray reads for Windows and macOS); the nodes listen on 127.0.0.1."""


@pytest.fixture
def cluster() -> Iterator[Cluster]:
    """A head node and a second node, one CPU each, both on 127.0.0.1."""
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False, "node_ip_address": "127.0.0.1"},
    )
    try:
        c.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        c.wait_for_nodes()
        yield c
    finally:
        c.shutdown()


def test_smoke_on_a_two_node_cluster(cluster: Cluster, tmp_path: Path) -> None:
    result = run_pipeline(
        "run", "smoke", "--out", str(tmp_path), "--address", cluster.address, **LOOPBACK_ONLY
    )
    assert result.returncode == 0, result.stdout
    assert "on 2 CPUs" in result.stdout
    folder = tmp_path / "smoke"
    summaries = [json.loads(p.read_text()) for p in folder.glob("checkpoints/*/segment-*.json")]
    assert len({s["node"] for s in summaries}) == 2
    answer = run_pipeline(
        "query", str(folder), "SELECT count(*) AS n FROM trials", "--format", "csv"
    )
    assert answer.stdout.split() == ["n", str(studies.load("smoke").total_trials())]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["starts"][0]["address"] == cluster.address

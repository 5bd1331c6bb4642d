"""The cover cache built on a Dask cluster (``starsplus oracle --cluster``): byte-identical, resumable.

A ``LocalCluster`` of 2 worker processes stands in for a real cluster: the workers get the graph
once, return each partition's arrays, and the client writes the partition files; the cache must be
the local build's, file for file, and a build interrupted half-way must finish on the cluster.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from starsplus.errors import StarsError
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.oracle.cover.build import build_partition, search_graph
from starsplus.oracle.cover.partition import groups, spatial_partition
from starsplus.oracle.cover.store import content_digest
from starsplus.oracle.matrix import compute_matrices, network_key
from starsplus.oracle.select import make_oracle

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.slow  # a LocalCluster of 2 worker processes (seconds to start and stop)

SIZE, MIN_LEN = 15, 2


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as lc:
        yield lc.scheduler_address


def _folder(cache: Path, net) -> Path:
    return cache / "cover" / f"{network_key(net)}-s{SIZE}-L{MIN_LEN}"


def test_cluster_build_is_byte_identical_to_the_local_build(tmp_path, cluster):
    net = manhattan_grid(6, 15)
    local = make_oracle(net, "cache", cache=tmp_path / "local", partition_size=SIZE, min_len=MIN_LEN, jobs=1)
    calls = []
    remote = make_oracle(net, "cache", cache=tmp_path / "remote", partition_size=SIZE, min_len=MIN_LEN,
                         cluster=cluster, progress=lambda done, total: calls.append((done, total)))
    assert not remote.cache_hit and remote.key == local.key
    n_parts = json.loads((_folder(tmp_path / "remote", net) / "cache.json").read_text())["partitions"]
    assert n_parts > 3 and calls[0] == (0, n_parts) and calls[-1] == (n_parts, n_parts)
    a, b = content_digest(_folder(tmp_path / "local", net)), content_digest(_folder(tmp_path / "remote", net))
    assert sorted(a) == sorted(b) and all(a[k] == b[k] for k in a), [k for k in a if a[k] != b.get(k)]
    n = net.n_nodes
    s, t = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    assert np.array_equal(remote.travel_time(s, t), local.travel_time(s, t))
    np.testing.assert_allclose(remote.travel_time(s, t), compute_matrices(net)[0].T, rtol=1e-5, atol=1e-3)


def test_interrupted_build_resumes_on_the_cluster(tmp_path, cluster):
    net = manhattan_grid(5, 12)
    folder = _folder(tmp_path, net)
    parts = folder.with_name(folder.name + ".work")
    parts.mkdir(parents=True)
    dests = groups(spatial_partition(net, SIZE))
    rev = search_graph(net.indptr, net.indices, net.travel_time_s.astype(np.float64), net.n_nodes)
    np.savez(parts / "00001.npz", **build_partition(rev, dests[1], MIN_LEN))  # what a killed build left
    calls = []
    resumed = make_oracle(net, "cache", cache=tmp_path, partition_size=SIZE, min_len=MIN_LEN, cluster=cluster,
                          progress=lambda done, total: calls.append((done, total)))
    assert calls[0] == (1, len(dests)) and len(calls) == len(dests)  # the finished partition is not built again
    assert not parts.exists()
    local = make_oracle(net, "cache", cache=tmp_path / "local", partition_size=SIZE, min_len=MIN_LEN, jobs=1)
    assert content_digest(folder) == content_digest(_folder(tmp_path / "local", net))
    assert make_oracle(net, "cache", cache=tmp_path, partition_size=SIZE, min_len=MIN_LEN, cluster=cluster).cache_hit
    assert resumed.key == local.key


def test_unreachable_scheduler_is_one_clear_error(tmp_path, monkeypatch):
    from starsplus.oracle.cover import cluster as mod

    monkeypatch.setattr(mod, "CONNECT_TIMEOUT_S", 1)
    with pytest.raises(StarsError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        make_oracle(manhattan_grid(4, 6), "cache", cache=tmp_path, partition_size=10, cluster="tcp://127.0.0.1:9")


def test_cli_oracle_on_a_cluster(tmp_path, cluster):
    from typer.testing import CliRunner

    from starsplus.cli import app

    cache = json.dumps(str(tmp_path / "cache"))
    res = CliRunner().invoke(app, ["oracle", "--no-progress", "--cluster", cluster, "--set", 'network.oracle="cache"',
                                   "--set", f"network.cache_dir={cache}", "--set", "network.cache_partition_size=50"])
    assert res.exit_code == 0, res.output
    assert "cover cache" in res.output and "built" in res.output
    again = CliRunner().invoke(app, ["oracle", "--no-progress", "--set", 'network.oracle="cache"',
                                     "--set", f"network.cache_dir={cache}", "--set", "network.cache_partition_size=50"])
    assert again.exit_code == 0 and "loaded" in again.output

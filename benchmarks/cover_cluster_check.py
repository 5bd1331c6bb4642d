"""The cover cache built on a Dask cluster against the local build, on a real network (issue 14).

Builds the scenario's cover cache twice in fresh cache folders: with the local process pool
(``network.cache_jobs``) and as tasks on a ``LocalCluster`` of 2 worker processes (what
``starsplus oracle SCENARIO --cluster ADDRESS`` does on a real cluster), prints both times and
whether every file of the two entries is byte-identical (cache.json's ``build_s`` aside).

Usage: python benchmarks/cover_cluster_check.py [SCENARIO] [--workers 2] [--out /tmp/cover-cluster]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    import distributed

    from starsplus import api
    from starsplus.oracle.cover.store import content_digest

    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="manhattan_sunday")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="/tmp/cover-cluster")
    a = ap.parse_args()
    res = {}
    for how in ("local", "cluster"):
        root = Path(a.out) / f"{a.scenario}-{how}"
        sc = api.Scenario.load(a.scenario, ['network.oracle="cache"', f"network.cache_dir={json.dumps(str(root))}"])
        net = api.load_network(sc)
        t0 = time.perf_counter()
        if how == "cluster":
            with distributed.LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                                          dashboard_address=None) as lc:
                orc = api.build_oracle(sc, net, progress=False, cluster=lc.scheduler_address)
        else:
            orc = api.build_oracle(sc, net, progress=False)
        took = time.perf_counter() - t0
        folder = next((root / "cover").iterdir())
        res[how] = content_digest(folder)
        print(f"{how:8s} {took:8.1f} s  {net.n_nodes:,} nodes, {orc.info['partitions']} partitions, "
              f"{orc.nbytes / 1e6:,.1f} MB, {'loaded' if orc.cache_hit else 'built'}", flush=True)
    print(f"byte-identical: {res['local'] == res['cluster']} ({len(res['local'])} files)")


if __name__ == "__main__":
    main()

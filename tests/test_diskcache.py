"""The one disk cache: keys, complete-or-absent entries, one builder across processes, read-only roots."""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import stat
import time
from pathlib import Path

import numpy as np
import pytest

from starsplus.diskcache import (
    MANIFEST,
    CacheRebuilt,
    Entry,
    cache_root,
    entry,
    get_or_build,
    make_key,
    write_atomic,
)
from starsplus.errors import StarsError

DATA = np.arange(10_000, dtype=np.float64) * 0.5  # what every build computes


def _save(value: np.ndarray, folder: Path) -> None:
    np.save(folder / "data.npy", value)


def _load(folder: Path) -> np.ndarray:
    return np.load(folder / "data.npy")


def _counting_build(counter: Path, sleep_s: float = 0.0):
    def build() -> np.ndarray:
        time.sleep(sleep_s)  # long enough for the other processes to find the lock taken
        with open(counter, "a") as f:
            f.write(f"{os.getpid()}\n")
        return DATA.copy()

    return build


def _builds(counter: Path) -> int:
    return len(counter.read_text().split()) if counter.exists() else 0


def _worker(root: str, counter: str, barrier, results) -> None:
    barrier.wait()  # all start at once
    value, hit = get_or_build(entry("demo", "k" * 32, root), _counting_build(Path(counter), 0.5), _save, _load)
    results.put((os.getpid(), hashlib.sha256(value.tobytes()).hexdigest(), hit))


# ----------------------------------------------------------------------------------------- key, root


def test_key_is_sha256_of_version_and_parts():
    a, b = np.arange(5, dtype=np.int64), np.linspace(0, 1, 3)
    want = hashlib.sha256(b"v1" + a.tobytes() + b.tobytes() + np.float64(2.5).tobytes() + b"s").hexdigest()
    assert make_key("v1", a, b, 2.5, "s") == want[:32]
    assert make_key("v1", a, b, 2.5, "s", length=64) == want
    assert make_key("v2", a, b, 2.5, "s") != make_key("v1", a, b, 2.5, "s")
    assert make_key("v1", a[::-1].copy()) != make_key("v1", a)
    assert make_key("v1", 3) == hashlib.sha256(b"v1" + np.int64(3).tobytes()).hexdigest()[:32]
    with pytest.raises(TypeError):
        make_key("v1", [1, 2])


def test_cache_root_explicit_then_environment_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv("STARSPLUS_CACHE", str(tmp_path / "env"))
    assert cache_root(tmp_path / "x") == tmp_path / "x"
    assert cache_root() == tmp_path / "env"
    monkeypatch.delenv("STARSPLUS_CACHE")
    assert cache_root() == Path.home() / ".cache" / "starsplus"
    assert entry("oracle", "abc", tmp_path).folder == tmp_path / "oracle" / "abc"


@pytest.mark.parametrize("kind,key", [("oracle", "../up"), ("oracle", ".hidden"), ("a/b", "k"), ("oracle", "")])
def test_entry_names_must_be_plain(tmp_path, kind, key):
    with pytest.raises(StarsError, match="plain folder name"):
        entry(kind, key, tmp_path)


def test_write_atomic_keeps_the_suffix_and_leaves_no_temporary(tmp_path):
    arrays = {"a": np.arange(3)}
    write_atomic(tmp_path / "x.npz", lambda p: np.savez(p, **arrays))  # np.savez would append .npz otherwise
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]
    with np.load(tmp_path / "x.npz") as z:
        assert z["a"].tolist() == [0, 1, 2]

    def dies_half_way(p: Path) -> None:
        p.write_bytes(b"half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        write_atomic(tmp_path / "y.npy", dies_half_way)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]


# -------------------------------------------------------------------------------- build, load, rebuild


def test_build_then_load(tmp_path):
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    first, hit1 = get_or_build(where, _counting_build(counter), _save, _load, meta={"n": 3})
    again, hit2 = get_or_build(where, _counting_build(counter), _save, _load)
    assert (hit1, hit2) == (False, True) and _builds(counter) == 1
    assert np.array_equal(first, DATA) and np.array_equal(again, DATA)
    man = where.manifest()
    assert man["files"] == {"data.npy": (where.folder / "data.npy").stat().st_size} and man["meta"] == {"n": 3}
    # only the entry and its lock beside it: no temporary folder left
    assert sorted(p.name for p in where.folder.parent.iterdir()) == ["k1", "k1.lock"]
    assert sorted(p.name for p in where.folder.iterdir()) == ["data.npy", MANIFEST]


def test_use_cache_false_reads_and_writes_nothing(tmp_path):
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    get_or_build(where, _counting_build(counter), _save, _load)
    value, hit = get_or_build(where, _counting_build(counter), _save, _load, use_cache=False)
    assert not hit and _builds(counter) == 2 and np.array_equal(value, DATA)
    get_or_build(entry("demo", "k2", tmp_path / "cache"), _counting_build(counter), _save, _load, use_cache=False)
    assert not (tmp_path / "cache" / "demo" / "k2").exists()


def test_half_written_entry_is_rebuilt(tmp_path):
    """What a killed builder leaves (files but no manifest, a temporary folder) is never read."""
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    where.folder.mkdir(parents=True)
    np.save(where.folder / "data.npy", DATA[:10])  # written, but the build died before the manifest
    stale = where.folder.parent / ".k1.tmp-4242-deadbeef"
    stale.mkdir()
    (stale / "data.npy").write_bytes(b"half a file")
    assert not where.is_complete()
    value, hit = get_or_build(where, _counting_build(counter), _save, _load)
    assert not hit and _builds(counter) == 1 and np.array_equal(value, DATA)
    assert where.is_complete() and np.array_equal(_load(where.folder), DATA)
    assert sorted(p.name for p in where.folder.parent.iterdir()) == ["k1", "k1.lock"]  # the stale folder is gone


def test_damaged_entry_is_rebuilt(tmp_path):
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    get_or_build(where, _counting_build(counter), _save, _load)
    data = where.folder / "data.npy"
    data.write_bytes(data.read_bytes()[:100])  # truncated behind the cache's back: sizes disagree
    assert not where.is_complete()
    value, hit = get_or_build(where, _counting_build(counter), _save, _load)
    assert not hit and _builds(counter) == 2 and np.array_equal(value, DATA) and where.is_complete()
    # a complete entry the loader rejects (same size, wrong content) is rebuilt as well
    arr = np.load(data)
    arr[0] = 1.0
    np.save(data, arr)

    def strict(folder: Path) -> np.ndarray:
        got = _load(folder)
        if got[0] != 0.0:
            raise ValueError("bad")
        return got

    value, hit = get_or_build(where, _counting_build(counter), _save, strict)
    assert not hit and _builds(counter) == 3 and np.array_equal(_load(where.folder), DATA)


def test_a_failed_build_keeps_the_previous_state(tmp_path):
    where = entry("demo", "k1", tmp_path / "cache")

    def broken(value, folder: Path) -> None:
        np.save(folder / "data.npy", value)
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError), where.lock(), where.building() as tmp:
        broken(DATA, tmp)
    assert not where.folder.exists() and sorted(p.name for p in where.folder.parent.iterdir()) == ["k1.lock"]


# ------------------------------------------------------------------------------------------- read-only


def _unwritable_roots(tmp_path: Path) -> list[Path]:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    roots = [blocker / "cache"]  # no folder can be made there, even by root
    if os.geteuid() != 0:  # permissions do not stop root
        ro = tmp_path / "read-only"
        ro.mkdir()
        ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
        roots.append(ro)
    return roots


def test_read_only_root_computes_and_writes_nothing(tmp_path):
    counter = tmp_path / "builds"
    roots = _unwritable_roots(tmp_path)
    for root in roots:
        value, hit = get_or_build(entry("demo", "k1", root), _counting_build(counter), _save, _load)
        assert not hit and np.array_equal(value, DATA)
    assert _builds(counter) == len(roots)


def test_read_only_root_still_serves_complete_entries(tmp_path):
    counter = tmp_path / "builds"
    root = tmp_path / "shared"
    get_or_build(entry("demo", "k1", root), _counting_build(counter), _save, _load)
    for p in [root, *root.rglob("*")]:  # a cache prepared once, then made read-only
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        value, hit = get_or_build(entry("demo", "k1", root), _counting_build(counter), _save, _load)
        assert hit and _builds(counter) == 1 and np.array_equal(value, DATA)
    finally:
        for p in [root, *root.rglob("*")]:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)


# ------------------------------------------------------------------------------------ several processes


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_processes_started_at_once_build_once(tmp_path):
    """4 processes want the same entry in an empty cache: one builds, three wait and load it."""
    ctx = multiprocessing.get_context("fork")
    n = 4
    root, counter = tmp_path / "cache", tmp_path / "builds"
    barrier, results = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(str(root), str(counter), barrier, results)) for _ in range(n)]
    for p in procs:
        p.start()
    got = [results.get(timeout=60) for _ in range(n)]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    assert _builds(counter) == 1, counter.read_text()
    assert len({digest for _, digest, _ in got}) == 1  # every process got the same data
    assert got[0][1] == hashlib.sha256(DATA.tobytes()).hexdigest()
    assert sorted(hit for _, _, hit in got) == [False, True, True, True]
    where = Entry(root / "demo" / ("k" * 32))
    assert where.is_complete() and np.array_equal(_load(where.folder), DATA)
    assert json.loads((where.folder / MANIFEST).read_text())["key"] == "k" * 32
    assert sorted(p.name for p in where.folder.parent.iterdir()) == ["k" * 32, "k" * 32 + ".lock"]


# ------------------------------------------------------------------------------ the caches that use it


def test_matrix_and_meeting_points_are_entries(tmp_path):
    from starsplus.inputs.synthetic import manhattan_grid
    from starsplus.oracle.matrix import build_oracle, network_key
    from starsplus.oracle.walking import _key, meeting_points

    net = manhattan_grid(4, 5)
    root = tmp_path / "cache"
    first, again = build_oracle(net, cache=root), build_oracle(net, cache=root)
    assert not first.cache_hit and again.cache_hit and first.key == network_key(net)
    # the key is recorded in run.json (network.oracle_key): it is the one the caches always used
    old = hashlib.sha256(b"matrix-v2" + b"".join(np.ascontiguousarray(a).tobytes()
                                                 for a in (net.indptr, net.indices, net.travel_time_s)))
    assert first.key == old.hexdigest()[:32]
    assert np.array_equal(first.time_to, again.time_to) and np.array_equal(first.next_hop_to, again.next_hop_to)
    assert Entry(root / "oracle" / first.key).is_complete()
    mp1, mp2 = meeting_points(net, 150.0, cache=root), meeting_points(net, 150.0, cache=root)
    assert not mp1.cache_hit and mp2.cache_hit
    for a, b in ((mp1.indptr, mp2.indptr), (mp1.nodes, mp2.nodes), (mp1.dist_m, mp2.dist_m)):
        assert np.array_equal(a, b) and a.dtype == b.dtype
    assert Entry(root / "meeting_points" / _key(net, 150.0)).is_complete()
    # an unwritable root: the same values, computed, nothing stored
    for bad in _unwritable_roots(tmp_path):
        orc, mp = build_oracle(net, cache=bad), meeting_points(net, 150.0, cache=bad)
        assert not orc.cache_hit and not mp.cache_hit
        assert np.array_equal(orc.time_to, first.time_to) and np.array_equal(mp.nodes, mp1.nodes)


def test_a_changed_end_of_file_is_caught_by_the_checksum_and_said_once(tmp_path):
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    get_or_build(where, _counting_build(counter), _save, _load)
    data = where.folder / "data.npy"
    raw = bytearray(data.read_bytes())
    raw[-1] ^= 0xFF  # same size, last value damaged: the loader would not notice
    data.write_bytes(bytes(raw))
    assert where.is_complete() and "checksum" in (where.damage() or "")
    with pytest.warns(CacheRebuilt, match=r"data.npy differs from what was written \(checksum\); building it again"):
        value, hit = get_or_build(where, _counting_build(counter), _save, _load)
    assert not hit and _builds(counter) == 2 and np.array_equal(value, DATA) and where.damage() is None


def test_an_older_format_is_rebuilt_and_said(tmp_path):
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    get_or_build(where, _counting_build(counter), _save, _load)
    man = json.loads((where.folder / "manifest.json").read_text())
    man["format"] = "starsplus-diskcache-v0"
    (where.folder / "manifest.json").write_text(json.dumps(man))
    with pytest.warns(CacheRebuilt, match="older version"):
        _, hit = get_or_build(where, _counting_build(counter), _save, _load)
    assert not hit and _builds(counter) == 2 and where.damage() is None


def test_an_entry_without_checksums_is_still_served(tmp_path):
    """Entries written before the checksums existed stay valid (sizes are still checked)."""
    counter = tmp_path / "builds"
    where = entry("demo", "k1", tmp_path / "cache")
    get_or_build(where, _counting_build(counter), _save, _load)
    man = json.loads((where.folder / "manifest.json").read_text())
    del man["checksums"]
    (where.folder / "manifest.json").write_text(json.dumps(man))
    _, hit = get_or_build(where, _counting_build(counter), _save, _load)
    assert hit and _builds(counter) == 1

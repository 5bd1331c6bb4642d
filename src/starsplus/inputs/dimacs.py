"""9th DIMACS challenge loader: ``.gr`` (``p sp N M`` then ``a u v w``) and ``.co`` files.

Coordinates (``v id lon lat``) are in millionths of a degree; files may be gzipped. In a
distance file (``-d.``) ``w`` is in 0.1 m. In a time file (``-t.``) the unit of ``w`` is not
stated: lengths then come from the coordinates (haversine) and the weights are taken as
*relative* times, scaled so that the whole network's mean speed (total length / total time)
equals ``speed_mph``.
"""

from __future__ import annotations

import gzip
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.errors import StarsError
from starsplus.geo import haversine_m, mph_to_mps
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.netfiles import (
    READ_ERRORS,
    PathLike,
    _check_unique,
    _existing,
    _is_gz,
    _map_edges,
)
from starsplus.types import Network


def _dimacs_read(path: Path, tag: bytes) -> tuple[list[bytes], Callable[[int], int], np.ndarray]:
    """(tokens of the ``p`` line, row -> 1-based line number, int64 (k, 3) fields of the ``tag`` lines)."""
    try:
        with (gzip.open(path, "rb") if _is_gz(path) else open(path, "rb")) as fh:
            lines = fh.read().splitlines()
    except READ_ERRORS as exc:
        raise StarsError(f"cannot read DIMACS file: {exc}", source=str(path)) from None
    header = next((ln.split() for ln in lines if ln[:2] == b"p "), [b"p"])
    body = [ln for ln in lines if ln[:2] == tag]

    def line_of(i: int) -> int:
        return [k for k, ln in enumerate(lines) if ln[:2] == tag][i] + 1

    if not body:
        return header, line_of, np.zeros((0, 3), dtype=np.int64)
    try:
        df = pd.read_csv(io.BytesIO(b"\n".join(body)), sep=r"\s+", header=None, usecols=[1, 2, 3], dtype=np.int64)
    except READ_ERRORS as exc:
        raise StarsError(f"malformed {tag.decode().strip()!r} line: {exc}", source=str(path)) from None
    return header, line_of, df.to_numpy()


def load_dimacs(gr_path: PathLike, co_path: PathLike | None = None, *, name: str | None = None,
                **kw) -> Network:
    """Load a 9th DIMACS challenge graph (``.gr``) with its coordinates (``.co``).

    Parameters
    ----------
    gr_path : path-like
        ``USA-road-d.*.gr[.gz]`` (weights in 0.1 m) or ``USA-road-t.*.gr[.gz]`` (time weights).
    co_path : path-like, optional
        Coordinates; by default ``gr_path`` with ``-t.`` -> ``-d.`` and ``.gr`` -> ``.co``.
    name : str, optional
        Network name; defaults to the file name without ``.gr[.gz]``.

    Returns
    -------
    Network
        With a ``-d.`` file ``length_m = w / 10``. With a ``-t.`` file ``length_m`` is the
        haversine distance and, for ``weights="network"``, ``travel_time_s = w * scale`` where
        ``scale`` (s per unit, ``info["dimacs_time_scale"]``) makes total length / total time
        equal ``speed_mph``: the unit is not stated, so the weights only set relative speeds.
    """
    gr = _existing(gr_path)
    if co_path is None:
        stem = gr.name.replace("-t.", "-d.")
        co_path = gr.with_name(stem.replace(".gr.gz", ".co.gz") if stem.endswith(".gr.gz")
                               else stem.removesuffix(".gr") + ".co")
    co = _existing(co_path)
    header, line_of, arcs = _dimacs_read(gr, b"a ")
    if len(header) < 4 or header[1] != b"sp" or not (header[2].isdigit() and header[3].isdigit()):
        raise StarsError(f"expected a header line 'p sp N M', got {b' '.join(header).decode(errors='replace')!r}",
                         source=str(gr))
    n_hdr, m_hdr = int(header[2]), int(header[3])
    if arcs.shape[0] != m_hdr:
        raise StarsError(f"header says {m_hdr} arcs but the file has {arcs.shape[0]} 'a' lines", source=str(gr))
    co_header, co_line_of, verts = _dimacs_read(co, b"v ")
    if co_header[-1] != str(n_hdr).encode() or verts.shape[0] != n_hdr:
        raise StarsError(f"expected a header 'p aux sp co {n_hdr}' and {n_hdr} 'v' lines (as in {gr.name}), got "
                         f"{b' '.join(co_header).decode(errors='replace')!r} and {verts.shape[0]} 'v' lines",
                         source=str(co))
    node_ids, lon, lat = verts[:, 0], verts[:, 1] / 1e6, verts[:, 2] / 1e6
    _check_unique(node_ids, co, co_line_of)
    src = _map_edges(node_ids, arcs[:, 0], gr, line_of, "source")
    dst = _map_edges(node_ids, arcs[:, 1], gr, line_of, "target")
    w = arcs[:, 2].astype(np.float64)
    is_time = "-t." in gr.name
    times, scale = None, None
    if is_time:
        length = haversine_m(lat[src], lon[src], lat[dst], lon[dst])
        if kw.get("weights", "auto") != "speed":
            scale = float(length.sum() / (mph_to_mps(kw.get("speed_mph", 17.5)) * max(w.sum(), 1.0)))
            times = w * scale
    else:
        length = w / 10.0
    net = build_network(name or gr.name.split(".gr")[0], node_ids, lat, lon, src, dst, length, times,
                        source_files=(str(gr), str(co)), **kw)
    net.info.update(dimacs_weight="time" if is_time else "distance_0.1m", dimacs_time_scale=scale)
    return net

"""NYC taxi zones as cover-cache partitions (the paper's choice), read without GIS libraries.

The TLC zones come as an ESRI shapefile (``taxi_zones.zip``: ``.shp`` polygons, ``.dbf``
attributes) in NAD83 / New York Long Island, US survey feet (EPSG:2263): a Lambert conformal conic
projection, inverted here with Snyder's formulas (GRS80 ellipsoid). A node takes the zone that
contains it; nodes outside every zone (New Jersey, Long Island in the DIMACS box) are split by
k-means into regions of about the median zone size.
"""

from __future__ import annotations

import io
import math
import struct
import zipfile
from pathlib import Path

import numpy as np

from starsplus.errors import StarsError

# EPSG:2263 (NAD83 / New York Long Island, ftUS)
_A, _F = 6378137.0, 1 / 298.257222101
_LAT1, _LAT2, _LAT0, _LON0 = 41 + 2 / 60, 40 + 40 / 60, 40 + 10 / 60, -74.0
_X0_M = 300000.0
_FT_US = 1200 / 3937  # metres per US survey foot


def _lcc_constants():
    e = math.sqrt(2 * _F - _F * _F)

    def m(phi):
        return math.cos(phi) / math.sqrt(1 - (e * math.sin(phi)) ** 2)

    def t(phi):
        s = e * math.sin(phi)
        return math.tan(math.pi / 4 - phi / 2) / ((1 - s) / (1 + s)) ** (e / 2)

    p1, p2, p0 = (math.radians(x) for x in (_LAT1, _LAT2, _LAT0))
    n = (math.log(m(p1)) - math.log(m(p2))) / (math.log(t(p1)) - math.log(t(p2)))
    big_f = m(p1) / (n * t(p1) ** n)
    rho0 = _A * big_f * t(p0) ** n
    return e, n, big_f, rho0


def state_plane_to_lonlat(x_ft: np.ndarray, y_ft: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """EPSG:2263 coordinates (US survey feet) to WGS84-compatible lon/lat degrees (NAD83)."""
    e, n, big_f, rho0 = _lcc_constants()
    x = np.asarray(x_ft, np.float64) * _FT_US - _X0_M
    y = np.asarray(y_ft, np.float64) * _FT_US
    rho = np.sign(n) * np.hypot(x, rho0 - y)
    theta = np.arctan2(x, rho0 - y)
    t = (rho / (_A * big_f)) ** (1 / n)
    lon = np.degrees(theta / n) + _LON0
    phi = np.pi / 2 - 2 * np.arctan(t)
    for _ in range(8):  # converges to 1e-12 rad in about five rounds
        s = e * np.sin(phi)
        phi = np.pi / 2 - 2 * np.arctan(t * ((1 - s) / (1 + s)) ** (e / 2))
    return lon, np.degrees(phi)


def _dbf_records(data: bytes) -> list[dict]:
    n_rec, header_len, rec_len = struct.unpack("<IHH", data[4:12])
    fields, pos = [], 32
    while data[pos] != 0x0D:
        name = data[pos:pos + 11].split(b"\0")[0].decode("ascii")
        fields.append((name, data[pos + 16]))
        pos += 32
    out = []
    for r in range(n_rec):
        rec = data[header_len + r * rec_len: header_len + (r + 1) * rec_len]
        row, off = {}, 1  # byte 0: deletion flag
        for name, size in fields:
            row[name] = rec[off:off + size].decode("latin-1").strip()
            off += size
        out.append(row)
    return out


def _shp_polygons(data: bytes) -> list[list[np.ndarray]]:
    polys, pos = [], 100
    while pos + 8 <= len(data):
        _, words = struct.unpack(">ii", data[pos:pos + 8])
        content = data[pos + 8: pos + 8 + 2 * words]
        pos += 8 + 2 * words
        (shape_type,) = struct.unpack("<i", content[:4])
        if shape_type == 0:
            polys.append([])
            continue
        if shape_type not in (5, 15, 25):
            raise ValueError(f"shape type {shape_type} is not a polygon")
        n_parts, n_points = struct.unpack("<ii", content[36:44])
        parts = list(struct.unpack(f"<{n_parts}i", content[44:44 + 4 * n_parts])) + [n_points]
        pts = np.frombuffer(content, dtype="<f8", count=2 * n_points, offset=44 + 4 * n_parts).reshape(-1, 2)
        polys.append([pts[parts[i]:parts[i + 1]] for i in range(n_parts)])
    return polys


def read_taxi_zones(path: str | Path) -> list[dict]:
    """The zones of ``taxi_zones.zip``: ``LocationID``, ``zone``, ``borough`` and ``rings`` in lon/lat."""
    p = Path(path)
    try:
        with zipfile.ZipFile(p) as z:
            names = z.namelist()
            shp = next(n for n in names if n.lower().endswith(".shp"))
            dbf = next(n for n in names if n.lower().endswith(".dbf"))
            polys, recs = _shp_polygons(z.read(shp)), _dbf_records(z.read(dbf))
    except (OSError, zipfile.BadZipFile, StopIteration, ValueError, struct.error, io.UnsupportedOperation) as e:
        raise StarsError(f"not a readable zipped shapefile of polygons ({e!r})", source=str(p)) from None
    if len(polys) != len(recs):
        raise StarsError(f"{len(polys)} shapes but {len(recs)} attribute rows", source=str(p))
    zones = []
    for rings, rec in zip(polys, recs):
        ll = [np.column_stack(state_plane_to_lonlat(r[:, 0], r[:, 1])) for r in rings]
        zones.append({"LocationID": int(rec.get("LocationID") or 0), "zone": rec.get("zone", ""),
                      "borough": rec.get("borough", ""), "rings": ll})
    return zones


def zone_partition(lon: np.ndarray, lat: np.ndarray, zones: list[dict], x: np.ndarray, y: np.ndarray,
                   seed: int = 0) -> np.ndarray:
    """A partition label per node: its taxi zone, or a k-means region for nodes outside every zone.

    A zone's rings are treated as separate outer rings (islands); a point inside several (a hole
    drawn as a ring) takes the first zone, so every node gets exactly one label.
    """
    from matplotlib.path import Path as MplPath
    from scipy.cluster.vq import kmeans2

    labels = np.full(lon.shape[0], -1, np.int64)
    pts = np.column_stack([lon, lat])
    sizes = []
    for k, zone in enumerate(zones):
        hit = np.zeros(lon.shape[0], bool)
        for ring in zone["rings"]:
            box = ((lon >= ring[:, 0].min()) & (lon <= ring[:, 0].max()) & (lat >= ring[:, 1].min())
                   & (lat <= ring[:, 1].max()) & (labels < 0))
            idx = np.flatnonzero(box)
            if idx.size:
                hit[idx[MplPath(ring).contains_points(pts[idx])]] = True
        labels[hit & (labels < 0)] = k
        sizes.append(int(hit.sum()))
    rest = np.flatnonzero(labels < 0)
    if rest.size:
        size = max(1, int(np.median([s for s in sizes if s > 0] or [500])))
        k_rest = max(1, math.ceil(rest.size / size))
        if k_rest == 1:
            sub = np.zeros(rest.size, np.int64)
        else:
            _, sub = kmeans2(np.column_stack([x[rest], y[rest]]).astype(np.float64), k_rest, minit="++",
                             seed=np.random.default_rng(seed), iter=20)
        labels[rest] = len(zones) + sub
    _, labels = np.unique(labels, return_inverse=True)  # drop empty zones
    return labels.astype(np.int32)

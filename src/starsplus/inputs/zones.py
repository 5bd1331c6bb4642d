"""NYC taxi zones as cover-cache partitions (the paper's choice).

The TLC zones come as a zipped ESRI shapefile (``taxi_zones.zip``: ``.shp`` polygons, ``.shx``
index, ``.dbf`` attributes, ``.prj`` coordinate system), read with pyshp; the ``.prj`` names the
projection (NAD83 / New York Long Island, US survey feet: EPSG:2263), which pyproj inverts.
Records whose DBF deletion flag is set are skipped. A node takes the zone that contains it
(:func:`starsplus.inputs.polygons.first_region`: holes honoured, the first zone where two
overlap); nodes outside every zone (New Jersey, Long Island in the DIMACS box) are split by
k-means into regions of about the median zone size.

Coordinates are converted to longitude / latitude on the ``.prj``'s own datum (NAD83 for the
TLC file), by the inverse projection alone. NAD83 and WGS84 (the networks' lon/lat) differ by
about a metre in New York, the accuracy EPSG gives its null "NAD83 to WGS 84 (1)" step; a datum
shift is not applied because pyproj picks it from the PROJ grids installed on the machine (a
HARN grid when present), and the partition, hence the cover cache, must be the same everywhere.
"""

from __future__ import annotations

import io
import math
import struct
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from starsplus.errors import StarsError
from starsplus.inputs.polygons import first_region


def _member(z: zipfile.ZipFile, ext: str, path: Path) -> str:
    """The name in the zip of its single ``ext`` file; StarsError when there is none or several."""
    # macOS zips carry resource forks (__MACOSX/._name.shp) that are not shapefiles
    names = [n for n in z.namelist() if n.lower().endswith(ext) and not n.startswith("__MACOSX/")
             and not Path(n).name.startswith("._")]
    if not names:
        hint = " (it gives the shapefile's coordinate system)" if ext == ".prj" else ""
        raise StarsError(f"the zip holds no {ext} file{hint}", source=str(path))
    if len(names) > 1:
        raise StarsError(f"the zip holds {len(names)} {ext} files ({', '.join(names)}); expected one", source=str(path))
    return names[0]


def lonlat_transformer(prj_wkt: str, source: str) -> Any:
    """A pyproj transformer from the ``.prj``'s coordinate system to lon/lat degrees on its datum.

    Parameters
    ----------
    prj_wkt : str
        The ``.prj`` file's text (ESRI or OGC WKT).
    source : str
        The file named in the error when pyproj cannot read it.

    Returns
    -------
    pyproj.Transformer
        ``transform(x, y) -> (lon, lat)`` (``always_xy``), degrees.
    """
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_wkt(prj_wkt)
    except CRSError as e:
        raise StarsError(f"the .prj is not a coordinate system pyproj reads ({e})", source=source) from None
    geo = crs.geodetic_crs
    if geo is None:
        raise StarsError(f"the .prj's coordinate system ({crs.name}) has no geodetic datum", source=source)
    return Transformer.from_crs(crs, geo, always_xy=True)


def read_taxi_zones(path: str | Path) -> list[dict]:
    """The zones of a zipped polygon shapefile such as the TLC's ``taxi_zones.zip``.

    Parameters
    ----------
    path : str or Path
        The zip, holding one ``.shp``, its ``.shx``, ``.dbf`` and ``.prj``.

    Returns
    -------
    list of dict
        One per record not marked deleted, in file order: ``LocationID`` (int, 0 when blank),
        ``zone``, ``borough`` (str) and ``polygons``: the record's rings grouped into polygons
        (outer ring, then its holes, as pyshp's ``__geo_interface__`` groups them by
        orientation), each ring a ``(k, 2)`` array of lon/lat degrees.

    Raises
    ------
    StarsError
        Naming the zip: not a readable zip or shapefile, no ``.prj`` (or one pyproj cannot
        read), or a shape that is not a polygon.
    """
    import shapefile

    p = Path(path)
    try:
        with zipfile.ZipFile(p) as z:
            shp, shx, dbf, prj = (_member(z, ext, p) for ext in (".shp", ".shx", ".dbf", ".prj"))
            blobs = {k: io.BytesIO(z.read(n)) for k, n in (("shp", shp), ("shx", shx), ("dbf", dbf))}
            prj_text = z.read(prj).decode("latin-1")
    except (OSError, zipfile.BadZipFile) as e:
        raise StarsError(f"not a readable zip ({e!r})", source=str(p)) from None
    to_lonlat = lonlat_transformer(prj_text, f"{p}: {prj}")
    zones = []
    try:
        reader = shapefile.Reader(**blobs)
        if reader.shapeType not in (shapefile.POLYGON, shapefile.POLYGONZ, shapefile.POLYGONM):
            raise StarsError(f"shape type {reader.shapeTypeName} is not a polygon", source=str(p))
        for i in range(len(reader)):
            rec = reader.record(i)  # None where the DBF deletion flag is set ("*")
            if rec is None:
                continue
            rec = rec.as_dict()
            shape = reader.shape(i)
            polygons = []
            if shape.shapeType != shapefile.NULL:
                geo = shape.__geo_interface__
                coords = [geo["coordinates"]] if geo["type"] == "Polygon" else geo["coordinates"]
                for poly in coords:
                    rings = []
                    for ring in poly:
                        xy = np.asarray(ring, dtype=np.float64)[:, :2]
                        rings.append(np.column_stack(to_lonlat.transform(xy[:, 0], xy[:, 1])))
                    polygons.append(rings)
            zones.append({"LocationID": int(rec.get("LocationID") or 0), "zone": str(rec.get("zone", "")),
                          "borough": str(rec.get("borough", "")), "polygons": polygons})
    except (shapefile.ShapefileException, struct.error, ValueError, IndexError, KeyError) as e:
        # a truncated or damaged member: pyshp's own error, or struct's for a record cut short
        raise StarsError(f"not a readable shapefile ({type(e).__name__}: {e})", source=str(p)) from None
    return zones


def zone_partition(lon: np.ndarray, lat: np.ndarray, zones: list[dict], x: np.ndarray, y: np.ndarray,
                   seed: int = 0) -> np.ndarray:
    """A partition label per node: its taxi zone, or a k-means region for nodes outside every zone.

    Parameters
    ----------
    lon, lat : np.ndarray, shape (n,)
        Node coordinates, degrees.
    zones : list of dict
        As :func:`read_taxi_zones` gives them; a node in two zones takes the first.
    x, y : np.ndarray, shape (n,)
        Projected node coordinates, metres (``Network.projected``), for the k-means.
    seed : int
        Seed of the k-means.

    Returns
    -------
    np.ndarray of int32, shape (n,)
        Labels ``0 .. k-1``: zones that hold a node, in zone order, then the k-means regions.
    """
    from scipy.cluster.vq import kmeans2

    labels = first_region(lon, lat, [z["polygons"] for z in zones])
    sizes = np.bincount(labels[labels >= 0], minlength=len(zones))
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

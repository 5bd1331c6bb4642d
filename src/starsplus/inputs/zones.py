"""NYC taxi zones as cover-cache partitions (the paper's choice), and the polygon shapefile reader.

The TLC zones come as a zipped ESRI shapefile (``taxi_zones.zip``: ``.shp`` polygons, ``.shx``
index, ``.dbf`` attributes, ``.prj`` coordinate system), read with pyshp; the ``.prj`` names the
projection (NAD83 / New York Long Island, US survey feet: EPSG:2263), which pyproj inverts.
Records whose DBF deletion flag is set are skipped. A node takes the zone that contains it
(:func:`starsplus.inputs.polygons.first_region`: holes honoured, the first zone where two
overlap); nodes outside every zone (New Jersey, Long Island in the DIMACS box) are split by
k-means into regions of about the median zone size.

:func:`read_shapefile` is the one shapefile reader (the taxi zones here, and the named regions
of :mod:`starsplus.inputs.clip`): a ``.zip`` holding one shapefile, or a ``.shp`` beside its
``.dbf`` (and ``.shx``, ``.prj``, ``.cpg``: optional). The ``.cpg`` names the ``.dbf``'s text
encoding (UTF-8 when there is none).

Coordinates are converted to longitude / latitude on the ``.prj``'s own datum (NAD83 for the
TLC file), by the inverse projection alone. NAD83 and WGS84 (the networks' lon/lat) differ by
about a metre in New York, the accuracy EPSG gives its null "NAD83 to WGS 84 (1)" step; a datum
shift is not applied because pyproj picks it from the PROJ grids installed on the machine (a
HARN grid when present), and the partition, hence the cover cache, must be the same everywhere.
"""

from __future__ import annotations

import codecs
import io
import math
import struct
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from starsplus.errors import StarsError
from starsplus.inputs.polygons import check_lonlat, first_region

#: ``(attributes, polygons)`` of one shapefile record: its ``.dbf`` fields by name, and its polygons,
#: each a list of rings (outer first, then its holes), each ring a ``(k, 2)`` array of lon/lat degrees
Feature = tuple[dict[str, Any], list[list[np.ndarray]]]

#: what a polygon file without a .prj or crs must be fixed with, when its coordinates are projected
PRJ_FIX = "put the shapefile's .prj (its coordinate system) beside the .shp, or in the zip"


def _member(z: zipfile.ZipFile, ext: str, path: Path, required: bool = True) -> str | None:
    """The name in the zip of its single ``ext`` file (None when there is none and it is not
    ``required``); StarsError when a required one is missing or there are several."""
    # macOS zips carry resource forks (__MACOSX/._name.shp) that are not shapefiles
    names = [n for n in z.namelist() if n.lower().endswith(ext) and not n.startswith("__MACOSX/")
             and not Path(n).name.startswith("._")]
    if not names:
        if not required:
            return None
        hint = " (it gives the shapefile's coordinate system)" if ext == ".prj" else ""
        raise StarsError(f"the zip holds no {ext} file{hint}", source=str(path))
    if len(names) > 1:
        raise StarsError(f"the zip holds {len(names)} {ext} files ({', '.join(names)}); expected one", source=str(path))
    return names[0]


def lonlat_transformer(crs_text: str, source: str, what: str = "the .prj") -> Any:
    """A pyproj transformer from a coordinate system to lon/lat degrees on its own datum.

    Parameters
    ----------
    crs_text : str
        The coordinate system: a ``.prj`` file's text (ESRI or OGC WKT), or anything pyproj's
        ``CRS.from_user_input`` reads (``"EPSG:32613"``, ``"urn:ogc:def:crs:EPSG::2263"``).
    source : str
        The file named in the error when pyproj cannot read it.
    what : str
        What ``crs_text`` is, for the error (``"the .prj"``, ``"the crs member"``).

    Returns
    -------
    pyproj.Transformer
        ``transform(x, y) -> (lon, lat)`` (``always_xy``), degrees.
    """
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(crs_text)
    except CRSError as e:
        raise StarsError(f"{what} is not a coordinate system pyproj reads ({e})", source=source) from None
    geo = crs.geodetic_crs
    if geo is None:
        raise StarsError(f"{what}'s coordinate system ({crs.name}) has no geodetic datum", source=source)
    return Transformer.from_crs(crs, geo, always_xy=True)


def to_lonlat(polygons: list[list[np.ndarray]], transformer: Any, source: str) -> list[list[np.ndarray]]:
    """The polygons' rings through ``transformer`` (:func:`lonlat_transformer`), as lon/lat degrees.

    Raises
    ------
    StarsError
        Naming ``source`` when a point does not transform (outside the projection's domain).
    """
    out = [[np.column_stack(transformer.transform(r[:, 0], r[:, 1])) for r in poly] for poly in polygons]
    bad = [r for poly in out for r in poly if not np.isfinite(r).all()]
    if bad:
        raise StarsError("some coordinates do not convert to lon/lat with the file's coordinate system "
                         f"({transformer.source_crs.name}): is it the right one?", source=source)
    return out


def _shapefile_parts(p: Path, exts: tuple[str, ...]) -> dict[str, tuple[str, bytes] | None]:
    """Each of the shapefile's ``exts`` parts, as (its name for errors, its bytes), None where an
    optional one is absent: from a ``.zip`` holding one shapefile (the name: ``zip: member``), or
    from a ``.shp``'s siblings (the same stem, the extension in any case; the name: its path)."""
    required = (".shp", ".dbf")
    if not p.is_file():
        raise StarsError("polygon file does not exist", source=str(p))
    if p.suffix.lower() == ".zip":
        try:
            with zipfile.ZipFile(p) as z:
                names = {ext: _member(z, ext, p, required=ext in required) for ext in exts}
                return {ext: None if n is None else (f"{p}: {n}", z.read(n)) for ext, n in names.items()}
        except (OSError, zipfile.BadZipFile) as e:
            raise StarsError(f"not a readable zip ({e!r})", source=str(p)) from None
    siblings = {q.suffix.lower(): q for q in p.parent.iterdir() if q.stem == p.stem and q.is_file()}
    parts: dict[str, tuple[str, bytes] | None] = {}
    for ext in exts:
        q = siblings.get(ext)
        if q is None and ext in required:
            raise StarsError(f"no {p.stem}{ext} beside the .shp (a shapefile needs its {ext})", source=str(p))
        try:
            parts[ext] = None if q is None else (str(q), q.read_bytes())
        except OSError as e:
            raise StarsError(f"cannot read {q} ({e})", source=str(p)) from None
    return parts


def _encoding(cpg: bytes | None, source: str) -> str:
    """The ``.dbf``'s text encoding: the ``.cpg``'s (``UTF-8``, ``1252``, ``ISO-8859-1``...), else UTF-8."""
    if cpg is None:
        return "utf-8"
    name = cpg.decode("ascii", "replace").strip()
    for cand in (name, f"cp{name}"):
        try:
            return codecs.lookup(cand).name
        except LookupError:
            continue
    raise StarsError(f"the .cpg names an encoding Python does not know ({name!r})", source=source)


def read_shapefile(path: str | Path, *, require_prj: bool = True) -> list[Feature]:
    """The records of a polygon shapefile, with their polygons in lon/lat.

    Parameters
    ----------
    path : str or Path
        A ``.zip`` holding one shapefile, or a ``.shp`` beside its ``.dbf`` (and, optionally, its
        ``.shx``, ``.prj`` and ``.cpg``).
    require_prj : bool
        Whether a missing ``.prj`` is an error. Without one the coordinates are taken as lon/lat
        degrees, and an error when they cannot be (projected ones: metres or feet).

    Returns
    -------
    list of (dict, list)
        One per record not marked deleted, in file order: its attributes (the ``.dbf`` fields by
        name) and its polygons (pyshp's ``__geo_interface__`` groups the rings by orientation: each
        polygon its outer ring, then its holes), each ring a ``(k, 2)`` array of lon/lat degrees;
        no polygon for a null shape.

    Raises
    ------
    StarsError
        Naming the file: not a readable zip or shapefile, a required part missing, a ``.prj``
        pyproj cannot read, projected coordinates without a ``.prj``, or not polygons.
    """
    import shapefile

    p = Path(path)
    source = str(p)
    parts = _shapefile_parts(p, (".shp", ".shx", ".dbf", ".prj", ".cpg"))
    prj, cpg = parts[".prj"], parts[".cpg"]
    if prj is None and require_prj:
        raise StarsError("the zip holds no .prj file (it gives the shapefile's coordinate system)"
                         if p.suffix.lower() == ".zip" else f"no {p.stem}.prj beside the .shp (it gives the "
                         "shapefile's coordinate system)", source=source)
    out: list[Feature] = []
    try:
        blobs = {ext.lstrip("."): io.BytesIO(part[1]) for ext, part in parts.items()
                 if ext in (".shp", ".shx", ".dbf") and part is not None}
        reader = shapefile.Reader(**blobs, encoding=_encoding(None if cpg is None else cpg[1], source))
        if reader.shapeType not in (shapefile.POLYGON, shapefile.POLYGONZ, shapefile.POLYGONM):
            raise StarsError(f"shape type {reader.shapeTypeName} is not a polygon", source=source)
        for i in range(len(reader)):
            rec = reader.record(i)  # None where the DBF deletion flag is set ("*")
            if rec is None:
                continue
            shape = reader.shape(i)
            polygons = []
            if shape.shapeType != shapefile.NULL:
                geo = shape.__geo_interface__
                coords = [geo["coordinates"]] if geo["type"] == "Polygon" else geo["coordinates"]
                polygons = [[np.asarray(ring, dtype=np.float64)[:, :2] for ring in poly] for poly in coords]
            out.append((rec.as_dict(), polygons))
    except UnicodeDecodeError as e:
        raise StarsError(f"the .dbf's text is not {e.encoding}: add a .cpg naming its encoding (e.g. 1252)",
                         source=source) from None
    except (shapefile.ShapefileException, struct.error, ValueError, IndexError, KeyError) as e:
        # a truncated or damaged member: pyshp's own error, or struct's for a record cut short
        raise StarsError(f"not a readable shapefile ({type(e).__name__}: {e})", source=source) from None
    if prj is None:
        check_lonlat([polys for _, polys in out], source, PRJ_FIX)
        return out
    transformer = lonlat_transformer(prj[1].decode("latin-1"), prj[0])
    return [(attrs, to_lonlat(polys, transformer, source)) for attrs, polys in out]


def read_taxi_zones(path: str | Path) -> list[dict]:
    """The zones of a zipped polygon shapefile such as the TLC's ``taxi_zones.zip``.

    Parameters
    ----------
    path : str or Path
        The zip, holding one ``.shp``, its ``.dbf`` and ``.prj`` (and ``.shx``); or the ``.shp``
        beside them.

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
    return [{"LocationID": int(rec.get("LocationID") or 0), "zone": str(rec.get("zone", "")),
             "borough": str(rec.get("borough", "")), "polygons": polygons}
            for rec, polygons in read_shapefile(path, require_prj=True)]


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

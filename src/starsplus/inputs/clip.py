"""Named polygons from a file (regions, clipping), and clipping a network to them.

A polygon file is one of:

* GeoJSON (``.geojson`` / ``.json``, optionally gzipped: ``.gz``) of Polygon / MultiPolygon
  features (other geometries are skipped). RFC 7946 GeoJSON is lon/lat (WGS84); a legacy
  ``crs`` member naming a coordinate system (``{"type": "name", "properties": {"name":
  "EPSG:32613"}}``, or ``urn:ogc:def:crs:EPSG::32613``; or ``{"type": "EPSG", "properties":
  {"code": 32613}}``) is honoured: the coordinates are converted to lon/lat with pyproj.
* An ESRI shapefile: a ``.shp`` beside its ``.dbf`` (and ``.prj``), or a ``.zip`` holding one
  (:func:`starsplus.inputs.zones.read_shapefile`: the ``.prj``'s projection inverted).

Coordinates with no coordinate system (no ``crs``, no ``.prj``) must be lon/lat degrees; when
they look projected the error says so, and what would fix it.

Each feature is named by one of its properties (a shapefile's ``.dbf`` fields): ``name_field``,
or by default the first of :data:`NAME_FIELDS` (matched case-insensitively) that every polygon
feature has a value for. Features with the same name are one region (their polygons merged).

A node is kept when it lies inside any picked polygon, outside its holes
(:func:`starsplus.inputs.polygons.points_in_polygons`); an edge is kept when both its ends are.
The clipped graph is then restricted to its largest strongly connected component, as every
network is.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np

from starsplus.errors import StarsError
from starsplus.inputs.netbuild import build_network
from starsplus.inputs.polygons import check_lonlat, points_in_polygons
from starsplus.inputs.zones import lonlat_transformer, read_shapefile, to_lonlat
from starsplus.types import Network

#: the properties that name a feature by default, the first every polygon feature has (any case)
NAME_FIELDS = ("name", "borough", "boro_name", "zone", "region", "district", "neighborhood", "neighbourhood",
               "municipality", "city", "county", "state", "country", "id")

#: what fixes a GeoJSON whose coordinates are projected and that names no coordinate system
CRS_FIX = ('add a "crs" member naming its EPSG code (e.g. "crs": {"type": "name", "properties": '
           '{"name": "EPSG:32613"}}), or convert it to lon/lat (ogr2ogr -t_srs EPSG:4326 out.geojson in.geojson)')

SHAPEFILE_SUFFIXES = (".shp", ".zip")

#: a feature of a polygon file: its position in the file, its properties, its lon/lat polygons
Numbered = tuple[int, dict[str, Any], list[list[np.ndarray]]]


def _is_shapefile(p: Path) -> bool:
    return p.suffix.lower() in SHAPEFILE_SUFFIXES


def polygon_file_parts(path: str | Path) -> list[Path]:
    """The files reading ``path`` reads: itself, and for a ``.shp`` its sibling ``.shx``, ``.dbf``,
    ``.prj`` and ``.cpg`` that exist (e.g. for a run's list of input files)."""
    p = Path(path)
    if p.suffix.lower() != ".shp" or not p.parent.is_dir():
        return [p]
    exts = (".shx", ".dbf", ".prj", ".cpg")
    return [p] + sorted(q for q in p.parent.iterdir() if q.stem == p.stem and q.suffix.lower() in exts)


def _crs_text(crs: Any, source: str) -> str:
    """What a GeoJSON's legacy ``crs`` member names, for pyproj (e.g. ``"EPSG:32613"``)."""
    props = crs.get("properties") if isinstance(crs, dict) else None
    if isinstance(props, dict) and crs.get("type") == "name" and isinstance(props.get("name"), str):
        return str(props["name"])
    if isinstance(props, dict) and str(crs.get("type", "")).upper() == "EPSG" and "code" in props:
        return f"EPSG:{props['code']}"
    raise StarsError(f"the crs member {json.dumps(crs)[:200]} does not name a coordinate system; expected "
                     '{"type": "name", "properties": {"name": "EPSG:<code>"}}', source=source)


def _geojson_features(p: Path) -> list[Numbered]:
    """The Polygon / MultiPolygon features of a GeoJSON file: (position, properties, polygons in lon/lat)."""
    try:
        opener = gzip.open if p.suffix.lower() == ".gz" else open
        with opener(p, "rt", encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as e:
        raise StarsError(f"not a readable GeoJSON file ({e}); polygon files are GeoJSON (.geojson, .json, "
                         "optionally .gz), a shapefile (.shp) or a .zip holding one", source=str(p)) from None
    if not isinstance(data, dict):
        raise StarsError("expected a GeoJSON object (a FeatureCollection or a Feature)", source=str(p))
    out: list[Numbered] = []
    for i, f in enumerate(data.get("features", [data] if data.get("type") == "Feature" else [])):
        f = f if isinstance(f, dict) else {}
        geom = f.get("geometry") or {}
        coords = geom.get("coordinates", [])
        if geom.get("type") == "Polygon":
            coords = [coords]
        elif geom.get("type") != "MultiPolygon":
            continue
        try:  # rings of at least three [x, y] points; an empty or broken ring is an error
            polys = [[_ring(ring) for ring in poly] for poly in coords]
        except (TypeError, ValueError) as e:
            raise StarsError(f"feature {i}: bad polygon coordinates ({e})", source=str(p)) from None
        props = f.get("properties")
        out.append((i, props if isinstance(props, dict) else {}, polys))
    if data.get("crs") is None:
        check_lonlat([polys for _, _, polys in out], str(p), CRS_FIX)
        return out
    transformer = lonlat_transformer(_crs_text(data["crs"], str(p)), str(p), "the crs member")
    return [(i, props, to_lonlat(polys, transformer, str(p))) for i, props, polys in out]


def _ring(ring: Any) -> np.ndarray:
    a = np.asarray(ring, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 3 or a.shape[1] < 2:
        raise ValueError(f"a ring needs at least 3 [lon, lat] points, got shape {a.shape}")
    return a[:, :2]


def read_features(path: str | Path) -> list[Numbered]:
    """The polygon features of a polygon file, in file order.

    Parameters
    ----------
    path : str or Path
        GeoJSON (``.geojson``, ``.json``, optionally ``.gz``), a ``.shp`` (beside its ``.dbf``,
        ``.prj``) or a ``.zip`` holding one shapefile.

    Returns
    -------
    list of (int, dict, list)
        Each feature's position in the file (its record, for a shapefile), its properties (a
        shapefile's ``.dbf`` fields) and its polygons, each a list of rings (outer first, then
        its holes) as ``(k, 2)`` lon/lat arrays, degrees. Null shapes and other geometries are
        left out.

    Raises
    ------
    StarsError
        Naming the file: missing, unreadable, no polygon feature, a bad coordinate system, or
        projected coordinates with none.
    """
    p = Path(path)
    if not p.is_file():
        raise StarsError("polygon file does not exist", source=str(p))
    if _is_shapefile(p):
        features = [(i, attrs, polys) for i, (attrs, polys) in enumerate(read_shapefile(p, require_prj=False))
                    if polys]  # a null shape has no polygon
    else:
        features = _geojson_features(p)
    if not features:
        raise StarsError("no Polygon or MultiPolygon features", source=str(p))
    return features


def _value(props: dict[str, Any], field: str) -> str | None:
    """The feature's value of ``field`` (the exact key, else one that differs only in case), as
    text; None when it has none (absent, null or blank)."""
    key = field if field in props else next((k for k in props if k.lower() == field.lower()), None)
    v = props.get(key) if key is not None else None
    text = "" if v is None else str(v).strip()
    return text or None


def _fields(features: list[Numbered]) -> list[str]:
    return list(dict.fromkeys(k for _, props, _ in features for k in props))


def pick_name_field(features: list[Numbered], source: str, field: str | None = None) -> str:
    """The property that names the features: ``field`` when every feature has a value for it, else
    (``field`` None) the first of :data:`NAME_FIELDS` that every feature has a value for.

    Raises
    ------
    StarsError
        Naming ``source``, the feature without a value (for ``field``) and the fields there are.
    """
    fields = ", ".join(_fields(features)) or "none"
    if field is not None:
        for i, props, _ in features:
            if _value(props, field) is None:
                raise StarsError(f"feature {i} has no {field!r} property to name its region "
                                 f"(the features' fields: {fields})", source=source)
        return field
    for cand in NAME_FIELDS:
        if all(_value(props, cand) is not None for _, props, _ in features):
            return cand
    raise StarsError(f"no property names every feature: none of {', '.join(NAME_FIELDS[:5])}... has a value in "
                     f"all; the features' fields: {fields}. Name the one to use (name_field, --region-field)",
                     source=source)


def read_named_polygons(path: str | Path, name_field: str | None = None) -> dict[str, list[list[np.ndarray]]]:
    """The regions of a polygon file: each name's polygons, in the order names first appear.

    Parameters
    ----------
    path : str or Path
        A polygon file (:func:`read_features`: GeoJSON in any coordinate system it names, a
        ``.shp``, or a ``.zip`` holding one).
    name_field : str, optional
        The property (``.dbf`` field) that names the regions, e.g. ``"zone"``; matched
        case-insensitively. Default: the first of :data:`NAME_FIELDS` every feature has.

    Returns
    -------
    dict
        Region name -> its polygons (features of the same name merged), each a list of rings
        (outer first, then its holes) as ``(k, 2)`` lon/lat arrays, degrees.
    """
    features = read_features(path)
    field = pick_name_field(features, str(path), name_field)
    named: dict[str, list[list[np.ndarray]]] = {}
    for _, props, polys in features:
        named.setdefault(str(_value(props, field)), []).extend(polys)
    return named


def read_polygons(path: str | Path, names: list[str] | None = None,
                  name_field: str | None = None) -> list[list[np.ndarray]]:
    """The polygons of the features named in ``names`` (default: every feature's).

    Parameters
    ----------
    path : str or Path
        A polygon file, as for :func:`read_named_polygons`.
    names : list of str, optional
        The features to pick, compared case-insensitively with their ``name_field``, or (by
        default) with any of their :data:`NAME_FIELDS` properties (e.g. ``name`` or ``borough``).
    name_field : str, optional
        The property that names the features.

    Returns
    -------
    list
        The picked features' polygons, each a list of ``(k, 2)`` lon/lat rings, degrees.

    Raises
    ------
    StarsError
        Naming the file and the names no feature has.
    """
    features = read_features(path)
    if not names:
        return [poly for _, _, polys in features for poly in polys]
    wanted = {n.lower() for n in names}
    keys = (name_field,) if name_field else NAME_FIELDS
    polys: list[list[np.ndarray]] = []
    found: set[str] = set()
    for _, props, p in features:
        labels = {v.lower() for v in (_value(props, k) for k in keys) if v is not None}
        if labels & wanted:
            polys.extend(p)
            found |= labels
    if wanted - found:
        where = f"the {name_field!r} property" if name_field else "name, borough, zone... properties"
        raise StarsError(f"no feature named {sorted(wanted - found)} (names: {where}; the features' fields: "
                         f"{', '.join(_fields(features))})", source=str(path))
    return polys


def clip_network(net: Network, polygons: list[list[np.ndarray]], name: str | None = None,
                 buffer_m: float = 0.0) -> Network:
    """The sub-network inside the polygons, restricted to its largest strongly connected component.

    ``buffer_m`` also keeps the nodes within that distance of a node inside: bridges and tunnels
    whose middle nodes lie over water (outside every polygon) would otherwise cut a borough off
    (Staten Island, with the DIMACS graph); nodes beyond the water stay out when the buffer is
    narrower than it.
    """
    keep = points_in_polygons(net.lon, net.lat, polygons)
    if not keep.any():
        raise StarsError("no node of the network lies inside the clipping polygons", source=net.name)
    if buffer_m > 0:
        from scipy.spatial import cKDTree

        x, y = net.projected()
        d, _ = cKDTree(np.column_stack([x[keep], y[keep]])).query(np.column_stack([x, y]), k=1,
                                                                    distance_upper_bound=buffer_m)
        keep |= np.isfinite(d)
    src = np.repeat(np.arange(net.n_nodes), np.diff(net.indptr))
    dst = net.indices.astype(np.int64)
    e = keep[src] & keep[dst]
    new = np.cumsum(keep) - 1
    clipped = build_network(name or f"{net.name}-clipped", net.node_ids[keep], net.lat[keep], net.lon[keep],
                            new[src[e]], new[dst[e]], net.length_m[e], net.travel_time_s[e], weights="network",
                            min_edge_time_s=0.0, source_files=net.source_files)
    clipped.info.update({"clipped_from_nodes": net.n_nodes, "kept_by_polygons_and_buffer": int(keep.sum()),
                         "buffer_m": buffer_m, "parent": net.info})
    return clipped

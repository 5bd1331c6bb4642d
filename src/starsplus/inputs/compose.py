"""A composite day: a whole day of city-wide demand composed from real pieces, and labelled so.

The shared data hold one whole real day (the Manhattan Sunday 2013-09-01, Manhattan to
Manhattan only) and one real hour of five-borough records (Saturday 2015-01-10 00:00-01:00). No
real five-borough day with coordinates is among them. :func:`compose_day` builds one from both,
deterministically by seed, so that the paper's five-borough case study can be run on a day of
the paper's size and borough shares:

1. **The base day** (the Manhattan Sunday, as its loader reads it onto the network) is resampled
   without clones (:func:`starsplus.inputs.scaling.scale_demand`, ``method = "displace"``: each
   copy gets its own ends within 400 m of the original's and a time within 300 s) to the base
   region's target count, less the requests that leave it (step 3).
2. **Each other region** (borough) gets its target count of requests drawn, with replacement, from
   the real records (the hour) whose origin is in that region. A drawn record gives only its
   *taxi zones* of origin and destination and its group size: the request's origin is a node of
   the network drawn uniformly among those in the origin zone, its destination likewise, so no
   request is a copy of a record. Its time is drawn from the base day's hourly profile (an hour
   with the weight of its share of the base day's requests, then a uniform second of it).
3. **Trips out of the base region** (``outbound``): the base day has none (it is Manhattan to
   Manhattan), real Manhattan days do (to the airports, Brooklyn, Queens). Their share of the
   base region's requests is the records' own (base-region origins whose destination zone is
   elsewhere), and they are drawn as in step 2 from those records.

Counts are by region of origin, as the paper's table "Distribution of requests in boroughs of
NYC" gives them (TLC yellow and green taxis of 2015-09-07: Manhattan 246,029, Queens 27,457,
Brooklyn 22,112, Bronx 2,054, Staten Island 3). A region whose records hold no origin gets none,
and the composition says so. The result carries its provenance in ``Requests.cleaning
["composite"]``: the label, the pieces and their sha256, the seed, the targets and the counts
composed by region of origin and by part.

A node's zone is the first taxi zone that contains it (:func:`~starsplus.inputs.polygons.
first_region`), its region the zone's ``borough`` field; nodes outside every zone (the clip's
buffer, New Jersey) are never drawn.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from starsplus.config import PAPER_BOROUGH_COUNTS
from starsplus.diskcache import file_sha256
from starsplus.errors import StarsError
from starsplus.inputs.cleaning import REASONS
from starsplus.inputs.polygons import first_region
from starsplus.inputs.scaling import MAX_FACTOR, scale_demand
from starsplus.inputs.timewindow import TimeBound
from starsplus.inputs.zones import read_taxi_zones
from starsplus.types import Network, Requests

#: How every table, figure and run of a composed day names it.
LABEL = "composite day: composed from real pieces (see demand.cleaning.composite), not a real day"

#: Ids of drawn requests start here (the base day's resampled ids stay below: ``id * 16 + copy``).
DRAWN_ID_OFFSET = 1_000_000_000


_DAY_S = 86_400.0


@dataclass(frozen=True)
class NodeZones:
    """Each network node's taxi zone and region (-1 and "" outside every zone)."""

    zone: np.ndarray  #: int64 (n,), index into ``zone_region``, -1 outside every zone
    zone_region: tuple[str, ...]  #: the region (borough) of each zone

    def region_of(self, nodes: np.ndarray) -> np.ndarray:
        """The region name of each node (``""`` outside every zone), as an object array."""
        names = np.asarray([*self.zone_region, ""], dtype=object)
        z = self.zone[np.asarray(nodes, dtype=np.int64)]
        return names[np.where(z >= 0, z, len(self.zone_region))]


def node_zones(net: Network, zones_path: str | Path) -> NodeZones:
    """The taxi zone and region of every node of ``net``, from a zipped zone shapefile.

    Parameters
    ----------
    net : Network
    zones_path : str or Path
        A zipped polygon shapefile with a ``borough`` field (the TLC's ``taxi_zones.zip``).
    """
    zones = read_taxi_zones(zones_path)
    zone = first_region(net.lon, net.lat, [z["polygons"] for z in zones])
    return NodeZones(zone=zone, zone_region=tuple(z["borough"] for z in zones))


def _draw_nodes(zone_of_template: np.ndarray, zones: NodeZones, rng: np.random.Generator) -> np.ndarray:
    """For each template's zone, a node drawn uniformly among the network's nodes in that zone."""
    order = np.argsort(zones.zone, kind="stable")
    sorted_zone = zones.zone[order]
    lo = np.searchsorted(sorted_zone, zone_of_template, side="left")
    hi = np.searchsorted(sorted_zone, zone_of_template, side="right")
    if np.any(hi <= lo):  # not reached: a template's zone holds its own snapped node
        raise StarsError("a record's zone holds no node of the network", source="demand.compose")
    pick = lo + np.minimum((rng.random(zone_of_template.size) * (hi - lo)).astype(np.int64), hi - lo - 1)
    return order[pick].astype(np.int32)


def compose_day(net: Network, base: Requests, records: Requests, zones: NodeZones, *,
                counts: Mapping[str, int] | None = None, base_region: str = "Manhattan", outbound: bool = True,
                seed: int = 0, sources: Mapping[str, str | Path] | None = None) -> Requests:
    """Compose a day of city-wide demand from a base day and real records (see the module docstring).

    Parameters
    ----------
    net : Network
        The network every request is on.
    base : Requests
        The base day (requests of ``base_region`` over one day), on ``net``.
    records : Requests
        Real records on ``net`` whose zones and group sizes the other regions' requests take.
    zones : NodeZones
        Every node's zone and region (:func:`node_zones`).
    counts : mapping of str to int, optional
        Target requests by region of origin; default :data:`PAPER_BOROUGH_COUNTS`. Must name
        ``base_region``.
    base_region : str
        The region of the base day.
    outbound : bool
        Also draw trips from the base region to the others, with the records' share.
    seed : int
        Seed of every draw.
    sources : mapping, optional
        Piece name -> file, for the provenance (each file's sha256 is recorded).

    Returns
    -------
    Requests
        Sorted by (time, id), ``period_s`` one day; ``cleaning["composite"]`` holds the provenance.

    Raises
    ------
    StarsError
        For counts without the base region, a negative count, an empty base day, or a base region's
        count that is not a factor in (0, 16] of the base day.
    """
    counts = dict(PAPER_BOROUGH_COUNTS if counts is None else counts)
    if base_region not in counts:
        raise StarsError(f"the counts must include the base region {base_region!r} (got {sorted(counts)})",
                         source="demand.compose.counts")
    if any(int(v) < 0 for v in counts.values()):
        raise StarsError(f"counts must be >= 0 (got {counts})", source="demand.compose.counts")
    if len(base) == 0:
        raise StarsError("the base day has no requests", source="demand.path")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC0DE]))
    rec_o, rec_d = zones.zone[records.origin], zones.zone[records.destination]
    reg_o, reg_d = zones.region_of(records.origin), zones.region_of(records.destination)
    usable = (rec_o >= 0) & (rec_d >= 0)

    # what to draw: (part, template rows); every region in sorted order so the draws are reproducible
    plan: list[tuple[str, np.ndarray, int]] = []
    n_base = int(counts[base_region])
    out_share = 0.0
    if outbound:
        from_base = usable & (reg_o == base_region)
        leaving = from_base & (reg_d != base_region)
        out_share = float(leaving.sum() / from_base.sum()) if from_base.any() else 0.0
        n_out = round(out_share * n_base)
        plan.append((f"{base_region} outbound (drawn)", np.flatnonzero(leaving), n_out))
        n_base -= n_out
    for region in sorted(r for r in counts if r != base_region):
        plan.append((f"{region} (drawn)", np.flatnonzero(usable & (reg_o == region)), int(counts[region])))

    hours = np.bincount(np.clip((base.request_time_s // 3600).astype(np.int64), 0, 23), minlength=24)
    profile = hours / hours.sum()
    parts = []
    missing = {}
    for part, rows, k in plan:
        if rows.size == 0 or k == 0:
            if k:
                missing[part] = k
            continue
        t_rows = rows[rng.integers(0, rows.size, k)]
        origin = _draw_nodes(rec_o[t_rows], zones, rng)
        destination = _draw_nodes(rec_d[t_rows], zones, rng)
        hour = rng.choice(24, size=k, p=profile)
        t = hour * 3600.0 + rng.random(k) * 3600.0
        parts.append((part, t, origin, destination, records.passengers[t_rows].astype(np.int32)))

    factor = n_base / len(base)
    if not 0 < factor <= MAX_FACTOR:
        raise StarsError(f"{base_region}: {n_base:,} requests from a base day of {len(base):,} is a factor of "
                         f"{factor:.3g}; it must be in (0, {MAX_FACTOR}]", source="demand.compose.counts")
    scaled = scale_demand(base, factor, seed=seed, method="displace", net=net, window_s=_DAY_S) \
        if factor != 1 else base
    n_drawn = sum(p[1].size for p in parts)
    t = np.concatenate([scaled.request_time_s, *(p[1] for p in parts)])
    origin = np.concatenate([scaled.origin.astype(np.int32), *(p[2] for p in parts)])
    destination = np.concatenate([scaled.destination.astype(np.int32), *(p[3] for p in parts)])
    passengers = np.concatenate([scaled.passengers.astype(np.int32), *(p[4] for p in parts)])
    ids = np.concatenate([scaled.request_id.astype(np.int64), DRAWN_ID_OFFSET + np.arange(n_drawn, dtype=np.int64)])
    snap_o = np.concatenate([scaled.origin_snap_m if scaled.origin_snap_m is not None else np.zeros(len(scaled)),
                             np.zeros(n_drawn)])
    snap_d = np.concatenate([scaled.destination_snap_m if scaled.destination_snap_m is not None
                             else np.zeros(len(scaled)), np.zeros(n_drawn)])
    order = np.lexsort((ids, t))

    by_origin = zones.region_of(origin)
    composed_by_region = {str(r or "outside every zone"): int(c) for r, c in
                          zip(*np.unique(by_origin.astype(str), return_counts=True))}
    n = int(t.size)
    provenance = {
        "label": LABEL,
        "seed": int(seed),
        "base_region": base_region,
        "target_by_origin": {k: int(v) for k, v in sorted(counts.items())},
        "composed_by_origin": composed_by_region,
        "parts": {f"{base_region} base day (resampled, factor {factor:.4f})": len(scaled),
                  **{p[0]: int(p[1].size) for p in parts}},
        "not_composed": {k: f"{v} requests: no record starts there" for k, v in missing.items()},
        "outbound_share": round(out_share, 6),
        "base_requests": len(base),
        "records_usable": int(usable.sum()),
        "sources": {k: {"path": str(v), "sha256": file_sha256(Path(v))} for k, v in (sources or {}).items()},
    }
    cleaning = {"input_rows": n, **dict.fromkeys(REASONS, 0), "outside_time_window": 0, "kept": n,
                "composite": provenance}
    return Requests(request_id=ids[order], request_time_s=t[order], origin=origin[order],
                    destination=destination[order], passengers=passengers[order], origin_snap_m=snap_o[order],
                    destination_snap_m=snap_d[order], cleaning=cleaning,
                    source_files=tuple(str(v) for v in (sources or {}).values()), start_datetime=base.start_datetime,
                    period_s=_DAY_S)


def window(req: Requests, start: TimeBound, end: TimeBound) -> Requests:
    """The composed requests of the window ``[start, end)`` (seconds or clock times of the day), time 0
    at ``start``; the others are counted as ``outside_time_window``, the provenance kept."""
    from starsplus.inputs.cleaning import _Cleaning
    from starsplus.inputs.timewindow import _finish

    if start is None and end is None:
        return req
    midnight = pd.Timestamp(req.start_datetime).normalize() if req.start_datetime else None
    n = len(req)
    out = _finish(source="demand (composite day)", source_files=req.source_files, cleaning=_Cleaning(n),
                  ids=req.request_id, t_rel=req.request_time_s, origin=req.origin, destination=req.destination,
                  passengers=req.passengers,
                  origin_snap_m=req.origin_snap_m if req.origin_snap_m is not None else np.zeros(n),
                  destination_snap_m=req.destination_snap_m if req.destination_snap_m is not None else np.zeros(n),
                  midnight=midnight, start=start, end=end)
    out.cleaning["composite"] = req.cleaning["composite"]
    return out


def write_composed(req: Requests, net: Network, zones: NodeZones, path: str | Path) -> Path:
    """Write composed requests as our canonical request table, with their provenance beside it.

    Parameters
    ----------
    req : Requests
        As :func:`compose_day` returns them.
    net : Network
        Their network (the table names its original node ids, as ``demand.format = "table"`` reads them).
    zones : NodeZones
        For the ``origin_region`` and ``destination_region`` columns.
    path : str or Path
        A ``.csv``, ``.csv.gz`` or ``.parquet`` file; ``PATH.provenance.json`` is written beside it.

    Returns
    -------
    Path
        The provenance file.
    """
    import json

    p = Path(path)
    drawn = req.request_id >= DRAWN_ID_OFFSET
    frame = pd.DataFrame({
        "request_id": req.request_id, "request_time_s": np.round(req.request_time_s, 6),
        "origin_node": net.node_ids[req.origin], "destination_node": net.node_ids[req.destination],
        "passengers": req.passengers,
        "origin_lon": net.lon[req.origin], "origin_lat": net.lat[req.origin],
        "destination_lon": net.lon[req.destination], "destination_lat": net.lat[req.destination],
        "origin_region": zones.region_of(req.origin), "destination_region": zones.region_of(req.destination),
        "part": np.where(drawn, "drawn", "base day"),
    })
    if p.suffix == ".parquet":
        frame.to_parquet(p, index=False)
    else:
        frame.to_csv(p, index=False)
    meta = p.with_name(p.name + ".provenance.json")
    meta.write_text(json.dumps({"network": net.name, "requests": len(req), **req.cleaning.get("composite", {})},
                               indent=1, default=str) + "\n")
    return meta

"""The embedded default scenario: a synthetic Manhattan-like city and gravity-model demand.

Everything here is deterministic from a seed (``numpy.random.default_rng``) and needs no
input files, so the simulator, its tests and its benchmarks always have a city to run on.
:func:`manhattan_grid` builds a rotated grid of mostly one-way streets as a CSR
:class:`~starsplus.types.Network`; :func:`gravity_demand` draws requests from a gravity model
over zones of any network; :func:`default_scenario` combines both.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from starsplus.errors import StarsError
from starsplus.geo import EARTH_RADIUS_M, haversine_m, mph_to_mps
from starsplus.types import Network, Requests, quantize_times

#: Group-size distribution when ``passengers="file"`` (sizes 1..4; NYC-taxi-like shares).
PASSENGER_SHARES = np.array([0.72, 0.17, 0.06, 0.05])


def _unproject(x: np.ndarray, y: np.ndarray, lat0: float, lon0: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`starsplus.geo.project_local`: metres (x east, y north) to degrees."""
    k = np.pi / 180.0 * EARTH_RADIUS_M
    return lat0 + y / k, lon0 + x / (k * np.cos(np.radians(lat0)))


def manhattan_grid(
    n_avenues: int = 12,
    n_streets: int = 40,
    avenue_spacing_m: float = 250.0,
    street_spacing_m: float = 80.0,
    origin_lat: float = 40.75,
    origin_lon: float = -73.99,
    rotation_deg: float = 29.0,
    seed: int = 0,
    speed_mph: float = 17.5,
) -> Network:
    """Build a Manhattan-like grid of one-way and two-way streets.

    Node ``s * n_avenues + a`` is the intersection of avenue ``a`` (counted west to east) and
    street ``s`` (counted south to north). Streets run "east-west": even streets eastbound,
    odd westbound, every 10th street (``s % 10 == 0``) two-way. Avenues run "north-south":
    even avenues northbound, odd southbound, every 4th avenue (``a % 4 == 0``) two-way. The
    outermost avenues and streets are two-way too (a ring road), which makes the grid
    strongly connected for any size: every node reaches the ring along its street and is
    reached from it the same way. The grid's "north" points ``rotation_deg`` clockwise from
    true north, like Manhattan's.

    Parameters
    ----------
    n_avenues, n_streets : int
        Number of avenues and streets (each >= 2).
    avenue_spacing_m, street_spacing_m : float
        Distance between adjacent avenues and between adjacent streets, in metres.
    origin_lat, origin_lon : float
        WGS84 degrees of the grid centre.
    rotation_deg : float
        Clockwise rotation of the grid from true north, in degrees.
    seed : int
        Seed of the edge-length jitter (each block gets 0.2-4 % extra length, identical in
        both directions, so shortest paths are unique and length >= straight-line distance).
    speed_mph : float
        Free-flow speed in miles per hour; ``travel_time_s = length_m / speed``.

    Returns
    -------
    Network
        ``n_avenues * n_streets`` nodes, CSR sorted by source then target, name
        ``"synthetic-grid"``, the parameters in ``info``.

    Raises
    ------
    StarsError
        On invalid parameters, or if the grid is not strongly connected.
    """
    if n_avenues < 2 or n_streets < 2:
        raise StarsError(f"need at least 2 avenues and 2 streets, got {n_avenues} x {n_streets}", source="synthetic")
    if min(avenue_spacing_m, street_spacing_m, speed_mph) <= 0:
        raise StarsError("spacings and speed must be positive", source="synthetic")
    rng = np.random.default_rng(seed)
    n = n_avenues * n_streets
    a, s = np.meshgrid(np.arange(n_avenues), np.arange(n_streets))  # shape (n_streets, n_avenues)
    node = s * n_avenues + a

    # Street blocks: (a, s) -- (a+1, s); avenue blocks: (a, s) -- (a, s+1).
    st_u, st_v, st_s = node[:, :-1].ravel(), node[:, 1:].ravel(), s[:, :-1].ravel()
    av_u, av_v, av_a = node[:-1, :].ravel(), node[1:, :].ravel(), a[:-1, :].ravel()
    st_two = (st_s % 10 == 0) | (st_s == n_streets - 1)
    av_two = (av_a % 4 == 0) | (av_a == n_avenues - 1)
    st_fwd = st_two | (st_s % 2 == 0)  # eastbound: west node -> east node
    st_bwd = st_two | (st_s % 2 == 1)
    av_fwd = av_two | (av_a % 2 == 0)  # northbound: south node -> north node
    av_bwd = av_two | (av_a % 2 == 1)
    st_len = avenue_spacing_m * (1.0 + rng.uniform(0.002, 0.04, st_u.size))
    av_len = street_spacing_m * (1.0 + rng.uniform(0.002, 0.04, av_u.size))

    src = np.concatenate([st_u[st_fwd], st_v[st_bwd], av_u[av_fwd], av_v[av_bwd]])
    dst = np.concatenate([st_v[st_fwd], st_u[st_bwd], av_v[av_fwd], av_u[av_bwd]])
    length = np.concatenate([st_len[st_fwd], st_len[st_bwd], av_len[av_fwd], av_len[av_bwd]])
    order = np.lexsort((dst, src))
    src, dst, length = src[order], dst[order], length[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    indices = dst.astype(np.int32)

    adj = csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))
    n_comp, _ = connected_components(adj, directed=True, connection="strong")
    if n_comp != 1:
        raise StarsError(f"synthetic grid is not strongly connected ({n_comp} components)", source="synthetic")

    # Local metres (u east along streets, v north along avenues), centred, rotated clockwise.
    u = (a.ravel() - (n_avenues - 1) / 2) * avenue_spacing_m
    v = (s.ravel() - (n_streets - 1) / 2) * street_spacing_m
    th = np.radians(rotation_deg)
    x = u * np.cos(th) + v * np.sin(th)
    y = -u * np.sin(th) + v * np.cos(th)
    lat, lon = _unproject(x, y, origin_lat, origin_lon)
    info = {
        "generator": "manhattan_grid", "n_avenues": n_avenues, "n_streets": n_streets,
        "avenue_spacing_m": avenue_spacing_m, "street_spacing_m": street_spacing_m, "origin_lat": origin_lat,
        "origin_lon": origin_lon, "rotation_deg": rotation_deg, "seed": seed, "speed_mph": speed_mph,
    }
    return Network(
        name="synthetic-grid", node_ids=np.arange(n, dtype=np.int64), lat=lat, lon=lon, indptr=indptr,
        indices=indices, length_m=length.astype(np.float64),
        travel_time_s=quantize_times(length / mph_to_mps(speed_mph)), info=info,
    )


def gravity_zones(net: Network, n_zones: int = 24, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Partition the nodes into zones and give each zone a mass.

    Zones are k-means clusters of the projected node coordinates (Lloyd's algorithm,
    initialised at quantiles along the principal axis, so no randomness). Masses are
    log-normal (sigma 0.5) from ``seed``, boosted near two centres along the principal axis:
    "downtown" at 12 % and "midtown" at 60 % of the way from its southern end.

    Parameters
    ----------
    net : Network
        The network whose nodes are zoned.
    n_zones : int
        Number of zones, 1 <= n_zones <= n_nodes.
    seed : int
        Seed of the masses.

    Returns
    -------
    zone : int64 array (n_nodes,)
        Zone of every node, 0..k-1, every zone non-empty (k = n_zones unless k-means
        emptied a zone, which the slab initialisation makes rare).
    mass : float64 array (k,)
        Relative attraction of every zone (dimensionless, > 0).
    centroid : float64 array (k, 2)
        Zone centres in metres (x east, y north) in the projection of :meth:`Network.projected`.
    """
    if not 1 <= n_zones <= net.n_nodes:
        raise StarsError(f"n_zones must be in [1, {net.n_nodes}], got {n_zones}", source="synthetic")
    x, y = net.projected()
    pts = np.column_stack([x, y])
    centred = pts - pts.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    axis = axis if (axis[1], axis[0]) >= (0.0, 0.0) else -axis  # point "north"
    t = centred @ axis
    order = np.argsort(t, kind="stable")
    zone = np.empty(net.n_nodes, dtype=np.int64)
    zone[order] = np.arange(net.n_nodes) * n_zones // net.n_nodes  # equal slabs along the axis
    def centres(z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        cnt = np.bincount(z, minlength=k)
        return np.column_stack([np.bincount(z, w, minlength=k) for w in pts.T]) / np.maximum(cnt, 1)[:, None], cnt

    for _ in range(25):  # Lloyd iterations
        cen, cnt = centres(zone, n_zones)
        d2 = (x[:, None] - cen[None, :, 0]) ** 2 + (y[:, None] - cen[None, :, 1]) ** 2
        d2[:, cnt == 0] = np.inf
        new = np.argmin(d2, axis=1)
        if np.array_equal(new, zone):
            break
        zone = new
    zone = np.unique(zone, return_inverse=True)[1].reshape(-1)  # drop zones that emptied
    k = int(zone.max()) + 1
    cen, _ = centres(zone, k)
    tn = ((cen - pts.mean(axis=0)) @ axis - t.min()) / max(t.max() - t.min(), 1e-9)
    boost = 1.0 + 3.0 * np.exp(-0.5 * ((tn - 0.12) / 0.08) ** 2) + 4.0 * np.exp(-0.5 * ((tn - 0.60) / 0.10) ** 2)
    mass = np.random.default_rng(seed).lognormal(0.0, 0.5, k) * boost
    return zone, mass, cen


def _time_profile(n: int, duration_s: float, peak_hour_s: float | None, rng: np.random.Generator) -> np.ndarray:
    """Sorted times of ``n`` events of a non-homogeneous Poisson process on [0, duration_s).

    Given the count, the event times are i.i.d. with density proportional to the rate, drawn
    here by inverting its cumulative integral. The rate is uniform under one hour, otherwise
    1 + sum of Gaussian bumps (one at ``peak_hour_s``, default mid-window; or at 08:30 and
    18:00 for windows of 20 h or more), each ``min(1.5 h, duration / 4)`` wide.
    """
    if duration_s < 3600.0 and peak_hour_s is None:
        t = rng.uniform(0.0, duration_s, n)
    else:
        peaks = [0.5 * duration_s] if duration_s < 20 * 3600.0 else [8.5 * 3600.0, 18.0 * 3600.0]
        peaks = peaks if peak_hour_s is None else [float(peak_hour_s)]
        width = min(5400.0, duration_s / 4.0)
        grid = np.linspace(0.0, duration_s, 4097)
        rate = np.asarray(1.0 + sum(np.exp(-0.5 * ((grid - p) / width) ** 2) for p in peaks))
        cum = np.concatenate([[0.0], np.cumsum((rate[1:] + rate[:-1]) / 2.0)])
        t = np.interp(rng.uniform(0.0, cum[-1], n), cum, grid)
    return np.sort(np.minimum(t, np.nextafter(duration_s, 0.0)))


def gravity_demand(
    net: Network,
    n_requests: int = 20000,
    duration_s: float = 4 * 3600.0,
    seed: int = 0,
    n_zones: int = 24,
    beta_per_km: float = 0.35,
    min_trip_m: float = 400.0,
    peak_hour_s: float | None = None,
    passengers: str = "one",
) -> Requests:
    """Draw ride requests from a gravity model over the zones of :func:`gravity_zones`.

    The probability of a trip from zone i to zone j is proportional to
    ``mass_i * mass_j * exp(-beta_per_km * d_ij)``, with ``d_ij`` the distance between zone
    centres in km (for i == j, half the distance to the nearest other centre). Origin and
    destination are uniform random nodes of their zones; pairs closer than ``min_trip_m``
    (great circle) are redrawn. Times come from :func:`_time_profile`.

    Parameters
    ----------
    net : Network
        The road network (requests are at its nodes).
    n_requests : int
        Number of requests (>= 0).
    duration_s : float
        Length of the scenario in seconds; every time lies in [0, duration_s).
    seed : int
        Seed of the zone masses (as :func:`gravity_zones`), the trips and the times.
    n_zones : int
        Number of zones (see :func:`gravity_zones`).
    beta_per_km : float
        Distance decay of the gravity model, per km (>= 0).
    min_trip_m : float
        Minimum great-circle distance between origin and destination, in metres.
    peak_hour_s : float or None
        Time of the demand peak in seconds from the start (None: see :func:`_time_profile`).
    passengers : {"one", "file"}
        ``"one"``: every group has 1 rider; ``"file"``: 1..4 riders by :data:`PASSENGER_SHARES`.

    Returns
    -------
    Requests
        Sorted by time, ``request_id`` 0..k-1, no snapping (snap distances 0 m).
    """
    if n_requests < 0 or duration_s <= 0 or beta_per_km < 0 or min_trip_m < 0:
        raise StarsError("need n_requests >= 0, duration_s > 0, beta_per_km >= 0, min_trip_m >= 0", source="synthetic")
    if passengers not in ("one", "file"):
        raise StarsError(f"passengers must be 'one' or 'file', got {passengers!r}", source="synthetic")
    trip_ss, time_ss, pax_ss = np.random.SeedSequence(seed).spawn(3)
    zone, mass, cen = gravity_zones(net, n_zones, seed=seed)
    k = mass.size
    d_km = np.sqrt(((cen[:, None, :] - cen[None, :, :]) ** 2).sum(axis=2)) / 1000.0
    if k > 1:
        d_km[np.diag_indices(k)] = 0.5 * np.where(np.eye(k, dtype=bool), np.inf, d_km).min(axis=1)
    w = (mass[:, None] * mass[None, :] * np.exp(-beta_per_km * d_km)).ravel()
    p = w / w.sum()
    members = np.argsort(zone, kind="stable")
    counts = np.bincount(zone, minlength=k)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])

    rng = np.random.default_rng(trip_ss)
    origin, dest = np.empty(n_requests, dtype=np.int64), np.empty(n_requests, dtype=np.int64)
    todo = np.arange(n_requests)
    for _ in range(200):
        if todo.size == 0:
            break
        pair = rng.choice(k * k, size=todo.size, p=p)
        zo, zd = pair // k, pair % k
        o = members[starts[zo] + rng.integers(0, counts[zo])]
        d = members[starts[zd] + rng.integers(0, counts[zd])]
        origin[todo], dest[todo] = o, d
        ok = (o != d) & (haversine_m(net.lat[o], net.lon[o], net.lat[d], net.lon[d]) >= min_trip_m)
        todo = todo[~ok]
    if todo.size:
        raise StarsError(f"could not draw trips of at least {min_trip_m} m on this network", source="synthetic")

    times = _time_profile(n_requests, float(duration_s), peak_hour_s, np.random.default_rng(time_ss))
    pax = np.ones(n_requests, dtype=np.int32)
    if passengers == "file":
        pax = np.random.default_rng(pax_ss).choice(np.arange(1, 5), size=n_requests, p=PASSENGER_SHARES)
    return Requests(
        request_id=np.arange(n_requests, dtype=np.int64), request_time_s=times.astype(np.float64),
        origin=origin.astype(np.int32), destination=dest.astype(np.int32), passengers=pax.astype(np.int32),
        origin_snap_m=np.zeros(n_requests), destination_snap_m=np.zeros(n_requests),
        cleaning={"input_rows": n_requests, "kept": n_requests}, source_files=("synthetic",),
        period_s=float(duration_s),
    )


def default_scenario(seed: int = 0) -> tuple[Network, Requests]:
    """The default :func:`manhattan_grid` (480 nodes, 1119 edges) and 20,000 gravity-model
    requests over 4 hours (14,400 s), sized for ~300 vehicles of capacity 4.

    ``seed`` seeds both the grid jitter and the demand.
    """
    net = manhattan_grid(seed=seed)
    return net, gravity_demand(net, n_requests=20000, duration_s=4 * 3600.0, seed=seed)

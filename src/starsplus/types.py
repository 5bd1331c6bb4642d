"""Plain data types shared by every layer: the network, the requests, stop kinds, vehicle states.

These are the bottom floor: they import nothing from the rest of the package. Arrays are
NumPy, one array per field (struct of arrays), so the numba kernels can take them directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from starsplus.geo import haversine_m, project_local


class StopKind(IntEnum):
    """Kinds of stops in a vehicle's stop list and in ``stops.parquet`` (paper, Fig. 'stops')."""

    START = 0  #: where a vehicle is at the start of the simulation (log only)
    PICKUP = 1  #: Wait Stop + Pick Up of the paper: reach the pickup node, hold for the rider, board
    DROPOFF = 2  #: Drop Off
    ROAM = 3  #: rebalancing destination (the rebalancer's dummy request)
    DEACTIVATE = 4  #: go offline until the stop's earliest departure (shifts)
    WAYPOINT = 5  #: log only: where a moving vehicle turned because its plan changed
    IDLE = 6  #: input of the state machine: the vehicle has nothing to do


STOP_KIND_NAMES = {
    StopKind.START: "start",
    StopKind.PICKUP: "pickup",
    StopKind.DROPOFF: "dropoff",
    StopKind.ROAM: "rebalance",
    StopKind.DEACTIVATE: "deactivate",
    StopKind.WAYPOINT: "waypoint",
    StopKind.IDLE: "idle",
}


class VehicleState(IntEnum):
    """The paper's vehicle state machine (Fig. 'state machine')."""

    FOR_HIRE = 1  #: idle or roaming, no passenger on board
    TRANSITION_HOLD = 2  #: waiting at a pickup point for a rider, or offline (Deactivate)
    FOR_SHARE = 3  #: at least one passenger on board


class RejectReason(IntEnum):
    """Why a request was not served (``requests.parquet`` column ``reject_reason``)."""

    NONE = 0
    NO_VEHICLE_IN_RANGE = 1  #: no active vehicle could reach the pickup within max wait
    NO_FEASIBLE_INSERTION = 2  #: vehicles in range, but every insertion breaks a constraint
    EXCEEDS_CAPACITY = 3  #: the group is larger than any vehicle
    NOT_MATCHED = 4  #: batch dispatch: feasible, but lost the batch assignment


REJECT_REASON_NAMES: dict[int, str | None] = {  # keyed by the codes (a RejectReason is its int)
    RejectReason.NONE: None,
    RejectReason.NO_VEHICLE_IN_RANGE: "no_vehicle_in_range",
    RejectReason.NO_FEASIBLE_INSERTION: "no_feasible_insertion",
    RejectReason.EXCEEDS_CAPACITY: "exceeds_capacity",
    RejectReason.NOT_MATCHED: "not_matched",
}


@dataclass
class Network:
    """A directed road network in CSR form (internal node ids are 0..n-1).

    Attributes
    ----------
    node_ids : int64 array (n,)
        The node ids of the source file, indexed by internal id.
    lat, lon : float64 arrays (n,)
        Coordinates in WGS84 degrees.
    indptr : int64 array (n+1,), indices : int32 array (m,)
        Out-edges of node ``u`` are ``indices[indptr[u]:indptr[u+1]]``.
    length_m : float64 array (m,)
        Edge length in metres.
    travel_time_s : float64 array (m,)
        Edge travel time in seconds (what vehicles drive by).
    """

    name: str
    node_ids: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    length_m: np.ndarray
    travel_time_s: np.ndarray
    source_files: tuple[str, ...] = ()
    dropped_nodes: int = 0  #: nodes outside the largest strongly connected component
    info: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return int(self.lat.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of directed edges."""
        return int(self.indices.shape[0])

    @property
    def edge_sources(self) -> np.ndarray:
        """Source node of every edge (int32, aligned with ``indices``)."""
        return np.repeat(np.arange(self.n_nodes, dtype=np.int32), np.diff(self.indptr))

    @property
    def center(self) -> tuple[float, float]:
        """(lat, lon) of the bounding-box centre, the projection origin."""
        return (float((self.lat.min() + self.lat.max()) / 2), float((self.lon.min() + self.lon.max()) / 2))

    def projected(self) -> tuple[np.ndarray, np.ndarray]:
        """Node coordinates in metres in the local projection around :attr:`center`."""
        lat0, lon0 = self.center
        return project_local(self.lat, self.lon, lat0, lon0)


@dataclass
class Requests:
    """Ride requests sorted by time (struct of arrays, one row per request).

    Attributes
    ----------
    request_id : int64 (k,)
        Id from the input (or the row number when the input has none).
    request_time_s : float64 (k,)
        Seconds since the scenario start.
    origin, destination : int32 (k,)
        Internal node ids after snapping.
    passengers : int32 (k,)
        Group size (>= 1).
    cleaning : dict
        Rows dropped while cleaning, per reason, plus ``input_rows`` and ``kept``.
    period_s : float or None
        The demand's period, seconds: the time window's length when one was given, else the whole
        hours the input's own times cover from time 0 (before any jitter or scaling: the real
        Sunday is 24 h). The denominator of the paper's ``bph`` and ``occ``; None when unknown
        (then :func:`day_span_s` of the request times stands in).
    """

    request_id: np.ndarray
    request_time_s: np.ndarray
    origin: np.ndarray
    destination: np.ndarray
    passengers: np.ndarray
    origin_snap_m: np.ndarray | None = None
    destination_snap_m: np.ndarray | None = None
    cleaning: dict = field(default_factory=dict)
    source_files: tuple[str, ...] = ()
    start_datetime: str | None = None  #: wall-clock time of t = 0, when known
    period_s: float | None = None

    def __len__(self) -> int:
        return int(self.request_time_s.shape[0])


#: Resolution of edge travel times, in seconds: 2**-10 s (about 1 ms). Every edge time is a whole
#: number of quanta (at least one), so every sum of edge times along a path is exact in float64, and
#: exact in float32 too up to 2**24 quanta (16,384 s, 4.5 h). Both oracles then return the same
#: number for every pair (the matrix stores the path's sum, the cover cache adds two of them), and
#: the same vehicle wins every tie on either.
TIME_QUANTUM_S = 2.0**-10


def quantize_times(time_s: np.ndarray) -> np.ndarray:
    """Edge times (s) rounded to whole :data:`TIME_QUANTUM_S`, at least one quantum (float64).

    Idempotent; the rounding moves an edge by at most half a quantum (0.49 ms).
    """
    q = np.rint(np.asarray(time_s, dtype=np.float64) / TIME_QUANTUM_S)
    return np.maximum(q, 1.0) * TIME_QUANTUM_S


def max_speed_mps(net: Network) -> float:
    """Largest great-circle speed over the edges, haversine(u, v) / travel time, in m/s.

    No path covers straight-line distance faster, so ``distance / max_speed_mps(net)`` is a
    sound lower bound on travel time (for pruning). ``inf`` if an edge of non-zero extent
    has zero travel time; 0.0 for a network without edges.
    """
    u, v, t = net.edge_sources, net.indices, net.travel_time_s
    d = haversine_m(net.lat[u], net.lon[u], net.lat[v], net.lon[v])
    if ((t <= 0) & (d > 0)).any():
        return float("inf")
    return float((d[t > 0] / t[t > 0]).max()) if (t > 0).any() else 0.0


def day_span_s(request_time_s: np.ndarray) -> float:
    """The whole hours the times ``request_time_s`` (s) span from 0, in seconds (at least one hour).

    A time at exactly the end of an hour opens no new one: the real Sunday's file, whose last
    trips start at minute 1440, spans 24 h. The loaders apply it to the input's own times, before
    any jitter (:attr:`Requests.period_s`); on jittered or scaled times it may count one hour more.
    """
    last = float(np.nanmax(request_time_s)) if np.size(request_time_s) else 0.0
    return 3600.0 * max(1.0, float(np.ceil(last / 3600.0 - 1e-9)))

"""Tests for starsplus.inputs.demand: TLC schemas, cleaning counts, snapping, time windows, node trips, tables."""

from __future__ import annotations

import gzip
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import require

from starsplus.errors import StarsError
from starsplus.geo import haversine_m
from starsplus.inputs import demand, tlc
from starsplus.inputs.demand import (
    REASONS,
    load_demand,
    load_node_trips,
    load_request_table,
    load_tlc,
)
from starsplus.types import Network

# ---------------------------------------------------------------------------------------------
# a small network: a 3 x 3 grid in Midtown, ~420 m x ~445 m cells, internal id = 3 * row + col

LAT0, LON0, DLAT, DLON = 40.75, -73.98, 0.004, 0.005


def make_network(lat: np.ndarray, lon: np.ndarray, edges: list[tuple[int, int]], node_ids=None, name="test") -> Network:
    """A Network from coordinates and directed (u, v) internal-id pairs; lengths by haversine."""
    lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    n = lat.shape[0]
    e = np.asarray(sorted(edges), dtype=np.int64).reshape(-1, 2)
    u, v = e[:, 0], e[:, 1]
    indptr = np.concatenate(([0], np.cumsum(np.bincount(u, minlength=n)))).astype(np.int64)
    length = haversine_m(lat[u], lon[u], lat[v], lon[v])
    ids = np.arange(n, dtype=np.int64) if node_ids is None else np.asarray(node_ids, dtype=np.int64)
    return Network(name, ids, lat, lon, indptr, v.astype(np.int32), length, length / 8.0)


def grid_network() -> Network:
    rows, cols = np.divmod(np.arange(9), 3)
    edges = []
    for k in range(9):
        r, c = divmod(k, 3)
        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            if 0 <= r + dr < 3 and 0 <= c + dc < 3:
                edges.append((k, 3 * (r + dr) + c + dc))
    return make_network(LAT0 + rows * DLAT, LON0 + cols * DLON, edges, node_ids=1000 + 7 * np.arange(9), name="grid")


NET = grid_network()


def node(k: int, north_m: float = 0.0) -> tuple[float, float]:
    """(lat, lon) of grid node k, optionally moved north by ``north_m`` metres."""
    return float(NET.lat[k]) + north_m / 111_195.0, float(NET.lon[k])


FAR = (40.70, -73.90)  # ~8 km from the grid

# ---------------------------------------------------------------------------------------------
# hand-written TLC rows (canonical fields), one or more per cleaning reason


def _row(pick, drop, o, d, pc):
    return {"pickup": pick, "dropoff": drop, "o": o, "d": d, "pc": pc}


D = "2013-09-01 "
ROWS = [
    _row(D + "08:05:00", D + "08:15:00", node(0), node(8), "2"),  # 0 kept
    _row(D + "08:20:00", D + "08:32:00", node(4), node(1), "1"),  # 1 kept
    _row("not a date", D + "08:32:00", node(0), node(1), "1"),  # 2 bad_datetime
    _row(D + "08:20:00", "2013-99-99 00:00:00", node(0), node(1), "1"),  # 3 bad_datetime (dropoff)
    _row(D + "08:20:00", D + "08:32:00", (node(0)[0], None), node(1), "1"),  # 4 missing_coordinates
    _row(D + "08:20:00", D + "08:32:00", (0.0, 0.0), node(1), "0"),  # 5 zero_coordinates (and 0 pax)
    _row(D + "08:20:00", D + "08:32:00", node(1), (0.0, 0.0), "1"),  # 6 zero_coordinates
    _row(D + "08:30:00", D + "08:20:00", node(0), node(1), "1"),  # 7 dropoff_before_pickup
    _row(D + "08:40:00", D + "08:40:00", node(0), node(1), "1"),  # 8 absurd_duration (0 s)
    _row(D + "08:40:00", D + "13:41:00", node(0), node(1), "1"),  # 9 absurd_duration (5 h)
    _row(D + "08:50:00", D + "08:50:20", node(0), node(8), "1"),  # 10 absurd_speed (~60 m/s)
    _row(D + "08:50:00", D + "09:00:00", node(0), node(8), "0"),  # 11 zero_passengers
    _row(D + "08:50:00", D + "09:00:00", node(0), node(8), ""),  # 12 zero_passengers (missing)
    _row(D + "08:50:00", D + "09:00:00", node(0), FAR, "1"),  # 13 outside_network
    _row(D + "09:30:00", D + "09:40:00", node(2, north_m=30.0), node(6), "3"),  # 14 kept, snapped 30 m
    _row(D + "08:05:00", D + "08:14:00", node(3), node(5), "1"),  # 15 kept, ties with row 0
]
EXPECTED = {
    "input_rows": 16,
    "bad_datetime": 2,
    "missing_coordinates": 1,
    "zero_coordinates": 2,
    "dropoff_before_pickup": 1,
    "absurd_duration": 2,
    "absurd_speed": 1,
    "zero_passengers": 2,
    "outside_network": 1,
    "outside_time_window": 0,
    "kept": 4,
}
KEPT_IDS = [0, 15, 1, 14]  # sorted by (time, row)
KEPT_TIMES = [8 * 3600 + 300, 8 * 3600 + 300, 8 * 3600 + 1200, 9 * 3600 + 1800]
KEPT_ORIGIN = [0, 3, 4, 2]
KEPT_DEST = [8, 5, 1, 6]
KEPT_PAX = [2, 1, 1, 3]

# header of each schema, as in the real files (fields not needed get filler values)
HEADERS = {
    "yellow_2009": "vendor_name,Trip_Pickup_DateTime,Trip_Dropoff_DateTime,Passenger_Count,Trip_Distance,Start_Lon,"
    "Start_Lat,Rate_Code,store_and_forward,End_Lon,End_Lat,Payment_Type,Fare_Amt,surcharge,mta_tax,Tip_Amt,"
    "Tolls_Amt,Total_Amt",
    "yellow_2010": "vendor_id,pickup_datetime,dropoff_datetime,passenger_count,trip_distance,pickup_longitude,"
    "pickup_latitude,rate_code,store_and_fwd_flag,dropoff_longitude,dropoff_latitude,payment_type,fare_amount,"
    "surcharge,mta_tax,tip_amount,tolls_amount,total_amount",
    "yellow_2014": "vendor_id, pickup_datetime, dropoff_datetime, passenger_count, trip_distance, pickup_longitude, "
    "pickup_latitude, rate_code, store_and_fwd_flag, dropoff_longitude, dropoff_latitude, payment_type, "
    "fare_amount, surcharge, mta_tax, tip_amount, tolls_amount, total_amount",
    "foil_2013": "medallion, hack_license, vendor_id, rate_code, store_and_fwd_flag, pickup_datetime, "
    "dropoff_datetime, passenger_count, trip_time_in_secs, trip_distance, pickup_longitude, pickup_latitude, "
    "dropoff_longitude, dropoff_latitude",
    "yellow_2015": "VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,trip_distance,"
    "pickup_longitude,pickup_latitude,RateCodeID,store_and_fwd_flag,dropoff_longitude,dropoff_latitude,"
    "payment_type,fare_amount,extra,mta_tax,tip_amount,tolls_amount,improvement_surcharge,total_amount",
    "green": "VendorID,lpep_pickup_datetime,Lpep_dropoff_datetime,Store_and_fwd_flag,RateCodeID,Pickup_longitude,"
    "Pickup_latitude,Dropoff_longitude,Dropoff_latitude,Passenger_count,Trip_distance,Fare_amount,Extra,MTA_tax,"
    "Tip_amount,Tolls_amount,Ehail_fee,Total_amount,Payment_type,Trip_type ",
}
SCHEMA_OF = {"yellow_2014": "yellow_2010"}


def _fmt(x) -> str:
    return "" if x is None else repr(float(x))


def _value(norm: str, r: dict) -> str:
    field = next((f for f, names in tlc.ALIASES.items() if norm in names), None)
    return {
        "pickup_datetime": r["pickup"],
        "dropoff_datetime": r["dropoff"],
        "passenger_count": r["pc"],
        "pickup_lon": _fmt(r["o"][1]),
        "pickup_lat": _fmt(r["o"][0]),
        "dropoff_lon": _fmt(r["d"][1]),
        "dropoff_lat": _fmt(r["d"][0]),
    }.get(field, "N" if "flag" in norm or "forward" in norm else "1")


def tlc_text(schema: str, rows=ROWS) -> str:
    header = HEADERS[schema]
    cols = [tlc.normalise_header(c) for c in header.split(",")]
    trail = ",," if schema == "green" else ""  # real green files end every data row with 2 extra commas
    lines = [header] + [",".join(_value(c, r) for c in cols) + trail for r in rows]
    return "\n".join(lines) + "\n"


def write_tlc(tmp_path: Path, schema: str, name: str | None = None, rows=ROWS) -> Path:
    p = tmp_path / (name or f"{schema}.csv")
    text = tlc_text(schema, rows)
    if p.suffix == ".gz":
        with gzip.open(p, "wt") as f:
            f.write(text)
    else:
        p.write_text(text)
    return p


def assert_expected(r, *, pax=None):
    assert r.cleaning == EXPECTED
    assert list(r.cleaning) == ["input_rows", *REASONS, "outside_time_window", "kept"]
    assert r.request_id.tolist() == KEPT_IDS
    assert r.request_time_s.tolist() == KEPT_TIMES
    assert r.origin.tolist() == KEPT_ORIGIN
    assert r.destination.tolist() == KEPT_DEST
    assert r.passengers.tolist() == (pax or [1, 1, 1, 1])
    assert r.request_id.dtype == np.int64 and r.origin.dtype == np.int32 and r.passengers.dtype == np.int32
    assert r.request_time_s.dtype == np.float64
    assert r.start_datetime == "2013-09-01T00:00:00"
    np.testing.assert_allclose(r.origin_snap_m[:3], 0.0, atol=0.01)
    assert 29.0 < r.origin_snap_m[3] < 31.0
    np.testing.assert_allclose(r.destination_snap_m, 0.0, atol=0.01)


# ---------------------------------------------------------------------------------------------
# TLC


@pytest.mark.parametrize("schema", sorted(HEADERS))
def test_tlc_schemas_clean_and_snap(tmp_path, schema):
    p = write_tlc(tmp_path, schema)
    _, found = tlc.resolve_columns(p, tlc.read_header(p))
    assert found == SCHEMA_OF.get(schema, schema)
    r = load_tlc(p, NET)
    assert_expected(r)
    assert r.source_files == (str(p),)
    assert_expected(load_tlc(p, NET, passengers="file"), pax=KEPT_PAX)


def test_tlc_csv_gz(tmp_path):
    p = write_tlc(tmp_path, "yellow_2015", "yellow_tripdata_2015-01.csv.gz")
    assert_expected(load_tlc(p, NET, passengers="file"), pax=KEPT_PAX)


def _parquet_frame() -> pd.DataFrame:
    def num(x):
        return np.nan if x is None or x == "" else float(x)

    return pd.DataFrame(
        {
            "VendorID": 1,
            "tpep_pickup_datetime": [r["pickup"] for r in ROWS],
            "tpep_dropoff_datetime": [r["dropoff"] for r in ROWS],
            "passenger_count": [num(r["pc"]) for r in ROWS],
            "pickup_longitude": [num(r["o"][1]) for r in ROWS],
            "pickup_latitude": [num(r["o"][0]) for r in ROWS],
            "dropoff_longitude": [num(r["d"][1]) for r in ROWS],
            "dropoff_latitude": [num(r["d"][0]) for r in ROWS],
            "fare_amount": 7.5,
        }
    )


def test_tlc_parquet_text_times(tmp_path):
    p = tmp_path / "yellow.parquet"
    _parquet_frame().to_parquet(p)
    assert_expected(load_tlc(p, NET, passengers="file"), pax=KEPT_PAX)


def test_tlc_parquet_datetime_columns(tmp_path):
    df = _parquet_frame()
    for c in ("tpep_pickup_datetime", "tpep_dropoff_datetime"):
        df[c] = pd.to_datetime(df[c], format="ISO8601", errors="coerce")  # the bad ones become NaT
    p = tmp_path / "yellow_dt.parquet"
    df.to_parquet(p)
    assert_expected(load_tlc(p, NET, passengers="file"), pax=KEPT_PAX)


def test_tlc_reads_only_needed_columns(tmp_path, monkeypatch):
    p = write_tlc(tmp_path, "foil_2013")
    seen = []
    real = tlc.read_columns

    def spy(path, columns, **kwargs):
        seen.append(list(columns))
        return real(path, columns, **kwargs)

    monkeypatch.setattr(tlc, "read_columns", spy)
    assert_expected(load_tlc(p, NET))
    assert len(seen) == 1 and len(seen[0]) == 7
    assert {tlc.normalise_header(c) for c in seen[0]} >= {"pickup_datetime", "dropoff_latitude"}


def test_tlc_values_with_spaces_and_blank_lines(tmp_path):
    # fall back to the pandas parser: blanks after the commas, a blank line after the header (2010 files)
    text = tlc_text("yellow_2010").replace(",", ", ").replace("\n", "\n\n", 1)
    p = tmp_path / "spaced.csv"
    p.write_text(text)
    assert_expected(load_tlc(p, NET, passengers="file"), pax=KEPT_PAX)


def test_tlc_us_datetime_format(tmp_path):
    rows = [dict(r) for r in ROWS[:2]]
    rows[0].update(pickup="09/01/2013 08:05:00 AM", dropoff="09/01/2013 08:15:00 AM")
    rows[1].update(pickup="09/01/2013 08:20:00 PM", dropoff="09/01/2013 08:32:00 PM")
    r = load_tlc(write_tlc(tmp_path, "green", rows=rows), NET)
    assert r.request_time_s.tolist() == [8 * 3600 + 300, 20 * 3600 + 1200]


def test_tlc_no_dropoff_column_skips_duration_checks(tmp_path):
    p = tmp_path / "nodrop.csv"
    o, d = node(0), node(8)
    p.write_text(
        "pickup_datetime,pickup_longitude,pickup_latitude,dropoff_longitude,dropoff_latitude\n"
        f"2013-09-01 08:00:00,{o[1]},{o[0]},{d[1]},{d[0]}\n"
    )
    r = load_tlc(p, NET)
    assert r.cleaning["kept"] == 1 and r.passengers.tolist() == [1]
    with pytest.raises(StarsError, match="passenger_count"):
        load_tlc(p, NET, passengers="file")


@pytest.mark.parametrize(
    ("start", "end", "ids", "times", "outside", "t0"),
    [
        ("08:10", "09:00", [1], [600.0], 3, "2013-09-01T08:10:00"),
        ("08:05:00", "08:20", [0, 15], [0.0, 0.0], 2, "2013-09-01T08:05:00"),
        ("2013-09-01T08:00:00", "2013-09-01 09:00:00", [0, 15, 1], [300.0, 300.0, 1200.0], 1, "2013-09-01T08:00:00"),
        (8 * 3600, 9 * 3600.0, [0, 15, 1], [300.0, 300.0, 1200.0], 1, "2013-09-01T08:00:00"),
        (None, "09:00", [0, 15, 1], [29100.0, 29100.0, 30000.0], 1, "2013-09-01T00:00:00"),
        ("09:00", None, [14], [1800.0], 3, "2013-09-01T09:00:00"),
    ],
)
def test_tlc_time_window(tmp_path, start, end, ids, times, outside, t0):
    r = load_tlc(write_tlc(tmp_path, "yellow_2015"), NET, start=start, end=end)
    assert r.request_id.tolist() == ids
    assert r.request_time_s.tolist() == times
    assert r.cleaning["outside_time_window"] == outside
    assert r.cleaning["kept"] == len(ids)
    assert r.start_datetime == t0
    c = r.cleaning
    assert c["input_rows"] == sum(c[k] for k in REASONS) + c["outside_time_window"] + c["kept"]


def test_tlc_empty_window_error(tmp_path):
    p = write_tlc(tmp_path, "yellow_2015")
    with pytest.raises(StarsError) as exc:
        load_tlc(p, NET, start="10:00", end="11:00")
    msg = str(exc.value)
    assert p.name in msg and "16 rows read" in msg and "4 left after cleaning" in msg
    assert "2013-09-01T10:00:00" in msg and "2013-09-01T08:05:00" in msg and "2013-09-01T09:30:00" in msg
    with pytest.raises(StarsError, match="not after start"):
        load_tlc(p, NET, start="09:00", end="08:00")
    with pytest.raises(StarsError, match="banana"):
        load_tlc(p, NET, start="banana")


def test_tlc_unknown_schema_names_file_and_columns(tmp_path):
    p = tmp_path / "mystery_trips.csv"
    p.write_text("foo,bar,baz\n1,2,3\n")
    with pytest.raises(StarsError) as exc:
        load_tlc(p, NET)
    msg = str(exc.value)
    assert "mystery_trips.csv" in msg and "foo" in msg and "baz" in msg
    assert "pickup_datetime" in msg and "pickup_longitude" in msg


def test_tlc_zone_schema_is_explained(tmp_path):
    p = tmp_path / "yellow_tripdata_2017-01.csv"
    p.write_text(
        "VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,PULocationID,DOLocationID\n"
        "1,2017-01-01 00:00:00,2017-01-01 00:10:00,1,161,236\n"
    )
    with pytest.raises(StarsError, match="zone"):
        load_tlc(p, NET)


def test_tlc_bad_inputs(tmp_path):
    with pytest.raises(StarsError, match="not found"):
        load_tlc(tmp_path / "missing.csv", NET)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(StarsError, match="empty"):
        load_tlc(empty, NET)
    p = write_tlc(tmp_path, "yellow_2015")
    with pytest.raises(StarsError, match="passengers"):
        load_tlc(p, NET, passengers="many")
    with pytest.raises(StarsError, match="max_snap_m"):
        load_tlc(p, NET, max_snap_m=-1)
    header_only = tmp_path / "header_only.csv"
    header_only.write_text(HEADERS["yellow_2015"] + "\n")
    with pytest.raises(StarsError, match="no data rows"):
        load_tlc(header_only, NET)


def test_tlc_all_rows_dropped(tmp_path):
    p = write_tlc(tmp_path, "yellow_2015", rows=ROWS[2:14])
    with pytest.raises(StarsError, match="all dropped while cleaning"):
        load_tlc(p, NET)


def test_tlc_thresholds(tmp_path):
    p = write_tlc(tmp_path, "yellow_2015")
    # a 25 m tolerance drops the row snapped at 30 m; a 100 m/s limit keeps the 60 m/s row
    r = load_tlc(p, NET, max_snap_m=25.0, max_speed_mps=100.0)
    assert r.cleaning["outside_network"] == 2 and r.cleaning["absurd_speed"] == 0
    assert 10 in r.request_id.tolist() and 14 not in r.request_id.tolist()


# ---------------------------------------------------------------------------------------------
# node-based trip tables

PERM = [4, 0, 8, 2, 6, 1, 3, 5, 7]  # node name k is grid node PERM[k]


def write_nodes(tmp_path: Path) -> Path:
    lines = [",name,lon,lat,x,y"]
    for k, g in enumerate(PERM):
        lines.append(f"{k},{k},{float(NET.lon[g])!r},{float(NET.lat[g])!r},0.0,0.0")
    lines.append(f"9,9,{FAR[1]},{FAR[0]},0.0,0.0")
    p = tmp_path / "nodes.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


def write_trips(tmp_path: Path, rows: list[str], name="2013-09-01_trip_data.csv") -> Path:
    p = tmp_path / name
    p.write_text("id,medallion,start_node,end_node,start_time,trip_time\n" + "\n".join(rows) + "\n")
    return p


TRIPS = [
    "10,2013000001,5,3,480,6",
    "11,2013000002,0,9,481,9",  # outside_network (node 9 is far away)
    "12,2013000003,2,2,479,1",
    "13,2013000004,1,4,x,5",  # bad_datetime
    "14,2013000005,7,8,1440,3",
]


def test_node_trips(tmp_path):
    r = load_node_trips(write_trips(tmp_path, TRIPS), write_nodes(tmp_path), NET)
    c = r.cleaning
    assert c["input_rows"] == 5 and c["bad_datetime"] == 1 and c["outside_network"] == 1 and c["kept"] == 3
    assert r.request_id.tolist() == [12, 10, 14]
    assert r.request_time_s.tolist() == [479 * 60.0, 480 * 60.0, 1440 * 60.0]
    assert r.origin.tolist() == [PERM[2], PERM[5], PERM[7]]
    assert r.destination.tolist() == [PERM[2], PERM[3], PERM[8]]
    assert r.passengers.tolist() == [1, 1, 1]
    assert r.start_datetime == "2013-09-01T00:00:00"
    assert len(r.source_files) == 2
    w = load_node_trips(
        write_trips(tmp_path, TRIPS), write_nodes(tmp_path), NET, start="2013-09-01T08:00:00", end="08:01"
    )
    assert w.request_id.tolist() == [10] and w.request_time_s.tolist() == [0.0]
    assert w.cleaning["outside_time_window"] == 2


def test_node_trips_jitter_deterministic(tmp_path):
    trips, nodes = write_trips(tmp_path, TRIPS), write_nodes(tmp_path)
    a = load_node_trips(trips, nodes, NET, time_jitter_s=60.0, seed=3)
    b = load_node_trips(trips, nodes, NET, time_jitter_s=60.0, seed=3)
    c = load_node_trips(trips, nodes, NET, time_jitter_s=60.0, seed=4)
    for f in ("request_id", "request_time_s", "origin", "destination"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.request_time_s, c.request_time_s)
    base = dict(zip([12, 10, 14], [479 * 60.0, 480 * 60.0, 1440 * 60.0]))
    for rid, t in zip(a.request_id.tolist(), a.request_time_s.tolist()):
        assert base[rid] <= t < base[rid] + 60.0
    assert np.all(np.diff(a.request_time_s) >= 0)
    # a jitter wider than the gap reorders rows and they stay sorted
    many = [f"{i},1,0,1,{480 + (i % 2)},1" for i in range(200)]
    j = load_node_trips(write_trips(tmp_path, many, "many.csv"), nodes, NET, time_jitter_s=120.0)
    assert np.all(np.diff(j.request_time_s) >= 0)
    assert not np.all(np.diff(j.request_id) > 0)


def test_node_trips_unknown_node(tmp_path):
    p = write_trips(tmp_path, ["10,1,5,3,480,6", "11,1,5,77,481,9"])
    with pytest.raises(StarsError) as exc:
        load_node_trips(p, write_nodes(tmp_path), NET)
    msg = str(exc.value)
    assert p.name in msg and "row 1" in msg and "77" in msg and "end_node" in msg


def test_node_trips_undated(tmp_path):
    p = write_trips(tmp_path, TRIPS, name="trips.csv")
    nodes = write_nodes(tmp_path)
    r = load_node_trips(p, nodes, NET, start="08:00", end=8 * 3600 + 60)
    assert r.request_id.tolist() == [10] and r.start_datetime is None
    with pytest.raises(StarsError, match="no dates"):
        load_node_trips(p, nodes, NET, start="2013-09-01T08:00:00")
    d = load_node_trips(p, nodes, NET, date="2013-09-02", time_unit="min")
    assert d.start_datetime == "2013-09-02T00:00:00"
    s = load_node_trips(p, nodes, NET, time_unit="s")
    assert s.request_time_s.tolist() == [479.0, 480.0, 1440.0]
    with pytest.raises(StarsError, match="time_unit"):
        load_node_trips(p, nodes, NET, time_unit="fortnights")


# ---------------------------------------------------------------------------------------------
# canonical request table


def test_request_table(tmp_path):
    ids = NET.node_ids
    p = tmp_path / "requests.csv"
    p.write_text(
        "request_time_s,origin_node,destination_node,passengers,request_id\n"
        f"60.5,{ids[0]},{ids[8]},2,7\n"
        f"10,{ids[3]},{ids[4]},1,9\n"
        f"60.5,{ids[5]},{ids[6]},3,5\n"
    )
    r = load_request_table(p, NET)
    assert r.request_id.tolist() == [9, 5, 7]
    assert r.request_time_s.tolist() == [10.0, 60.5, 60.5]
    assert r.origin.tolist() == [3, 5, 0] and r.destination.tolist() == [4, 6, 8]
    assert r.passengers.tolist() == [1, 3, 2]
    assert r.cleaning["kept"] == 3 and r.cleaning["input_rows"] == 3
    assert load_request_table(p, NET, passengers="one").passengers.tolist() == [1, 1, 1]
    w = load_request_table(p, NET, start=30, end="00:02")
    assert w.request_id.tolist() == [5, 7] and w.request_time_s.tolist() == [30.5, 30.5]
    q = tmp_path / "requests.parquet"
    pd.read_csv(p).drop(columns=["request_id"]).to_parquet(q)
    rq = load_request_table(q, NET)
    assert rq.request_id.tolist() == [1, 0, 2]


def test_request_table_errors(tmp_path):
    ids = NET.node_ids
    p = tmp_path / "requests.csv"
    p.write_text(
        f"request_time_s,origin_node,destination_node\n0,{ids[0]},{ids[1]}\n5,{ids[1]},{ids[2]}\n9,4242,{ids[0]}\n"
    )
    with pytest.raises(StarsError) as exc:
        load_request_table(p, NET)
    msg = str(exc.value)
    assert "requests.csv" in msg and "row 2" in msg and "4242" in msg and "origin_node" in msg
    p.write_text(f"request_time_s,origin_node\n0,{ids[0]}\n")
    with pytest.raises(StarsError, match="destination_node"):
        load_request_table(p, NET)
    p.write_text(f"request_time_s,origin_node,destination_node\nsoon,{ids[0]},{ids[1]}\n")
    with pytest.raises(StarsError, match="row 0"):
        load_request_table(p, NET)


# ---------------------------------------------------------------------------------------------
# dispatch


def test_load_demand_dispatch(tmp_path):
    p = write_tlc(tmp_path, "yellow_2015")
    assert_expected(load_demand(p, "tlc", NET, passengers="file"), pax=KEPT_PAX)
    trips, nodes = write_trips(tmp_path, TRIPS), write_nodes(tmp_path)
    assert len(load_demand(trips, "nodes", NET, nodes_path=nodes, time_jitter_s=30)) == 3
    t = tmp_path / "t.csv"
    t.write_text(f"request_time_s,origin_node,destination_node\n0,{NET.node_ids[0]},{NET.node_ids[1]}\n")
    assert len(load_demand(t, "table", NET)) == 1
    with pytest.raises(StarsError, match="unknown demand format"):
        load_demand(p, "xml", NET)
    with pytest.raises(StarsError, match="time_jitter_s"):
        load_demand(p, "tlc", NET, time_jitter_s=60)
    with pytest.raises(StarsError, match="nodes_path"):
        load_demand(trips, "nodes", NET)


def test_snap_points_far_and_near():
    node_ids, dist = demand.snap_points(NET, np.array([node(4)[0], FAR[0]]), np.array([node(4)[1], FAR[1]]))
    assert node_ids.tolist()[0] == 4 and dist[0] < 0.01 and dist[1] > 5000


# ---------------------------------------------------------------------------------------------
# real data


def wallar_network(shared: Path) -> Network:
    pts = pd.read_csv(
        require(shared, "network/manhattan_wallar/points.csv.gz"), header=None, names=["id", "lat", "lng"]
    )
    edges = pd.read_csv(require(shared, "network/manhattan_wallar/edges.csv.gz"), header=None, names=["e", "s", "t"])
    index = pd.Index(pts["id"].to_numpy())
    u, v = index.get_indexer(edges["s"]), index.get_indexer(edges["t"])
    return make_network(pts["lat"], pts["lng"], list(zip(u.tolist(), v.tolist())), pts["id"], name="manhattan_wallar")


@pytest.mark.realdata
def test_engri_day_on_wallar(shared_data):
    net = wallar_network(shared_data)
    assert net.n_nodes == 4091 and net.n_edges == 9452
    folder = "trips/engri_2013-09-01_manhattan/"
    trips = require(shared_data, folder + "2013-09-01_trip_data_manhattan.csv.gz")
    nodes = require(shared_data, folder + "nyc_nodes_manhattan.csv.gz")
    t = time.perf_counter()
    r = load_node_trips(trips, nodes, net, time_jitter_s=60.0, seed=0)
    elapsed = time.perf_counter() - t
    print(f"\nengri day on Wallar: {elapsed:.3f} s, cleaning {r.cleaning}")
    c = r.cleaning
    assert c["input_rows"] == 110_784
    assert c["kept"] >= 0.99 * c["input_rows"]
    assert c["input_rows"] == sum(c[k] for k in REASONS) + c["outside_time_window"] + c["kept"]
    assert r.request_time_s.min() >= 0 and r.request_time_s.max() < 86_400 + 60
    assert np.all(np.diff(r.request_time_s) >= 0)
    assert r.origin.min() >= 0 and r.origin.max() < net.n_nodes
    assert np.all(r.origin_snap_m <= 250.0) and np.all(r.destination_snap_m <= 250.0)
    assert r.start_datetime == "2013-09-01T00:00:00"
    assert len(np.unique(r.request_id)) == len(r)
    # the 08:00-09:00 hour: SOURCES.md counts 1,773 pickups in it
    h = load_node_trips(trips, nodes, net, start="08:00", end="09:00")
    assert 1_740 <= len(h) <= 1_773 and h.request_time_s.max() < 3600

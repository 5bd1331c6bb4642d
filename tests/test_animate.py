"""The map animation: the data builder (paths, times, states, window, walkers) on a hand-made
run directory and on small synthetic runs, and the page itself in headless Chromium."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import require

from starsplus.analysis.report import browser
from starsplus.analysis.report.animate import (
    build_animation_data,
    busiest_hour_start,
    parse_clock,
    vehicle_track,
    write_animation,
)
from starsplus.analysis.report.series import FOR_HIRE, FOR_SHARE, HOLD, OFFLINE
from starsplus.config import load_config, parse_config
from starsplus.errors import StarsError
from starsplus.rundir.schema import REQUEST_COLUMNS, VEHICLE_COLUMNS
from starsplus.run.scenario import run_scenario

READY = "document.body.dataset.ready === '1'"
EXAMPLE = "manhattan_sunday"  # a built-in scenario (src/starsplus/scenarios/)


@pytest.fixture(scope="module", autouse=True)
def oracle_cache(tmp_path_factory):
    """Keep the oracle's disk cache out of the home folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STARSPLUS_CACHE", str(tmp_path_factory.mktemp("oracle-cache")))
        yield


# ---- a hand-made run: 5 nodes on a line (ids 10..14), two vehicles ----

def tiny_run(path: Path, name: str = "tiny") -> Path:
    """Vehicle 0: idle, fetches a walking rider at 12 (holds 30 s), drops them at 14, goes offline
    170-400 s, then rebalances back to 10. Vehicle 1 never moves. One rejected request."""
    path.mkdir(parents=True)
    ids = np.arange(10, 15)
    pd.DataFrame({"node_id": ids, "lat": 40.7, "lon": -74.0 + 0.001 * np.arange(5)}).to_parquet(path / "nodes.parquet")
    src = [10, 11, 11, 12, 12, 13, 13, 14, 10, 10]
    tgt = [11, 10, 12, 11, 13, 12, 14, 13, 14, 11]
    tt = [10.0] * 8 + [100.0, 50.0]  # a slow direct 10 -> 14, and a slow parallel 10 -> 11
    pd.DataFrame({"source": src, "target": tgt, "length_m": 84.0, "travel_time_s": tt}).to_parquet(path / "edges.parquet")
    nan = np.nan
    pd.DataFrame({
        "vehicle_id": [0, 0, 0, 0, 0, 0, 1], "seq": [0, 1, 2, 3, 4, 5, 0],
        "node": [10, 12, 14, 14, 14, 10, 13],
        "arrival_time": [0.0, 120, 170, 170, 400, 450, 0], "departure_time": [100.0, 150, 170, 400, 410, nan, nan],
        "kind": ["start", "pickup", "dropoff", "deactivate", "idle", "rebalance", "start"],
        "hold_s": [0.0, 30, 0, 0, 0, 0, 0], "request_id": pd.array([None, 0, 0, None, None, None, None], "Int64"),
        "passengers": np.array([0, 1, -1, 0, 0, 0, 0], np.int32)}).to_parquet(path / "stops.parquet")
    req = {c: [nan, nan] for c in REQUEST_COLUMNS}
    req.update(request_id=[0, 1], request_time=[60.0, 80.0], origin_node=[11, 10], destination_node=[14, 13],
               passengers=[1, 1], status=["served", "rejected"], reject_reason=[None, "no_vehicle_in_range"],
               vehicle_id=pd.array([0, None], "Int32"), pickup_node=pd.array([12, None], "Int64"),
               dropoff_node=pd.array([14, None], "Int64"), pickup_time=[150.0, nan], dropoff_time=[170.0, nan],
               walk_pickup_m=[84.0, nan], walk_dropoff_m=[0.0, nan])
    pd.DataFrame(req).to_parquet(path / "requests.parquet")
    veh = {c: [0.0, 0.0] for c in VEHICLE_COLUMNS}
    veh.update(vehicle_id=[0, 1], capacity=[4, 4], initial_node=[10, 13])
    pd.DataFrame(veh).to_parquet(path / "vehicles.parquet")
    run = {"config": {"name": name, "constraints": {"max_walk_m": 100}}, "start_datetime": "2024-01-01T08:00:00",
           "horizon_s": 600.0, "resolved": {"walk_speed_mps": 1.4, "compute_delay_s": 5.0}}
    (path / "run.json").write_text(json.dumps(run))
    (path / "metrics.json").write_text("{}")
    return path


def points(data: dict, k: int) -> list[tuple[int, int, int]]:
    """(node id, t, state) of the k-th vehicle (the tiny run's node ids are 10 + row)."""
    tr = vehicle_track(data, k)
    return list(zip((tr["node"] + 10).tolist(), tr["t"].tolist(), tr["state"].tolist()))


def test_tiny_run_paths_times_and_states(tmp_path):
    data = build_animation_data(tiny_run(tmp_path / "tiny"), start_s=0, duration_s=600)
    assert data["meta"]["name"] == "tiny" and data["meta"]["states"][HOLD] == "Transition-hold"
    assert points(data, 0) == [
        (10, 0, FOR_HIRE), (10, 100, FOR_HIRE), (11, 110, FOR_HIRE),  # idle, then empty to the pickup
        (12, 120, HOLD), (12, 150, FOR_SHARE), (13, 160, FOR_SHARE),  # holds for the walker, drives them
        (14, 170, OFFLINE), (14, 400, FOR_HIRE), (14, 410, FOR_HIRE),  # drop-off, offline, idle
        (13, 420, FOR_HIRE), (12, 430, FOR_HIRE), (11, 440, FOR_HIRE), (10, 450, FOR_HIRE)]  # not the 100 s edge
    assert points(data, 1) == [(13, 0, FOR_HIRE)]
    track = vehicle_track(data, 0)
    assert track["lon"].iloc[2] == pytest.approx(-73.999) and track["lat"].iloc[2] == pytest.approx(40.7)
    # each two-way street once; the slow parallel edge adds nothing
    assert sorted(zip(data["streets"][::2], data["streets"][1::2])) == [(0, 1), (0, 4), (1, 2), (2, 3), (3, 4)]
    # the walker leaves after the decision delay and walks 84 m at 1.4 m/s, then waits for boarding
    w = data["walkers"]
    assert (w["from"], w["to"], w["t0"], w["t1"], w["t2"], w["speed_mps"]) == ([1], [2], [65], [125], [150], 1.4)
    r = data["requests"]
    assert r["served"] == [1, 0] and r["pickup_node"] == [2, -1] and r["pickup_t"] == [150, None]


def test_tiny_run_window_keeps_one_point_either_side(tmp_path):
    data = build_animation_data(tiny_run(tmp_path / "tiny"), start_s=200, duration_s=100)
    # offline since 170 s (30 s before the window), back online at 400 s (100 s after it ends)
    assert points(data, 0) == [(14, -30, OFFLINE), (14, 200, FOR_HIRE)]
    assert points(data, 1) == [(13, -200, FOR_HIRE)]
    assert data["requests"]["id"] == [] and data["walkers"]["from"] == []


def test_window_selection_and_clock_parsing(tmp_path):
    t = np.r_[np.arange(0, 3600, 60.0), np.arange(3600, 7200, 10.0), [7300.0]]
    assert busiest_hour_start(t) == 3600
    # clock hours: time 0 is 08:20, so hours start at 40 min, 1 h 40 min, ...
    assert busiest_hour_start(np.array([100.0, 2500, 2600, 2700]), "2024-01-01T08:20:00") == 2400
    assert busiest_hour_start(np.array([])) == 0
    assert parse_clock("08:30", "2024-01-01T08:00:00") == 1800
    assert parse_clock("08:30:30", "2024-01-01T08:00:00") == 1830
    assert parse_clock("01:00", None) == 3600
    assert parse_clock("5400.5", "2024-01-01T08:00:00") == 5400.5
    # earlier than the start's time of day: the next day (a run from 17:00 past midnight)
    assert parse_clock("00:30", "2024-01-01T17:00:00") == 7.5 * 3600
    assert parse_clock("07:59", "2024-01-01T08:00:00") == 86340
    for bad in ("25:00", "8h", "-5", "nan", ""):
        with pytest.raises(StarsError, match="--start"):
            parse_clock(bad, "2024-01-01T08:00:00")
    run = tiny_run(tmp_path / "tiny")
    assert build_animation_data(run)["meta"]["window_start_s"] == 0  # all requests in the first hour
    with pytest.raises(StarsError, match="outside the run"):
        build_animation_data(run, start_s=10_000)
    with pytest.raises(StarsError, match="duration_s"):
        build_animation_data(run, duration_s=0)
    with pytest.raises(StarsError, match="max_vehicles"):
        build_animation_data(run, max_vehicles=0)
    with pytest.raises(StarsError, match="not a run directory"):
        build_animation_data(tmp_path / "nowhere")


def test_html_is_self_contained_escaped_and_deterministic(tmp_path):
    run = tiny_run(tmp_path / "tiny", name="a </script><b>&")
    out = write_animation(run)
    assert out == run / "animation.html"
    again = write_animation(run, out_path=tmp_path / "again.html")
    assert out.read_bytes() == again.read_bytes()
    text = out.read_text(encoding="utf-8")
    assert text.count("</script>") == 2  # the data one and the code one: the name cannot close a script
    assert "<script src" not in text and "<link" not in text and "@import" not in text
    assert "a &lt;/script&gt;&lt;b&gt;&amp;" in text  # the title
    payload = text.split('id="starsplus-data">', 1)[1].split("</script>", 1)[0]
    data = json.loads(payload)
    assert data["meta"]["name"] == "a </script><b>&" and data["basemap"] is True
    assert json.loads(write_animation(run, basemap=False).read_text().split('id="starsplus-data">', 1)[1]
                      .split("</script>", 1)[0])["basemap"] is False


# ---- a small synthetic RPMP run with a shift ----

@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> Path:
    data = load_config(None)[0].model_dump()
    data["network"].update(n_avenues=8, n_streets=20)
    data["demand"].update(n_requests=900, duration_s=3600)
    data["fleet"].update(size=25, shifts=[{"vehicles": 5, "start_s": 900, "end_s": 2400}])
    data["constraints"]["max_walk_m"] = 300
    _, out = run_scenario(parse_config(data), Path.cwd(), tmp_path_factory.mktemp("anim") / "run")
    return out


def check_tracks(run_dir: Path, data: dict) -> None:
    """Every path follows edges, times never go back, and every stop in the window is on it."""
    nodes = pd.read_parquet(run_dir / "nodes.parquet")["node_id"].to_numpy()
    edges = pd.read_parquet(run_dir / "edges.parquet")
    stops = pd.read_parquet(run_dir / "stops.parquet")
    edge_set = set(zip(edges["source"], edges["target"]))
    w0, dur = data["meta"]["window_start_s"], data["meta"]["duration_s"]
    for k, v in enumerate(data["vehicles"]["id"]):
        tr = vehicle_track(data, k)
        node_id, t = nodes[tr["node"]], tr["t"].to_numpy()
        assert len(tr) > 0 and (np.diff(t) >= 0).all()
        assert t[0] <= 0  # known from the window's start on (every vehicle starts at time 0)
        moves = [(a, b) for a, b in itertools.pairwise(node_id) if a != b]
        assert set(moves) <= edge_set, f"vehicle {v} jumps between unconnected nodes"
        have = set(zip(node_id.tolist(), t.tolist()))
        mine = stops[stops["vehicle_id"] == v]
        for col in ("arrival_time", "departure_time"):
            inside = mine[(mine[col] >= w0) & (mine[col] <= w0 + dur)]
            for node, when in zip(inside["node"], inside[col]):
                assert (node, round(when - w0)) in have, f"vehicle {v}: stop at {node} ({col} {when}) missing"


def test_synthetic_tracks_follow_the_network(synthetic):
    data = build_animation_data(synthetic)
    req = pd.read_parquet(synthetic / "requests.parquet")
    assert data["meta"]["window_start_s"] == busiest_hour_start(req["request_time"].to_numpy())
    assert data["meta"]["duration_s"] == 1800 and len(data["vehicles"]["id"]) == 25
    check_tracks(synthetic, data)
    states = set(data["vehicles"]["state"])
    assert {FOR_HIRE, FOR_SHARE, OFFLINE} <= states  # the shift (900-2400 s) overlaps the window
    later = build_animation_data(synthetic, start_s=1200, duration_s=900)
    check_tracks(synthetic, later)
    stops = pd.read_parquet(synthetic / "stops.parquet")
    held = stops[(stops["hold_s"] > 0) & (stops["arrival_time"] >= 1200) & (stops["departure_time"] <= 2100)]
    assert len(held) > 0
    for v, node, a in zip(held["vehicle_id"], held["node"], held["arrival_time"]):
        tr = vehicle_track(later, int(v))
        node_ids = pd.read_parquet(synthetic / "nodes.parquet")["node_id"].to_numpy()[tr["node"]]
        at = tr[(node_ids == node) & (tr["t"] == round(a - 1200))]
        assert HOLD in set(at["state"]), f"vehicle {v} is not holding at {node} from {a}"


def test_synthetic_walkers_and_requests(synthetic):
    data = build_animation_data(synthetic, start_s=600, duration_s=1200)
    req = pd.read_parquet(synthetic / "requests.parquet").set_index("request_id")
    nodes = pd.read_parquet(synthetic / "nodes.parquet")["node_id"].to_numpy()
    r = data["requests"]
    inside = req[(req["request_time"] >= 600) & (req["request_time"] < 1800)]
    assert sorted(r["id"]) == sorted(inside.index) and r["t"] == sorted(r["t"])
    assert sum(r["served"]) == (inside["status"] == "served").sum()
    w = data["walkers"]
    assert len(w["from"]) > 0
    for i, rid in enumerate(w["request"]):
        row = req.loc[rid]
        assert w["t0"][i] <= w["t1"][i] <= w["t2"][i] and w["t0"][i] <= 1200 and w["t2"][i] >= 0
        pair = (nodes[w["from"][i]], nodes[w["to"][i]])
        assert pair in {(row["origin_node"], row["pickup_node"]), (row["dropoff_node"], row["destination_node"])}
    few = build_animation_data(synthetic, start_s=600, duration_s=1200, max_vehicles=5)
    assert few["vehicles"]["id"] == [0, 1, 2, 3, 4]
    shown = [v for v, s in zip(few["requests"]["vehicle"], few["requests"]["served"]) if s]
    assert set(shown) <= {0, 1, 2, 3, 4}
    assert sum(1 - s for s in few["requests"]["served"]) == sum(1 - s for s in r["served"])  # all rejections


# ---- the page in headless Chromium ----

def needs_browser() -> None:
    reason = browser.unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope="module")
def pages(synthetic, tmp_path_factory) -> dict[bool, Path]:
    out = tmp_path_factory.mktemp("pages")
    return {b: write_animation(synthetic, out / f"basemap-{b}.html", start_s=600, basemap=b) for b in (True, False)}


@pytest.mark.slow
@pytest.mark.parametrize("basemap", [True, False], ids=["basemap", "no-basemap"])
def test_page_loads_plays_and_seeks_without_errors(pages, synthetic, basemap):
    needs_browser()
    # offline: the sandbox has no network anyway; blocking it makes the tile fallback certain
    with browser.open_page(pages[basemap], offline=True) as (page, errors):
        page.wait_for_function(READY)
        api = "window.starsplusAnim"
        assert page.evaluate(f"{api}.time()") == 0
        page.evaluate(f"{api}.play()")
        page.wait_for_timeout(1000)
        page.evaluate(f"{api}.pause()")
        assert page.evaluate(f"{api}.time()") > 5  # 60x by default
        page.evaluate(f"{api}.seek(900)")
        assert page.evaluate(f"{api}.time()") == 900
        counts = page.evaluate(f"{api}.state()")
        assert set(counts) == {"For-hire", "For-share", "Transition-hold", "offline"}
        assert sum(counts.values()) == page.evaluate(f"{api}.vehicles") == 25
        # 1500 s: the shift's vehicles (900-2400 s) that have finished their stops and gone offline by then
        stops = pd.read_parquet(synthetic / "stops.parquet")
        off = stops[(stops["kind"] == "deactivate") & (stops["arrival_time"] <= 1500)
                    & (stops["departure_time"] > 1500)]
        assert counts["offline"] == off["vehicle_id"].nunique() and 1 <= counts["offline"] <= 5
        page.mouse.move(640, 400)
        page.mouse.wheel(0, -400)  # zoom in, then pan
        page.mouse.down()
        page.mouse.move(700, 450)
        page.mouse.up()
        page.wait_for_timeout(200)
        if basemap:  # the tiles failed quietly: the page says so and draws the streets alone
            page.wait_for_function("document.getElementById('attrib').textContent.includes('unavailable')")
        assert errors == []


@pytest.mark.slow
def test_screenshot_shows_the_map_and_vehicles(pages, tmp_path):
    needs_browser()
    from PIL import Image

    png = tmp_path / "shot.png"
    errors = browser.screenshot(pages[False], png, width=1000, height=700, wait_js=READY,
                                actions=["window.starsplusAnim.seek(300)"], offline=True)
    assert errors == []
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (700, 1000, 3) and img.std() > 10
    # solid vehicle dots: the For-hire blue or the For-share green
    near = [np.abs(img - np.array(c)).sum(axis=2) < 40 for c in ((37, 99, 235), (22, 163, 74))]
    assert (near[0] | near[1]).sum() > 20


# ---- the real Manhattan network ----

@pytest.mark.slow
@pytest.mark.realdata
def test_real_manhattan_animation(shared_data, tmp_path):
    require(shared_data, "network/manhattan_wallar/points.csv.gz")
    require(shared_data, "trips/engri_2013-09-01_manhattan/2013-09-01_trip_data_manhattan.csv.gz")
    cfg, base = load_config(EXAMPLE, ["demand.start=18:00", "demand.end=18:20", "fleet.size=300",
                                      f"data_dir={json.dumps(str(shared_data))}"])
    _, out = run_scenario(cfg, base, tmp_path / "run")
    html = write_animation(out, duration_s=1200)
    data = json.loads(html.read_text().split('id="starsplus-data">', 1)[1].split("</script>", 1)[0])
    assert data["meta"]["window_start_s"] == 0 and data["meta"]["start_datetime"].startswith("2013-09-01T18:00")
    assert len(data["vehicles"]["id"]) == 300 and len(data["requests"]["id"]) > 1000
    assert len(data["nodes"]["x"]) == 4091 and set(data["vehicles"]["state"]) >= {FOR_HIRE, FOR_SHARE}
    check_tracks(out, data)
    assert parse_clock("18:10", data["meta"]["start_datetime"]) == 600
    if browser.unavailable() is None:
        with browser.open_page(html, offline=True) as (page, errors):
            page.wait_for_function(READY)
            page.evaluate("window.starsplusAnim.seek(600)")
            assert sum(page.evaluate("window.starsplusAnim.state()").values()) == 300
            assert page.inner_text("#clock") == "2013-09-01 18:10:00"
            assert errors == []

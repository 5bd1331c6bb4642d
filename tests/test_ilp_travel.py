"""``travel(v, T)`` (:func:`starsplus.dispatch.ilp.travel.trip_route`) against an independent brute force.

The reference enumerates every order of the vehicle's stops plus a pickup and a dropoff per
request of ``T`` (precedence, capacity, a held first stop, insertion mode's fixed relative order)
and, for each order, every combination of meeting points for the new stops, and simulates the
schedule (leave a stop at ``max(arrival, ready)``; each boarding by its latest boarding time;
each dropoff arrival by its deadline, for a new request ``time + T_total + tt(m_p, m_d)`` with
``m_p`` the pickup point of that very route). Its only pruning is sound for any instance: a
prefix that breaks a constraint is dropped (every completion breaks it too) and a prefix whose
departure is already no earlier than the best complete route is dropped (times only grow along a
route, and only a strictly better route replaces the best).

* RP (singleton sets): ``trip_route`` is exact.
* RPMP with a non-binding ``T_total``: exact (the paper's Algorithm 1).
* RPMP in general: never better than the brute force, and the route it leaves in the workspace
  is feasible when re-simulated here.

The brute force uses the same float operations in the same order as the kernel (float32 matrix
entries widened to float64, ``dep + tt``, ``t_dec + walk / speed``, ``(time + T_total) + tt``), so
ties and deadlines compare identically; values are compared to 1e-6 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from starsplus.dispatch.ilp.bundles import Requests, TravelRules
from starsplus.dispatch.ilp.travel import trip_route, workspace
from starsplus.dispatch.plans import Stops
from starsplus.dispatch.meeting import Points
from starsplus.inputs.synthetic import manhattan_grid
from starsplus.model.fleet import K_DROPOFF, K_PICKUP
from starsplus.oracle.matrix import compute_matrices
from starsplus.oracle.walking import meeting_points

INF = math.inf
TOL = 1e-6
S_SLOTS = 10  # stop slots per vehicle in the fleet arrays (>= the longest route the shapes draw)
MAX_TRIP = 3
V_FLEET = 2
BIG_BUDGET = 10**9
WALK_SPEED = 1.4
T_DEC = 1000.0


# ----------------------------------------------------------------------------------------------
# the network (5 x 5 grid: travel times 10..171 s) and its meeting-point sets


@cache
def network():
    net = manhattan_grid(5, 5)
    time_to, _ = compute_matrices(net)
    return net, time_to


@cache
def mpoints(max_walk: float):
    net, _ = network()
    mp = meeting_points(net, max_walk, use_cache=False)
    sizes = np.diff(mp.indptr)
    assert sizes.min() >= 1 and sizes.max() <= 6, sizes
    for o in range(net.n_nodes):  # row layout the kernel relies on: the node first, sorted by distance
        row = slice(mp.indptr[o], mp.indptr[o + 1])
        assert mp.nodes[row][0] == o and mp.dist_m[row][0] == 0.0
        assert np.all(np.diff(mp.dist_m[row]) >= 0)
    return mp


@cache
def ws_for(max_walk: float):
    mp = mpoints(max_walk)
    return workspace(S_SLOTS, MAX_TRIP, int(np.max(np.diff(mp.indptr))))


def tt(a: int, b: int) -> float:
    """Travel time a -> b, as the kernel reads it (float32 widened to float64)."""
    return float(network()[1][b, a])


# ----------------------------------------------------------------------------------------------
# instances


@dataclass
class Instance:
    v: int  # vehicle index, -1 for the hypothetical vehicle
    start: int  # start node for v = -1
    cap: int
    loc: int
    t_loc: float
    onboard: int
    arrived: bool
    stops: list  # existing stops: dicts node, kind, req, pas, earliest, latest
    origin: np.ndarray
    dest: np.ndarray
    pas: np.ndarray
    latest_p: np.ndarray
    time: np.ndarray
    trip: list
    t_total: float
    max_walk: float
    insertion: int  # 0 exhaustive, 1 insertion, >= 2 insertion when the stop table has more stops
    cap_hyp: int = 4
    info: dict = field(default_factory=dict)


def slack(rng, tight_p=0.08, mid_p=0.3):
    u = rng.random()
    if u < tight_p:
        return float(rng.uniform(-40.0, 0.0))
    if u < tight_p + mid_p:
        return float(rng.uniform(0.0, 120.0))
    return float(rng.uniform(120.0, 900.0))


def make_instance(seed: int, *, n_exist: int, k: int, cap: int, insertion: int, arrived: bool, max_walk: float,
                  t_total: float | None, hyp: bool = False, tight_wait: bool = False) -> Instance:
    """A consistent vehicle (riders on board have only their dropoff; assigned ones a pickup and a
    later dropoff; load within capacity along the current plan) and ``k`` new requests."""
    net, _ = network()
    rng = np.random.default_rng(seed)
    nn = net.n_nodes
    stops = []
    onboard = 0
    if hyp:
        n_exist = 0
    if n_exist > 0:
        choices = [a for a in range(n_exist // 2 + 1) if n_exist - 2 * a <= cap]
        n_pairs = int(rng.choice(choices))
        n_onb = n_exist - 2 * n_pairs
        onb_pas = [1] * n_onb
        while sum(onb_pas) < cap and n_onb and rng.random() < 0.3:
            onb_pas[int(rng.integers(n_onb))] += 1
        onboard = sum(onb_pas)
        pair_pas = [int(rng.integers(1, min(2, cap) + 1)) for _ in range(n_pairs)]
        tokens = [("D", 1000 + i, -p) for i, p in enumerate(onb_pas)]
        tokens += [("P", 2000 + i, p) for i, p in enumerate(pair_pas)] + [("D", 2000 + i, -p) for i, p in
                                                                           enumerate(pair_pas)]
        for _ in range(200):
            perm = [tokens[i] for i in rng.permutation(len(tokens))]
            seen, load, ok = set(), onboard, True
            for kind, req, p in perm:
                if kind == "D" and req >= 2000 and req not in seen:
                    ok = False
                    break
                seen.add(req)
                load += p
                if load > cap:
                    ok = False
                    break
            if ok:
                break
        else:  # pickups of the pairs right before their dropoffs, one rider at a time
            perm = [t for t in tokens if t[1] < 2000]
            for i, p in enumerate(pair_pas):
                perm += [("P", 2000 + i, 1), ("D", 2000 + i, -1)]
        for kind, req, p in perm:
            earliest = float(T_DEC + rng.uniform(-60.0, 150.0)) if kind == "P" else -INF
            stops.append({"node": int(rng.integers(nn)), "kind": K_PICKUP if kind == "P" else K_DROPOFF, "req": req,
                          "pas": p, "earliest": earliest, "latest": INF})
    loc = int(rng.integers(nn))
    t_loc = float(T_DEC + rng.uniform(-60.0, 60.0))
    arrived = bool(arrived and stops)
    if arrived:
        loc = stops[0]["node"]
        t_loc = float(T_DEC + rng.uniform(-30.0, 0.0))
    # deadlines of the existing stops around the current plan's times
    t0 = t_loc if stops else max(t_loc, T_DEC)
    t, prev = t0, loc
    for s in stops:
        a = t + tt(prev, s["node"])
        dep = max(a, s["earliest"])
        s["latest"] = (dep if s["kind"] == K_PICKUP else a) + slack(rng)
        t, prev = dep, s["node"]
    # requests: the trip's plus a few others (the kernel must index rq_* by the trip's ids)
    R = k + 3
    origin = rng.integers(nn, size=R).astype(np.int32)
    dest = rng.integers(nn, size=R).astype(np.int32)
    same = origin == dest
    dest[same] = (dest[same] + 1 + rng.integers(nn - 1, size=int(same.sum()))) % nn
    pas = rng.integers(1, min(2, cap) + 1, size=R).astype(np.int32)
    rtime = (T_DEC - rng.uniform(0.0, 60.0, size=R)).astype(np.float64)
    wait = rng.uniform(90.0, 360.0, size=R) if tight_wait else rng.uniform(150.0, 700.0, size=R)
    latest_p = rtime + wait
    trip = [int(r) for r in rng.permutation(R)[:k]]
    if t_total is None:
        t_total = float(rng.uniform(40.0, 400.0))
    return Instance(v=-1 if hyp else int(rng.integers(V_FLEET)), start=loc, cap=cap, loc=loc, t_loc=t_loc,
                    onboard=onboard, arrived=arrived, stops=stops, origin=origin, dest=dest, pas=pas,
                    latest_p=latest_p, time=rtime, trip=trip, t_total=float(t_total), max_walk=max_walk,
                    insertion=int(insertion), cap_hyp=cap)


def fleet_arrays(inst: Instance) -> Stops:
    """(V, S) fleet arrays with ``inst``'s vehicle at row ``inst.v`` and junk in the other rows; for
    the hypothetical vehicle (``inst.v = -1``) a one-vehicle fleet as the RR graph makes it: empty,
    at ``inst.start`` at ``T_DEC``, of ``inst.cap_hyp`` seats (the kernel's vehicle 0)."""
    net, _ = network()
    rng = np.random.default_rng(12345)
    V, S = V_FLEET, S_SLOTS
    if inst.v < 0:
        return Stops(np.array([inst.cap_hyp], np.int32), np.array([inst.start], np.int32), np.array([T_DEC]),
                     np.zeros(1, np.int32), np.zeros(1, np.int32), np.zeros(1, np.int8), np.zeros((1, S), np.int32),
                     np.zeros((1, S), np.int8), np.zeros((1, S), np.int32), np.zeros((1, S), np.int32),
                     np.zeros((1, S)), np.zeros((1, S)))
    cap = np.full(V, 1, np.int32)
    loc = rng.integers(net.n_nodes, size=V).astype(np.int32)
    t_loc = np.full(V, T_DEC + 5000.0)
    n_stops = np.full(V, 3, np.int32)
    onboard = np.full(V, 1, np.int32)
    arrived = np.ones(V, np.int8)
    s_node = rng.integers(net.n_nodes, size=(V, S)).astype(np.int32)
    s_kind = np.full((V, S), K_DROPOFF, np.int8)
    s_req = np.full((V, S), 7, np.int32)
    s_pass = np.full((V, S), -1, np.int32)
    s_e = np.full((V, S), -INF)
    s_l = np.full((V, S), T_DEC - 1e5)
    v = inst.v
    cap[v], loc[v], t_loc[v] = inst.cap, inst.loc, inst.t_loc
    n_stops[v], onboard[v], arrived[v] = len(inst.stops), inst.onboard, 1 if inst.arrived else 0
    s_node[v], s_kind[v], s_req[v], s_pass[v], s_e[v], s_l[v] = 0, 0, -1, 0, 0.0, 0.0
    for q, s in enumerate(inst.stops):
        s_node[v, q], s_kind[v, q], s_req[v, q] = s["node"], s["kind"], s["req"]
        s_pass[v, q], s_e[v, q], s_l[v, q] = s["pas"], s["earliest"], s["latest"]
    return Stops(cap, loc, t_loc, n_stops, onboard, arrived, s_node, s_kind, s_req, s_pass, s_e, s_l)


def free(inst: Instance) -> np.ndarray:
    """``fixed_ready`` with every request's points free (NaN: none re-assigned with told points)."""
    return np.full(len(inst.time), np.nan)


def kernel_args(inst: Instance, fa: Stops | None = None, *, k: int | None = None, budget: int = BIG_BUDGET,
                ws=None, insertion: int | None = None) -> tuple:
    """The arguments of ``trip_route`` / ``trip_feasible`` for ``inst``: its vehicle (row 0 of a
    one-vehicle fleet for the hypothetical one), the first ``k`` requests of its trip."""
    mp = mpoints(inst.max_walk)
    k = len(inst.trip) if k is None else k
    requests = Requests(inst.origin, inst.dest, inst.pas, inst.latest_p, inst.time, free(inst))
    rules = TravelRules(T_DEC, inst.t_total, WALK_SPEED, budget)
    return (fleet_arrays(inst) if fa is None else fa, max(inst.v, 0), np.array(inst.trip[:k], np.int64), k, requests,
            Points(mp.indptr, mp.nodes, mp.dist_m), network()[1], rules,
            inst.insertion if insertion is None else insertion, ws_for(inst.max_walk) if ws is None else ws)


def run_kernel(inst: Instance, budget: int = BIG_BUDGET):
    """``trip_route`` on ``inst``: (duration, added, truncated, order, candidate nodes)."""
    ws = ws_for(inst.max_walk)
    dur, added, trunc = trip_route(*kernel_args(inst, budget=budget, ws=ws))
    m = len(inst.stops) + 2 * len(inst.trip)
    order, nodes = None, None
    if dur < INF:  # the workspace holds a route only when one was found
        order = [int(x) for x in ws.route.order[:m]]
        nodes = [int(ws.table.point_node[c]) for c in ws.route.point[:m]]
    return float(dur), float(added), bool(trunc), order, nodes


# ----------------------------------------------------------------------------------------------
# the reference


@dataclass
class RefStop:
    pickup: bool
    pas: int  # signed
    pre: int | None  # stop that must come before
    existing: bool
    cands: list  # [(node, ready)]
    latest: float  # pickup: latest boarding; existing dropoff: latest arrival
    slot: int | None = None  # new request slot
    base: float = 0.0  # new dropoff: deadline = base + tt(m_p, m_d)


def keep_order(inst: Instance) -> bool:
    """Insertion mode: the existing stops keep their relative order (``insertion`` 1, or ``>= 2``
    and more stops than that in the table)."""
    n = len(inst.stops) if inst.v >= 0 else 0
    m = n + 2 * len(inst.trip)
    return inst.insertion == 1 or (inst.insertion >= 2 and m > inst.insertion)


def reference_stops(inst: Instance):
    """The model: (t0, start, load0, cap, first_fixed, stops)."""
    if inst.v < 0:
        t0, start, load0, cap, first_fixed, n = T_DEC, inst.start, 0, inst.cap_hyp, False, 0
    else:
        n = len(inst.stops)
        t0 = inst.t_loc if n else max(inst.t_loc, T_DEC)
        start, load0, cap, first_fixed = inst.loc, inst.onboard, inst.cap, inst.arrived and n > 0
    mp = mpoints(inst.max_walk)
    stops = []
    for q, s in enumerate(inst.stops[:n]):
        pre = None
        if s["kind"] == K_DROPOFF:
            for q2 in range(q):
                if inst.stops[q2]["req"] == s["req"] and inst.stops[q2]["kind"] == K_PICKUP:
                    pre = q2
        stops.append(RefStop(pickup=s["kind"] == K_PICKUP, pas=s["pas"], pre=pre, existing=True,
                             cands=[(s["node"], s["earliest"])], latest=s["latest"]))
    for j, r in enumerate(inst.trip):
        o, d = int(inst.origin[r]), int(inst.dest[r])
        lp = float(inst.latest_p[r])
        mo = [(int(mp.nodes[i]), T_DEC + float(mp.dist_m[i]) / WALK_SPEED) for i in range(mp.indptr[o], mp.indptr[o + 1])]
        mo = [(nd, ready) for nd, ready in mo if ready <= lp]
        md = [(int(mp.nodes[i]), -INF) for i in range(mp.indptr[d], mp.indptr[d + 1])]
        stops.append(RefStop(pickup=True, pas=int(inst.pas[r]), pre=None, existing=False, cands=mo, latest=lp, slot=j))
        stops.append(RefStop(pickup=False, pas=-int(inst.pas[r]), pre=len(stops) - 1, existing=False, cands=md,
                             latest=INF, slot=j, base=float(inst.time[r]) + inst.t_total))
    return t0, start, load0, cap, first_fixed, stops


def plan_duration(inst: Instance, t0: float, start: int) -> float:
    if inst.v < 0:
        return 0.0
    t, prev = t0, start
    for s in inst.stops:
        t = max(t + tt(prev, s["node"]), s["earliest"])
        prev = s["node"]
    return t - t0


def step(stop: RefStop, t: float, prev: int, node: int, ready: float, pick_node: dict):
    """Departure from ``node`` or None when the stop's constraint breaks."""
    a = t + tt(prev, node)
    dep = max(a, ready)
    if stop.pickup:
        return None if dep > stop.latest else dep
    if not stop.existing:
        return None if a > stop.base + tt(pick_node[stop.slot], node) else dep
    return None if a > stop.latest else dep


def brute_force(inst: Instance):
    """(min duration or inf, plan duration, one best route as [(stop index, node)])."""
    t0, start, load0, cap, first_fixed, stops = reference_stops(inst)
    m = len(stops)
    n_exist = sum(s.existing for s in stops)
    fixed_order = keep_order(inst)
    best = [INF, None]
    used = [False] * m
    route = []
    pick_node = {}

    def rec(t, prev, load):
        if len(route) == m:
            if t < best[0]:
                best[0], best[1] = t, list(route)
            return
        if t >= best[0]:
            return
        depth = len(route)
        for i, s in enumerate(stops):
            if used[i]:
                continue
            if first_fixed and (depth == 0) != (i == 0):
                continue
            if s.pre is not None and not used[s.pre]:
                continue
            if fixed_order and s.existing and i > 0 and not used[i - 1]:
                continue
            if load + s.pas > cap:
                continue
            used[i] = True
            for node, ready in s.cands:
                dep = step(s, t, prev, node, ready, pick_node)
                if dep is None:
                    continue
                if s.pickup and s.slot is not None:
                    pick_node[s.slot] = node
                route.append((i, node))
                rec(dep, node, load + s.pas)
                route.pop()
            used[i] = False

    assert n_exist == (len(inst.stops) if inst.v >= 0 else 0)
    rec(t0, start, load0)
    dur = best[0] - t0 if best[0] < INF else INF
    return dur, plan_duration(inst, t0, start), best[1]


def check_route(inst: Instance, order: list, nodes: list) -> float:
    """Re-simulate the route the kernel left in the workspace; raise on any violation; its duration."""
    t0, start, load0, cap, first_fixed, stops = reference_stops(inst)
    m = len(stops)
    assert sorted(order) == list(range(m)), f"not a permutation of the {m} stops: {order}"
    pos = {s: q for q, s in enumerate(order)}
    if first_fixed:
        assert order[0] == 0, "the held first stop moved"
    ex = [s for s in order if stops[s].existing]
    if keep_order(inst):
        assert ex == sorted(ex), f"insertion mode reordered the existing stops: {order}"
    t, prev, load, pick_node = t0, start, load0, {}
    for q, (i, node) in enumerate(zip(order, nodes)):
        s = stops[i]
        if s.pre is not None:
            assert pos[s.pre] < q, f"stop {i} before its pickup {s.pre}"
        load += s.pas
        assert 0 <= load <= cap, f"load {load} at position {q} outside [0, {cap}]"
        ready = dict(s.cands).get(node)
        assert ready is not None, f"stop {i} at node {node}, not one of its points {s.cands}"
        dep = step(s, t, prev, node, ready, pick_node)
        assert dep is not None, f"stop {i} at position {q} breaks its deadline"
        if s.pickup and s.slot is not None:
            pick_node[s.slot] = node
        t, prev = dep, node
    return t - t0


def compare(inst: Instance, *, exact: bool, stats: dict | None = None):
    dur, added, trunc, order, nodes = run_kernel(inst)
    ref, plan, ref_route = brute_force(inst)
    msg = f"kernel {dur} {order} {nodes}; brute {ref} {ref_route}; plan {plan}; {inst}"
    if currently_in_test_context():
        note(msg)
        event("brute force: " + ("feasible" if ref < INF else "infeasible"))
        event("kernel == brute force" if (dur == ref or abs(dur - ref) <= TOL) else "kernel != brute force")
    assert not trunc
    if ref == INF:
        assert dur == INF, f"kernel found {dur} where brute force finds no feasible route"
    if dur < INF:
        assert dur >= ref - TOL, f"kernel {dur} better than brute force {ref}"
        sim = check_route(inst, order, nodes)
        assert sim == pytest.approx(dur, abs=TOL)
        assert added == pytest.approx(dur - plan, abs=TOL)
    else:
        assert added == INF
    if exact:
        assert (dur == INF) == (ref == INF), f"kernel {dur}, brute force {ref}"
        if ref < INF:
            assert dur == pytest.approx(ref, abs=TOL)
    if stats is not None:
        stats["n"] = stats.get("n", 0) + 1
        stats["feasible"] = stats.get("feasible", 0) + (ref < INF)
        stats["equal"] = stats.get("equal", 0) + ((dur == ref) if ref == INF else abs(dur - ref) <= TOL)
        stats["missed"] = stats.get("missed", 0) + (dur == INF and ref < INF)
    return dur, ref


def near_binding_total(inst: Instance, seed: int) -> bool:
    """Set ``inst.t_total`` just around the value at which the loose-``T_total`` optimum stops being
    feasible (where a dropoff deadline that depends on the chosen pickup point binds). False when
    the instance is infeasible even with a loose ``T_total``."""
    inst.t_total = 1e6
    ref, _, route = brute_force(inst)
    if ref == INF:
        return False
    t0, start, _, _, _, stops = reference_stops(inst)
    t, prev, pick, need = t0, start, {}, 0.0
    for i, node in route:
        s = stops[i]
        a = t + tt(prev, node)
        if s.pickup and s.slot is not None:
            pick[s.slot] = node
        if not s.pickup and not s.existing:
            need = max(need, a - float(inst.time[inst.trip[s.slot]]) - tt(pick[s.slot], node))
        t, prev = max(a, dict(s.cands)[node]), node
    inst.t_total = need + float(np.random.default_rng(seed).uniform(-40.0, 5.0))
    return True


# ----------------------------------------------------------------------------------------------
# strategies


INSERTION = st.one_of(st.sampled_from([0, 1]), st.integers(2, 9))  # exhaustive, insertion, threshold


@st.composite
def shapes(draw, max_exist=4, max_k=3, max_m=8):
    n_exist = draw(st.integers(0, max_exist))
    k = draw(st.integers(1, max_k))
    while n_exist + 2 * k > max_m:
        k -= 1
    return {"n_exist": n_exist, "k": max(k, 1), "cap": draw(st.integers(2, 4)), "insertion": draw(INSERTION),
            "arrived": draw(st.booleans())}


SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow], "database": None}


# ----------------------------------------------------------------------------------------------
# 1. RP: exact


@pytest.mark.slow
@settings(max_examples=1500, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=10), seed=st.integers(0, 2**32 - 1), loose=st.booleans())
def test_rp_exact(sh, seed, loose):
    inst = make_instance(seed, **sh, max_walk=0.0, t_total=1e6 if loose else None)
    compare(inst, exact=True)


# ----------------------------------------------------------------------------------------------
# 2. RPMP with a non-binding T_total, tight latest pickups: exact


@pytest.mark.slow
@settings(max_examples=600, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=8), seed=st.integers(0, 2**32 - 1),
       max_walk=st.sampled_from([100.0, 170.0]))
def test_rpmp_loose_total_exact(sh, seed, max_walk):
    inst = make_instance(seed, **sh, max_walk=max_walk, t_total=1e6, tight_wait=True)
    compare(inst, exact=True)


# ----------------------------------------------------------------------------------------------
# 3. RPMP in general: never better than brute force, routes feasible


@pytest.mark.slow
@settings(max_examples=600, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=8), seed=st.integers(0, 2**32 - 1),
       max_walk=st.sampled_from([100.0, 170.0]), binding=st.booleans())
def test_rpmp_tight_total_sound(sh, seed, max_walk, binding):
    inst = make_instance(seed, **sh, max_walk=max_walk, t_total=None, tight_wait=True)
    if binding:
        near_binding_total(inst, seed)
    compare(inst, exact=False)


def test_rpmp_tight_total_equality_rate(capsys):
    """A fixed sweep: the same properties, plus how often the kernel equals the brute force
    (random tight ``T_total``, and ``T_total`` set just where the loose optimum breaks)."""
    lines = []
    for label, binding in (("random tight T_total", False), ("near-binding T_total", True)):
        stats: dict = {}
        rng = np.random.default_rng(2024)
        for i in range(300):
            sh = {"n_exist": int(rng.integers(0, 5)), "k": int(rng.integers(1, 3)), "cap": int(rng.integers(2, 5)),
                  "insertion": int(rng.choice([0, 1, 4, 6])), "arrived": bool(rng.integers(2))}
            inst = make_instance(10_000 + i, **sh, max_walk=float(rng.choice([100.0, 170.0])), t_total=None,
                                 tight_wait=True)
            if binding and not near_binding_total(inst, i):
                continue
            compare(inst, exact=False, stats=stats)
        lines.append(f"{label}: kernel == brute force in {stats['equal']}/{stats['n']} instances "
                     f"({stats['feasible']} feasible by brute force; kernel found no route in {stats['missed']} "
                     f"of those)")
        assert stats["feasible"] >= 0.3 * stats["n"]  # the sweep exercises feasible cases
    with capsys.disabled():
        print("\n[test_ilp_travel] RPMP " + "\n[test_ilp_travel] RPMP ".join(lines))


# ----------------------------------------------------------------------------------------------
# 4. the hypothetical vehicle


@settings(max_examples=300, **SETTINGS)
@given(k=st.integers(1, 3), cap=st.integers(1, 4), seed=st.integers(0, 2**32 - 1),
       rpmp=st.booleans(), insertion=INSERTION)
def test_hypothetical_vehicle(k, cap, seed, rpmp, insertion):
    if rpmp:
        k = min(k, 2)
    inst = make_instance(seed, n_exist=0, k=k, cap=max(cap, 2), insertion=insertion, arrived=False,
                         max_walk=170.0 if rpmp else 0.0, t_total=1e6 if rpmp else None, hyp=True)
    inst.cap_hyp = cap
    dur, _ = compare(inst, exact=True)
    _, added, _, order, nodes = run_kernel(inst)
    assert added == dur  # no current plan
    if dur < INF:  # it starts at the given node at t_dec: re-simulated from there
        assert check_route(inst, order, nodes) == pytest.approx(dur, abs=TOL)
    if cap == 1 and k >= 2 and dur < INF:  # one rider at a time
        assert all(order[q + 1] == order[q] + 1 for q in range(0, len(order), 2))


def test_hypothetical_vehicle_simple():
    """One request, no walking: pickup at the origin at t_dec, then drive to the destination."""
    inst = make_instance(7, n_exist=0, k=1, cap=2, insertion=False, arrived=False, max_walk=0.0, t_total=1e6,
                         hyp=True)
    r = inst.trip[0]
    inst.latest_p[r] = T_DEC + 1e4
    inst.start = int(inst.origin[r])
    dur, added, trunc, order, nodes = run_kernel(inst)
    assert not trunc and order == [0, 1] and nodes == [int(inst.origin[r]), int(inst.dest[r])]
    assert dur == pytest.approx(tt(int(inst.origin[r]), int(inst.dest[r])), abs=TOL) and added == dur


# ----------------------------------------------------------------------------------------------
# 5. the budget


def budget_checks(inst: Instance, exact: bool):
    full, _, full_trunc, _, _ = run_kernel(inst)
    assert not full_trunc
    ref, _, _ = brute_force(inst)
    # budget 1: inf or a feasible route; flagged when the search was cut
    d1, _, t1, order, nodes = run_kernel(inst, budget=1)
    if d1 < INF:
        assert check_route(inst, order, nodes) == pytest.approx(d1, abs=TOL)
        assert d1 >= ref - TOL
    if d1 != full:
        assert t1, f"budget 1 gave {d1} (full search {full}) without reporting truncation"
    # the smallest budget that completes the search: every smaller one is flagged, every larger one not
    b = 1
    results = {}
    while True:
        d, _, tr, order, nodes = run_kernel(inst, budget=b)
        results[b] = (d, tr)
        if d < INF:
            assert check_route(inst, order, nodes) == pytest.approx(d, abs=TOL)
            assert d >= ref - TOL
            assert d >= full - TOL  # the full search passes through the same states first
        if not tr:
            assert d == full, f"budget {b}: {d} without truncation, full search {full}"
            break
        b += 1
        assert b < 100_000
    for bb in (b + 1, 2 * b, b + 1000):
        d, _, tr, _, _ = run_kernel(inst, budget=bb)
        assert not tr and d == full
    for bb in range(1, b):
        assert results[bb][1], f"budget {bb} < {b} not flagged"
    if b > 1:
        assert t1
    return b


@pytest.mark.slow
@settings(max_examples=150, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=8), seed=st.integers(0, 2**32 - 1), rpmp=st.booleans())
def test_budget(sh, seed, rpmp):
    inst = make_instance(seed, **sh, max_walk=170.0 if rpmp else 0.0, t_total=None if rpmp else 1e6)
    budget_checks(inst, exact=not rpmp)


def test_budget_one_is_cut():
    """A roomy instance needs more than one expansion: budget 1 returns inf, flagged."""
    inst = make_instance(3, n_exist=0, k=2, cap=4, insertion=False, arrived=False, max_walk=0.0, t_total=1e6)
    for r in inst.trip:
        inst.latest_p[r] = T_DEC + 1e4
    d, added, tr, _, _ = run_kernel(inst, budget=1)
    assert tr and d == INF and added == INF
    full, _, tr_full, _, _ = run_kernel(inst)
    assert not tr_full and full < INF


@settings(max_examples=400, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=8), seed=st.integers(0, 2**32 - 1),
       max_walk=st.sampled_from([0.0, 100.0, 170.0]), tight=st.booleans(), budget=st.sampled_from([1, 3, 10, BIG_BUDGET]),
       hyp=st.booleans())
def test_trip_feasible_is_trip_route_finding_a_route(sh, seed, max_walk, tight, budget, hyp):
    """The RR graph's feasibility test stops at the first route: the same answer as the full search,
    meeting points, binding T_total, small budgets and the RR graph's hypothetical vehicle included."""
    from starsplus.dispatch.ilp.travel import trip_feasible

    if hyp:  # the RR graph's: an empty vehicle at an origin
        sh = {**sh, "n_exist": 0, "k": min(sh["k"], 2), "arrived": False}
    inst = make_instance(seed, **sh, max_walk=max_walk, t_total=None if tight else 1e6, tight_wait=tight, hyp=hyp)
    args = kernel_args(inst, budget=budget)
    dur, _, _ = trip_route(*args)
    assert trip_feasible(*args) == (dur < INF)


# ----------------------------------------------------------------------------------------------
# edge cases of the stop table


@settings(max_examples=100, **SETTINGS)
@given(k=st.integers(1, 3), seed=st.integers(0, 2**32 - 1), arrived=st.booleans())
def test_roaming_vehicle_is_empty(k, seed, arrived):
    """A rebalancing trip as the only stop is dropped: the vehicle is empty, leaves at max(t_loc, t_dec)."""
    from starsplus.model.fleet import K_ROAM

    inst = make_instance(seed, n_exist=0, k=k, cap=4, insertion=0, arrived=False, max_walk=0.0, t_total=None)
    ref, plan, _ = brute_force(inst)
    assert plan == 0.0
    fa = fleet_arrays(inst)
    fa.n_stops[inst.v], fa.arrived[inst.v], fa.s_node[inst.v, 0], fa.s_kind[inst.v, 0] = 1, int(arrived), 0, K_ROAM
    dur, added, trunc = trip_route(*kernel_args(inst, fa, k=k, insertion=0))
    assert not trunc
    assert (dur == INF) == (ref == INF)
    if ref < INF:
        assert dur == pytest.approx(ref, abs=TOL) and added == pytest.approx(dur, abs=TOL)


def test_table_overflow_and_foreign_stops():
    """A stop table larger than the workspace, or a stop kind the ILP does not reorder: no route."""
    inst = make_instance(5, n_exist=2, k=2, cap=4, insertion=0, arrived=False, max_walk=0.0, t_total=1e6)
    small = workspace(2, 1, 1)  # room for 2 + 2 * 1 stops
    assert trip_route(*kernel_args(inst, k=2, ws=small)) == (INF, INF, False)
    inst1 = replace(inst, trip=inst.trip[:1])
    ref, _, _ = brute_force(inst1)
    dur, _, _ = trip_route(*kernel_args(inst1, k=1, ws=small))
    assert (dur == INF) == (ref == INF) and (ref == INF or dur == pytest.approx(ref, abs=TOL))
    fa = fleet_arrays(inst)
    fa.s_kind[inst.v, 1] = 6  # neither a pickup nor a dropoff (e.g. a waypoint)
    assert trip_route(*kernel_args(inst, fa, k=1)) == (INF, INF, False)


def test_route_longer_than_the_stop_slots_is_refused():
    """A route must fit the vehicle's stop slots (dispatch.max_stops): writing a longer one would
    run into the next vehicle's row of the fleet arrays."""
    import numpy as np

    from starsplus.dispatch.ilp.bundles import Requests, TravelRules
    from starsplus.dispatch.ilp.travel import trip_route, workspace
    from starsplus.dispatch.plans import Stops
    from starsplus.dispatch.meeting import Points
    from starsplus.inputs.synthetic import manhattan_grid
    from starsplus.oracle.matrix import compute_matrices
    from starsplus.oracle.walking import meeting_points

    net = manhattan_grid(5, 5)
    time_to, _ = compute_matrices(net)
    mp = meeting_points(net, 0, use_cache=False)
    for slots, expect_route in ((3, False), (4, True)):  # an empty vehicle, a trip of two: 4 stops
        z = np.zeros((1, slots))
        zi = np.zeros((1, slots), np.int32)
        plans = Stops(np.array([4], np.int32), np.array([0], np.int32), np.zeros(1), np.zeros(1, np.int32),
                      np.zeros(1, np.int32), np.zeros(1, np.int8), zi, np.zeros((1, slots), np.int8), zi, zi, z, z)
        requests = Requests(np.array([3, 7], np.int32), np.array([12, 20], np.int32), np.ones(2, np.int32),
                            np.full(2, 1e6), np.zeros(2), np.full(2, np.nan))
        args = (plans, 0, np.array([0, 1]), 2, requests, Points(mp.indptr, mp.nodes, mp.dist_m), time_to,
                TravelRules(5.0, 1e6, 1.4, 10**6), 0, workspace(8, 2, 1))
        dur, _, _ = trip_route(*args)
        assert (dur < math.inf) == expect_route


# ----------------------------------------------------------------------------------------------
# ilp.cost = "delay": the same route, costed by its riders' delay


def route_delay_ref(inst: Instance, order: list, nodes: list) -> tuple[float, float]:
    """(the riders' delay along the route, along the vehicle's current plan), s: per dropoff its
    arrival minus the earliest arrival, request time + direct time for a new rider, ``latest -
    T_total`` for an existing one."""
    t0, start, _, _, _, stops = reference_stops(inst)

    def replay(seq):
        t, prev, pick, delay = t0, start, {}, 0.0
        for i, node in seq:
            s = stops[i]
            a = t + tt(prev, node)
            t = max(a, dict(s.cands)[node])
            if s.pickup and s.slot is not None:
                pick[s.slot] = node
            elif not s.pickup:
                delay += a - ((s.base - inst.t_total + tt(pick[s.slot], node)) if s.slot is not None
                              else (s.latest - inst.t_total))
            prev = node
        return delay

    n = len(inst.stops) if inst.v >= 0 else 0
    return replay(zip(order, nodes)), replay((q, stops[q].cands[0][0]) for q in range(n))


@settings(max_examples=300, **SETTINGS)
@given(sh=shapes(max_exist=4, max_k=3, max_m=8), seed=st.integers(0, 2**32 - 1),
       max_walk=st.sampled_from([0.0, 150.0]))
def test_delay_cost_is_the_riders_delay_along_the_same_route(sh, seed, max_walk):
    """With ``delay_cost`` the route found is the duration search's, and it costs the sum of its
    riders' delays; ``added`` is that less the current plan's, which
    :func:`~starsplus.dispatch.ilp.reassign.plan_costs` computes the same from the fleet's lists."""
    from starsplus.dispatch.ilp.reassign import plan_costs

    inst = make_instance(seed, **sh, max_walk=max_walk, t_total=None)
    dur, _, _, order, nodes = run_kernel(inst)
    ws = ws_for(inst.max_walk)
    args = list(kernel_args(inst, ws=ws))
    args[7] = args[7]._replace(delay_cost=True)
    cost, added, _ = trip_route(*args)
    if dur == INF:
        assert cost == INF and added == INF
        return
    m = len(order)
    assert [int(x) for x in ws.route.order[:m]] == order
    assert [int(ws.table.point_node[c]) for c in ws.route.point[:m]] == nodes
    ref, plan = route_delay_ref(inst, order, nodes)
    assert cost == pytest.approx(ref, abs=TOL)
    assert added == pytest.approx(ref - plan, abs=TOL)
    if inst.v >= 0:
        out = np.empty(1)
        plan_costs(args[0], np.array([inst.v], np.int64), T_DEC, network()[1], inst.t_total, out)
        assert out[0] == pytest.approx(plan, abs=TOL)

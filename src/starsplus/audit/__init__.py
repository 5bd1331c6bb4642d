"""Independent audit of a run directory: re-check every constraint from the files alone.

The audit reads only the run directory (``requests``, ``stops``, ``vehicles``, ``nodes``,
``edges``, ``metrics.json``, ``run.json``) and recomputes every shortest path itself with
``scipy.sparse.csgraph.dijkstra`` on ``edges.parquet``. It deliberately imports nothing of the
simulator (fleet, insertion, dispatch, simulate, oracle, output): a bug there cannot hide itself.

Checks (each one :class:`Check`, in this order):

0. ``files as written``: every file ``run.json`` lists (its ``files`` manifest) is there with the
   sha256 the run wrote: the folder holds one complete run, not a mix of two.
1. ``accounting``: one row per request (``run.json`` demand and ``metrics.json`` agree), unique
   ids, valid status, a reject reason exactly for rejected rows, served rows carry their vehicle,
   nodes and times and rejected rows carry none.
2. ``time windows``: boarding after the request, wait <= T_wait, direct time = the audit's own
   shortest time between the pickup and dropoff nodes (origin and destination when rejected),
   in-vehicle time >= direct time, total delay <= T_total (and extra <= T_extra
   when configured), and the ``wait_s``/``extra_s``/``total_delay_s`` columns agree with the times.
3. ``walking``: walks <= D_w; RP (D_w = 0): pickup/dropoff at origin/destination with no walk;
   RPMP: each walk is the shortest distance on the undirected network; and no vehicle leaves a
   pickup before the rider can have walked there.
4. ``stops vs requests``: each served request has exactly one pickup and one dropoff row, on its
   vehicle, at its nodes, in order, at its times, with +/- its passengers; no passenger rows for
   rejected or unknown requests.
5. ``route continuity``: each vehicle starts at its initial node at time 0, ``seq`` is 0..n-1,
   times never go back, and every leg takes exactly the shortest travel time.
6. ``capacity``: occupancy along each route stays within 0..capacity and ends at 0.
7. ``distances``: ``vehicles.parquet`` distances (total, occupied, empty, rebalancing, passenger),
   hold time and served counts match the routes (lengths along shortest-time paths).
8. ``metrics``: ``metrics.json`` counts, service rate and mean delays match the requests table.

Tolerances: times 1e-3 s + 1e-6 relative (the simulator's matrix is float32), constraint limits
1e-6 s (wait) and 1e-3 s (delays), distances 0.5 % or 1 m. Each kind of violation is listed at
most :data:`MAX_LISTED` times per check; the rest are counted in :attr:`Check.not_listed`.

The entry point is :func:`starsplus.audit.runner.audit_run`; the check names and the report types live in
:mod:`starsplus.audit.report`, the tolerances in :mod:`starsplus.audit.compare`, the columns read in
:mod:`starsplus.audit.read`.
"""

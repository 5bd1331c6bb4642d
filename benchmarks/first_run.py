"""The first run of a fresh install: wall time, compile time and the kernels that take it.

Runs ``starsplus run --no-progress`` on a scenario (default: the embedded one) in a new process
with empty numba and oracle caches, then once more warm, and prints the wall times, the seconds
spent compiling in the main process, the number of compilations and the ``--top`` kernels by
self time (numba's ``numba:compile`` events; a helper process's compilations are not seen here,
only their effect on the wall time). Compare two versions side by side by pointing PYTHONPATH at
snapshot trees (``git archive REV | tar -x -C /tmp/rev``)::

    PYTHONPATH=/tmp/base/src python benchmarks/first_run.py
    PYTHONPATH=src python benchmarks/first_run.py
    PYTHONPATH=src STARSPLUS_COMPILE_AHEAD=0 python benchmarks/first_run.py

Usage: python benchmarks/first_run.py [--top N] [-- run arguments ...]
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time

CHILD = """
import json, sys, time
from collections import defaultdict
from numba.core import event
self_s, stack, n = defaultdict(float), [], [0]

class Profile(event.Listener):
    def on_start(self, ev):
        now = time.perf_counter()
        if stack:
            stack[-1][1] += now - stack[-1][2]  # the parent's own time so far
        name = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__qualname__", "?")
        stack.append([name, 0.0, now])
        n[0] += 1

    def on_end(self, ev):
        now = time.perf_counter()
        name, own, t = stack.pop()
        self_s[name] += own + now - t
        if stack:
            stack[-1][2] = now

event.register("numba:compile", Profile())
import atexit
from starsplus.cli import main
# main() leaves with os._exit after the exit handlers: the profile is one of them
atexit.register(lambda: print("PROFILE " + json.dumps({"n": n[0], "self_s": self_s}), file=sys.stderr))
sys.argv = ["starsplus", "run", "--no-progress", *sys.argv[1:]]
main()
"""


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "?"


def _once(args: list[str], tmp: str, out: str) -> tuple[float, dict]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["STARSPLUS_CACHE"] = tmp
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, "--out", out, *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        sys.exit(proc.stderr[-3000:])
    line = next(x for x in proc.stderr.splitlines() if x.startswith("PROFILE "))
    return wall, json.loads(line.split(" ", 1)[1])


def main() -> None:
    argv = sys.argv[1:]
    top = 12
    if "--top" in argv:
        i = argv.index("--top")
        top = int(argv[i + 1])
        del argv[i:i + 2]
    if argv[:1] == ["--"]:
        argv = argv[1:]
    with tempfile.TemporaryDirectory() as tmp:
        cold, prof = _once(argv, os.path.join(tmp, "cache"), os.path.join(tmp, "cold"))
        warm, _ = _once(argv, os.path.join(tmp, "cache"), os.path.join(tmp, "warm"))
    spent = sum(prof["self_s"].values())
    print(f"CPU: {_cpu()}, {os.cpu_count()} cores; STARSPLUS_COMPILE_AHEAD={os.environ.get('STARSPLUS_COMPILE_AHEAD', '1')}")
    print(f"first run {cold:.1f} s wall, compiling {spent:.1f} s in the main process ({prof['n']} compilations); "
          f"warm run {warm:.1f} s")
    for name, s in sorted(prof["self_s"].items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {s:6.2f} s  {name}")


if __name__ == "__main__":
    main()

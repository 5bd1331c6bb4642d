"""Run a ``starsplus`` command so that Linux ``perf`` names the numba kernels it samples.

numba's machine code lives in anonymous memory, so ``perf report`` shows bare addresses for it.
This runs the CLI in-process and, at exit, writes ``/tmp/perf-<pid>.map`` (perf's map of JIT
code): every compiled function of the package's kernels, named ``kernel/module.function`` (the
kernel whose library holds the code, then the function: a helper that numba linked into a kernel
appears under that kernel), and numba's ``NRT_incref`` / ``NRT_decref`` (reference counting).
Functions are found in the final LLVM module of each kernel, which numba keeps only for kernels
compiled in this process: run with an empty ``NUMBA_CACHE_DIR`` (and ``STARSPLUS_COMPILE_AHEAD=0``)
for helper-level names; with cached kernels only the kernels' entry points are named.

Usage::

    NUMBA_CACHE_DIR=$(mktemp -d) STARSPLUS_COMPILE_AHEAD=0 perf record -F 999 -g -o perf.data -- \\
        python benchmarks/perf_map.py run manhattan_sunday --out /tmp/run --no-progress \\
        --set constraints.max_walk_m=400
    perf report -i perf.data --no-children --sort sym -g none

The compilation is in the profile too (LLVM's and Python's frames); the kernels' rows are the run.
"""

from __future__ import annotations

import atexit
import os
import sys


def _demangle(name: str) -> str:
    """``module.function`` of numba's Itanium-style mangled name (``_ZN9starsplus8dispatch...``)."""
    if not name.startswith("_ZN"):
        return name[:60]
    i, parts = 3, []
    while i < len(name) and name[i].isdigit():
        j = i
        while name[j].isdigit():
            j += 1
        n = int(name[i:j])
        parts.append(name[j:j + n])
        i = j + n
        if i < len(name) and name[i] == "B":  # numba's ABI tag follows the name
            break
    return ".".join(parts[-2:])


def _functions(cres) -> list[str]:
    """The names of the functions defined in a compiled kernel's library (its entry point at least)."""
    names = [cres.fndesc.llvm_func_name]
    try:
        names += [f.name for f in cres.library._final_module.functions if not f.is_declaration]
    except Exception:  # a kernel loaded from the cache keeps no module
        pass
    return names


def write_map() -> None:
    from numba.core.registry import CPUDispatcher
    from numba.core.runtime.nrt import rtsys

    named: dict[int, str] = {}
    seen: set[int] = set()
    for mod_name, mod in list(sys.modules.items()):
        if not mod_name.startswith("starsplus") or mod is None:
            continue
        for attr, obj in list(vars(mod).items()):
            if not isinstance(obj, CPUDispatcher) or id(obj) in seen:
                continue
            seen.add(id(obj))
            for cres in obj.overloads.values():
                for fn in _functions(cres):
                    try:
                        address = cres.library.get_pointer_to_function(fn)
                    except Exception:
                        continue
                    if address:
                        named[address] = f"{attr}/{_demangle(fn)}"
    for fn in ("NRT_incref", "NRT_decref"):
        named[rtsys.library.get_pointer_to_function(fn)] = fn
    rows = sorted(named.items())
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        for k, (address, name) in enumerate(rows):  # each function runs up to the next one
            size = min(rows[k + 1][0] - address, 1 << 20) if k + 1 < len(rows) else 1 << 16
            fh.write(f"{address:x} {size:x} {name}\n")
    print(f"perf map: {len(rows)} functions in /tmp/perf-{os.getpid()}.map", file=sys.stderr)


def main() -> None:
    atexit.register(write_map)
    sys.argv = ["starsplus", *sys.argv[1:]]
    from starsplus.cli import main as cli

    cli()


if __name__ == "__main__":
    main()

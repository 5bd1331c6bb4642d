#!/usr/bin/env bash
# Behaviour and speed of a refactor, before and after, on one machine in one session.
#   benchmarks/before_after.sh REV [OUT]
# Checks out REV in a git worktree, runs five scenarios with each version (the default scenario, the
# real Sunday RP, RPMP 400 m, WSTaRS+, and 00:00-01:00 of the ILP with the LP rebalancer), lists the
# sha256 of every output file (benchmarks/output_hashes.py, timings aside) and diffs the listings,
# then runs benchmarks/bench_core.py twice for each version, interleaved. Uses the project's .venv;
# each version gets its own cache folder. REV must have the same scenario names (after 32815ff the
# example scenarios are built in; before it pass SUNDAY=examples/manhattan_sunday.toml for REV).
# SETS adds --set options to every run (SETS="--set fleet.size=10000"); NO_ILP=1 leaves the ILP hour
# out; HASH_FLAGS go to output_hashes.py (default --ignore-version; add --ignore-search for a faster
# search that must make the same assignments).
set -euo pipefail
cd "$(dirname "$0")/.."
REV=$1; OUT=${2:-/tmp/before_after}; PY=$PWD/.venv/bin/python
OLD_SUNDAY=${SUNDAY:-manhattan_sunday}; SETS=${SETS:-}; HASH_FLAGS=${HASH_FLAGS:---ignore-version}
rm -rf "$OUT"; mkdir -p "$OUT"; git worktree add -f -q "$OUT/old" "$REV"
trap 'git worktree remove --force "$OUT/old"' EXIT  # also when a diff or a run fails
runs() {  # runs SRC SUNDAY DEST CACHE
  local S="env PYTHONPATH=$1 STARSPLUS_CACHE=$4 $PY -m starsplus.cli run --no-progress $SETS"
  $S --out "$3/default" >/dev/null
  $S "$2" --out "$3/rp" >/dev/null
  $S "$2" --set constraints.max_walk_m=400 --out "$3/rpmp400" >/dev/null
  $S "$2" --set dispatch.strategy=wstars+ --out "$3/wstars" >/dev/null
  [ -n "${NO_ILP:-}" ] && return
  $S "$2" --set dispatch.strategy=ilp --set rebalance.strategy=lp --set demand.start=00:00 \
     --set demand.end=01:00 --out "$3/ilp1h" >/dev/null
}
(cd "$OUT/old" && runs "$OUT/old/src" "$OLD_SUNDAY" "$OUT/runs-before" "$OUT/cache-before")
runs "$PWD/src" manhattan_sunday "$OUT/runs-after" "$OUT/cache-after"
$PY benchmarks/output_hashes.py "$OUT/runs-before" $HASH_FLAGS > "$OUT/before.txt"
$PY benchmarks/output_hashes.py "$OUT/runs-after" $HASH_FLAGS > "$OUT/after.txt"
diff "$OUT/before.txt" "$OUT/after.txt" && echo "outputs: identical ($(wc -l < "$OUT/after.txt") files)"
for round in 1 2; do
  echo "== before ($REV), round $round"
  (cd "$OUT/old" && PYTHONPATH="$OUT/old/src" STARSPLUS_CACHE="$OUT/cache-before" $PY benchmarks/bench_core.py --repeat 3 | sed -n 1,6p)
  echo "== after (working tree), round $round"
  STARSPLUS_CACHE="$OUT/cache-after" $PY benchmarks/bench_core.py --repeat 3 | sed -n 1,6p
done

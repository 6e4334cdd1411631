#!/usr/bin/env bash
# The eighteenth/nineteenth sessions' level-3 routes at mu_c = 2e3 (docs/symmetry_breaking.md).
# Usage: docs/fig3_v18/runs.sh RUNS_DIR [a|v|all]   (from the checkout; resumable: a run
# whose summary.json exists is skipped). 'a': the v = 0.7 routes, 'v': the a = 1.6 ones (the two
# can go on the two cores at once after G3 exists; 'all' runs them one after the other).
# Then: python docs/fig3_v18/plot_branches.py RUNS_DIR docs/fig3_v18/branches.png
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT=${1:?usage: runs.sh RUNS_DIR [a|v|all]}
WHICH=${2:-all}
PY=${PY:-$ROOT/.venv/bin/python}   # PY and PYTHONPATH may point at a worktree
FM() { "$PY" -m fenics_membrane.cli "$@"; }
COMMON=(--contact --remesh 12 --stiffness 2e3 --max-steps 3000 --quiet --no-picture)
mkdir -p "$OUT/L3"
done_() { [ -f "$OUT/$1/summary.json" ]; }
grow() {   # grow A V NAME: the growth protocol from the sphere (round dimple seed, level 3)
  done_ "$3" || FM run --area "$1" --volume "$2" --level 3 "${COMMON[@]}" --out "$OUT/$3" > "$OUT/$3.out" 2>&1 || true; }
step() {   # step A V FROM NAME: continuation from a neighbouring state, 5e-4 in a or v per ramp step
  done_ "$4" || FM run --area "$1" --volume "$2" --mesh "$OUT/$3/shape.vtu" --keep-size --ramp-steps 40 \
      "${COMMON[@]}" --out "$OUT/$4" > "$OUT/$4.out" 2>&1 || true; }

if [ "$WHICH" != v ]; then
  grow 1.6 0.7 G3
  for a in 1.5 1.52 1.54 1.56 1.58; do grow $a 0.7 L3/ga$a; done
  prev=G3; for a in 1.58 1.56 1.54 1.52 1.5; do step $a 0.7 $prev L3/da$a; prev=L3/da$a; done
  step 1.58 0.7 L3/ga1.56 L3/ua1.58; step 1.6 0.7 L3/ua1.58 L3/ua1.6
fi
if [ "$WHICH" != a ]; then
  for v in 0.6 0.62 0.64 0.66 0.68; do grow 1.6 $v L3/gv$v; done
  while ! done_ G3; do sleep 30; done   # grown by the 'a' part
  prev=G3; for v in 0.68 0.66 0.64 0.62 0.6; do step 1.6 $v $prev L3/dv$v; prev=L3/dv$v; done
fi

#!/bin/bash
# The symmetry-breaking bifurcation near (1.6, 0.7) at μ_c = 2e3, levels 3 and 4 (docs/stability.md,
# "Twentieth session"). Usage: docs/fig_v20/runs.sh RUNS, with RUNS/L3 and RUNS/G3 from
# docs/fig3_v18/runs.sh RUNS. Writes RUNS/L3/ca*, RUNS/L4/* and, beside each run, RUN.hessian.json;
# then: python docs/fig_v20/plot_bifurcation.py RUNS bifurcation.png
# ≈ 3 h on 2 cores, one run at a time (the level-4 refinement of G3 alone 46 min).
set -e
R=${1:?usage: runs.sh RUNS}
F=${F:-.venv/bin/fenics-membrane}
PY=${PY:-.venv/bin/python}
M="--contact --remesh 12 --stiffness 2e3"
mkdir -p $R/L4
run() { out=${@: -1}; [ -f $out/summary.json ] || $F run "$@"; }
# level 3, axisymmetric branch continued up in a from the growth state ga1.56
for a in 1.57 1.58; do
  run --area $a --volume 0.7 --mesh $R/L3/ga1.56/shape.vtu --keep-size --ramp-steps 40 $M --max-steps 3000 --out $R/L3/ca$a
done
# level 4, axisymmetric branch: the level-3 growth state refined once, then continued
run --area 1.56 --volume 0.7 --mesh $R/L3/ga1.56/shape.vtu --refine 1 --ramp-steps 10 $M --max-steps 5000 --out $R/L4/ga1.56
for a in 1.58 1.54; do
  run --area $a --volume 0.7 --mesh $R/L4/ga1.56/shape.vtu --keep-size --ramp-steps 40 $M --max-steps 3000 --out $R/L4/ga$a
done
run --area 1.6 --volume 0.64 --mesh $R/L4/ga1.58/shape.vtu --keep-size --ramp-steps 40 $M --max-steps 3000 --out $R/L4/gv0.64
run --area 1.6 --volume 0.6 --mesh $R/L4/ga1.58/shape.vtu --keep-size --ramp-steps 40 $M --max-steps 3000 --out $R/L4/gv0.6
# level 4, ellipsoid-like branch: G3 (1.6, 0.7) refined once (G4), then continued down in a and in v
run --area 1.6 --volume 0.7 --mesh $R/G3/shape.vtu --refine 1 --ramp-steps 10 $M --max-steps 5000 --out $R/L4/G4
run --area 1.59 --volume 0.7 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 20 $M --max-steps 4000 --out $R/L4/E1.59
# (the twentieth session ran E1.58 from G4's step-3450 frame, before G4 had converged, with --contact-h 0.0747782)
run --area 1.58 --volume 0.7 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 40 $M --max-steps 4000 --out $R/L4/E1.58
printf '[stepper]\nstart_phase = "normal"\n' > $R/normal_start.toml
run --area 1.58 --volume 0.7 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 20 $M --max-steps 4000 \
    --config $R/normal_start.toml --out $R/L4/En1.58
run --area 1.595 --volume 0.7 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 10 $M --max-steps 4000 --out $R/L4/E1.595
run --area 1.595 --volume 0.7 --mesh $R/L4/E1.59/shape.vtu --keep-size --ramp-steps 10 $M --max-steps 3000 --out $R/L4/A1.595
run --area 1.6 --volume 0.68 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 20 $M --max-steps 4000 --out $R/L4/Ev0.68
run --area 1.6 --volume 0.69 --mesh $R/L4/G4/shape.vtu --keep-size --ramp-steps 10 $M --max-steps 3000 --out $R/L4/Ev0.69
run --area 1.6 --volume 0.69 --mesh $R/L4/Ev0.68/shape.vtu --keep-size --ramp-steps 10 $M --max-steps 3000 --out $R/L4/Av0.69
# the normal Hessian of every state (level 3: ≈ 20 s, level 4: ≈ 75 s each)
for d in $R/L3/ga1.5 $R/L3/ga1.52 $R/L3/ga1.54 $R/L3/ga1.56 $R/L3/ca1.57 $R/L3/ca1.58 $R/L3/da1.54 $R/L3/da1.56 \
         $R/L3/da1.58 $R/G3 $R/L4/*/; do
  d=${d%/}; [ -f $d.hessian.json ] || $PY -m validation.hessian $d --json $d.hessian.json
done

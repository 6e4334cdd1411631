"""Is the FEM's error bar honest? Uniform levels only; the logic is ``compare/accuracy.py``.

    python -m validation.compare.error_bars --cases free 1.2,0.8 --levels 3 4 --out DIR

The uniform part of ``python -m validation report --accuracy`` at chosen levels: each case
runs with ``output.error_bar`` and is compared with ``axisym/results.json``. Writes
``DIR/error_bars.csv`` and ``DIR/error_bars.md`` (case, mesh, vertices, seconds, e_b, true
error, estimate, the same for e_total, honest). Resumable: a run whose summary.json exists is
read. Exit status 1 if an estimate is below its true error.
"""

from __future__ import annotations

import argparse
import csv
import os
import pathlib

from .accuracy import CASES, COLUMNS, Mesh, all_honest, build, markdown


def main(argv=None, prog: str = "python -m validation.compare.error_bars", parser_class=None):
    """Run (or read) the cases and write the two tables; exit 1 if an estimate is not honest."""
    ap = (parser_class or argparse.ArgumentParser)(prog=prog, description=__doc__)
    ap.add_argument("--cases", nargs="+", default=CASES, help="free or a,v")
    ap.add_argument("--levels", nargs="+", type=int, default=[3, 4])
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    rows = build(args.out, cases=args.cases, meshes=[Mesh(level) for level in args.levels])
    with open(os.path.join(args.out, "error_bars.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    text = "# Error bars against the axisymmetric reference\n\n" + markdown(rows)
    pathlib.Path(args.out, "error_bars.md").write_text(text)
    print(text, end="")
    return 0 if all_honest(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())

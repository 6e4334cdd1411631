"""Second variation of the discrete model at a run's final state (a diagnostic of stability).

    python -m validation.hessian RUN_DIR [--full] [--json OUT.json]

L = E_h + P (container, self-contact, hinge: the run's own penalty terms) + λ_A A + λ_V V, with
the multipliers fitted to the normal force (the run's stationarity). By central differences
(step 1e-6) of the exact gradients:

* the **normal Hessian** H_ij = ω_i·∂²L/∂x_i∂x_j·ω_j (normal coordinates x + ψω), restricted
  to ψ that keep A and V to first order and M-orthogonal to the normal parts of the rigid
  motions (rotations about the container's centre, also translations for a free vesicle), in
  the lumped mass metric: H v = μ M v. Its lowest μ is the stability of the shape if the
  tangential force vanished;
* with ``--full``, the **full Hessian** (3N coordinates, A and V kept): the number of negative
  eigenvalues and how much of each mode is normal. The tangential force δE_h·t of the lumped
  energy does not vanish at a converged state (only F·ω does), and the negative directions show
  where E_h can be lowered by moving vertices along the surface (docs/stability.md).

Cost: 2N (normal) or 6N (full) gradient evaluations and a dense eigenproblem: level 3 (≈ 640
vertices) takes seconds; level 4 (≈ 2600) the normal Hessian a minute, the full one is not
practical (dense 7800²).
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import scipy.linalg as sl

RIGID_TOL = 1e-10


def _setup(run_dir: str):
    """The run's final mesh, its model and penalty terms (``simulation.penalty_terms``)."""
    from fenics_membrane.io import read_checkpoint
    from fenics_membrane.mesh import MembraneMesh
    from fenics_membrane.model import DiscreteModel
    from fenics_membrane.params import RunParams
    from fenics_membrane.simulation import penalty_terms
    x, cells, state, params = read_checkpoint(run_dir)
    p = RunParams.from_dict(params)
    mesh = MembraneMesh(x, cells)
    _, penalties = penalty_terms(p, state["contact_h"])
    return mesh.x0.copy(), mesh.cells, DiscreteModel(mesh), penalties, p


def second_variation(run_dir: str, full: bool = False, n_modes: int = 8) -> dict:
    """The module docstring's eigenvalues at the final state of ``run_dir``."""
    from fenics_membrane import surface
    x, cells, model, penalties, p = _setup(run_dir)
    n = len(x)

    def parts(y):
        g = model.bending_gradient(y, model.curvature(y)) + sum(t.gradient(y, cells) for t in penalties)
        return g, surface.area_gradient(y, cells), surface.volume_gradient(y, cells)

    G, dA, dV = parts(x)
    w, m = surface.vertex_normals(x, cells), surface.lumped_masses(x, cells)
    normal = lambda f: np.einsum("ij,ij->i", f, w)
    cons = [dA] + ([dV] if p.target.v is not None else [])
    B = np.stack([normal(c) for c in cons], 1)
    lam = np.linalg.lstsq(B / np.sqrt(m)[:, None], -normal(G) / np.sqrt(m), rcond=None)[0]

    def grad_L(y):
        g, a, v = parts(y)
        return g + lam[0] * a + (lam[1] * v if len(lam) > 1 else 0.0)

    F = grad_L(x)
    Fn = normal(F)
    Ft = F - Fn[:, None] * w
    out = {"run_dir": run_dir, "n_vertices": n, "multipliers": lam.tolist(),
           "normal_force_rms": float(np.sqrt(np.sum(Fn**2 / m) / m.sum())),
           "tangential_force_rms": float(np.sqrt(np.sum(np.sum(Ft**2, 1) / m) / m.sum()))}
    eps = 1e-6

    def column(d):
        return (grad_L(x + d) - grad_L(x - d)) / (2 * eps)

    Hn = np.zeros((n, n))
    for j in range(n):
        d = np.zeros_like(x)
        d[j] = eps * w[j]
        Hn[:, j] = normal(column(d))
    Hn = 0.5 * (Hn + Hn.T)
    rigid = [normal(np.cross(np.eye(3)[a], x)) for a in range(3)]
    if not p.container.enabled:
        rigid += [w[:, a] for a in range(3)]
    Q = sl.null_space(np.hstack([B, m[:, None] * np.stack(rigid, 1)]).T, rcond=RIGID_TOL)
    mu, V = sl.eigh(Q.T @ Hn @ Q, Q.T @ (m[:, None] * Q))
    K = model.stiffness(x)
    modes = []
    for k in range(min(n_modes, len(mu))):
        psi = Q @ V[:, k]
        top = int(np.argmax(np.abs(psi)))
        modes.append({"mu": float(mu[k]), "wavenumber2": float(psi @ (K @ psi) / (psi @ (m * psi))),
                      "localisation": float(np.abs(psi).max() / np.sqrt(np.mean(psi**2))),
                      "peak_at": x[top].tolist(),
                      "tangential_force_at_peak": float(np.linalg.norm(Ft[top]) / m[top])})
    out["normal_modes"] = modes
    out["normal_negative"] = int(np.sum(mu < 0))
    if full:
        H = np.zeros((3 * n, 3 * n))
        for j in range(3 * n):
            d = np.zeros(3 * n)
            d[j] = eps
            H[:, j] = column(d.reshape(-1, 3)).ravel()
        H = 0.5 * (H + H.T)
        Qf = sl.null_space(np.stack([c.ravel() for c in cons], 1).T)
        m3 = np.repeat(m, 3)
        muf, Vf = sl.eigh(Qf.T @ H @ Qf, Qf.T @ (m3[:, None] * Qf))
        vecs = (Qf @ Vf).reshape(n, 3, -1)
        nfrac = np.einsum("k,ka->a", m, np.einsum("kia,ki->ka", vecs, w)**2) / np.einsum("k,kia->a", m, vecs**2)
        neg = muf < -1e-6
        out["full"] = {"n_dofs": int(len(muf)), "negative": int(neg.sum()),
                       "negative_mostly_normal": int((neg & (nfrac > 0.5)).sum()),
                       "lowest": muf[:n_modes].tolist(), "lowest_normal_fraction": nfrac[:n_modes].tolist()}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.hessian", description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--full", action="store_true", help="also the full 3N Hessian (level ≤ 3)")
    ap.add_argument("--json", help="write the result here")
    a = ap.parse_args(argv)
    from fenics_membrane.errors import InputError
    try:
        r = second_variation(a.run_dir, a.full)
    except InputError as e:
        print(f"validation.hessian: error: {e}", file=sys.stderr)
        return 2
    print(f"{a.run_dir}: {r['n_vertices']} vertices; normal force rms {r['normal_force_rms']:.2e}, "
          f"tangential {r['tangential_force_rms']:.2e}")
    print(f"normal Hessian (A, V, rigid motions removed): {r['normal_negative']} negative; lowest μ: "
          + ", ".join(f"{md['mu']:.4g}" for md in r["normal_modes"]))
    for md in r["normal_modes"][:3]:
        print(f"  μ {md['mu']:+.4g}: wavenumber² {md['wavenumber2']:.1f}, localisation {md['localisation']:.1f}, "
              f"peak at {np.round(md['peak_at'], 3).tolist()} (|F_t|/m there {md['tangential_force_at_peak']:.3g})")
    if "full" in r:
        f = r["full"]
        print(f"full Hessian: {f['negative']} of {f['n_dofs']} eigenvalues negative, "
              f"{f['negative_mostly_normal']} of them mostly normal; lowest "
              + ", ".join(f"{v:.4g} ({nf:.2f} normal)" for v, nf in zip(f["lowest"][:4], f["lowest_normal_fraction"][:4])))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

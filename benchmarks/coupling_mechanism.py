"""Why the seed's test model gave pressures hundreds of times the head: the four factors, one by one.

On a packed specimen, for each porosity method (one exchange at the given gradient, nothing moved):

* **cube approximation** - the lowest cell porosity, and the cells' porosity error against
  the exact sphere-cell volumes;
* **wall-cut cells** - the solid the method puts in the wall-cut cells from the part of the
  grains' cubes (or spheres) that lies outside the cylinder (sub-sampled, 12^3 points a grain);
* **face mobility n^2 / beta** - the largest cell resistance beta / n^2 [Pa s m-2] and its
  ratio to the exact method's;
* **explicit storage gain** - ``G = (1 - n) beta dt_f / (n^2 rho_s)``, the loop gain of the
  squeeze force on a cell's solid when dn/dt is taken explicitly over one exchange; the
  explicit loop is unstable where G > 2 (docs/fluid.md section 8).

    python benchmarks/coupling_mechanism.py specimen.h5 [--gradient 0.25]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from coupling_stability import SCENARIO

#: Lattice points per axis in a grain's cube for the outside-the-cylinder measurement.
SAMPLES = 12


def _outside_solid(grid, x, r, method):
    """Solid [m3] each active wall-cut cell receives from grain parts outside the cylinder
    (exact: the sphere's, polyhedron: the cube's; the centroid method puts a whole grain in
    its centre's cell, so it is not measured)."""
    out = np.zeros(grid.n_cells)
    cx, cy, big_r = grid.center_x, grid.center_y, grid.radius
    near = np.hypot(x[:, 0] - cx, x[:, 1] - cy) + np.sqrt(3.0) * r > big_r
    u = (np.arange(SAMPLES) + 0.5) / SAMPLES * 2.0 - 1.0
    px, py, pz = (a.ravel() for a in np.meshgrid(u, u, u, indexing="ij"))
    in_sphere = px**2 + py**2 + pz**2 < 1.0
    for g in np.nonzero(near)[0]:
        keep = in_sphere if method == "exact" else np.ones_like(px, dtype=bool)
        pts = x[g] + r[g] * np.column_stack([px[keep], py[keep], pz[keep]])
        outside = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) > big_r
        inside_grid = (pts[:, 2] >= grid.z0) & (pts[:, 2] < grid.z0 + grid.nz * grid.cell_size)
        sel = outside & inside_grid
        if not sel.any():
            continue
        cells = grid.flat_index(np.clip(grid.locate(pts[sel]), 0, np.array(grid.shape) - 1))
        # the method's solid volume per sample, as it spreads the grain (renormalised weights)
        dv = (4.0 / 3.0) * np.pi * r[g] ** 3 / keep.sum()
        np.add.at(out, cells, dv)
    active_cut = (grid.active & (grid.inside_fraction < 1.0 - 1e-12)).ravel()
    out[~active_cut] = 0.0
    return out.reshape(grid.shape)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specimen", type=Path)
    ap.add_argument("--gradient", type=float, default=0.25)
    ap.add_argument("--cell", type=float, default=5e-3)
    args = ap.parse_args(argv)

    from erodem.config.scenario import parse_scenario_text
    from erodem.simulation import Simulation

    res = {}
    for method in ("exact", "polyhedron", "centroid"):
        text = SCENARIO.format(specimen=args.specimen.resolve(), dt=2e-7, cell=args.cell, method=method,
                               mode="transient", interval=100, gradient=args.gradient, duration=1e-3)
        with tempfile.TemporaryDirectory() as tmp:
            model = Simulation(parse_scenario_text(text), run_dir=tmp, scenario_text=text).build()
        model.exchange()
        grid, s = model.grid, model.engine.state
        act = grid.active
        n = model.porosity
        beta = model.cell_beta
        rho_s = float(s.mass.sum() / s.volume.sum())
        resistance = np.where(act, beta / n**2, 0.0)
        gain = np.where(act, (1.0 - n) * beta * model.fluid_dt / (n**2 * rho_s), 0.0)
        cut = act & (grid.inside_fraction < 1.0 - 1e-12)
        outside = _outside_solid(grid, s.x, s.radius, method) if method != "centroid" else None
        res[method] = dict(n=n, resistance=resistance, act=act)
        k = np.unravel_index(np.argmax(np.where(act, gain, -1)), grid.shape)
        print(f"{method:>10}: lowest n {n[act].min():.3f}; largest beta/n^2 {resistance.max():.3g} Pa s m-2; "
              f"largest explicit storage gain G {gain.max():.3g} at cell {tuple(int(i) for i in k)} "
              f"(n = {n[k]:.3f}); cells with G > 2: {int((gain > 2).sum())}"
              + ("" if outside is None else
                 f"; solid from outside the cylinder in cut cells: up to "
                 f"{(outside[cut] / grid.inside_volume[cut]).max():.3f} of the cell's inside volume "
                 f"(total {outside.sum() * 1e9:.1f} mm3)"))
    ex = res["exact"]
    for method in ("polyhedron", "centroid"):
        d = res[method]["n"][ex["act"]] - ex["n"][ex["act"]]
        ratio = res[method]["resistance"].max() / ex["resistance"].max()
        print(f"{method} - exact: porosity error {d.min():+.3f} .. {d.max():+.3f}; largest resistance x{ratio:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

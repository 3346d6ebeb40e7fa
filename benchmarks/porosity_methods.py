"""Cell porosity of a packed specimen by each method, and what each costs per exchange.

For the exact, polyhedron and centroid methods: the lowest cell porosity per layer (and the
layer's mean), the cut corner cells, the clamped cells, and the wall time of one mapping
(weights + porosity). The exact method is the reference; the other two are compared with it.

    python benchmarks/porosity_methods.py specimen.h5 [--cell 5e-3] [--layers 4]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specimen", type=Path)
    ap.add_argument("--cell", type=float, default=5e-3, help="fluid cell size [m]")
    ap.add_argument("--headroom", type=float, default=0.02, help="[m]")
    ap.add_argument("--layers", type=int, default=4, help="layers to print from the bottom")
    ap.add_argument("--repeat", type=int, default=20, help="mappings timed per method")
    args = ap.parse_args(argv)

    from erodem.coupling.mapping import METHODS, cell_porosity, grain_cell_weights, sphere_volume
    from erodem.fluid.grid import FluidGrid
    from erodem.specimen.io import load_specimen

    sp = load_specimen(args.specimen)
    s, walls = sp.state, sp.walls
    cyl = walls.cylinders[0]
    z0 = walls["bottom"].point[2]
    grid = FluidGrid(radius=cyl.radius, sample_height=float(sp.report.sample_height), cell_size=args.cell,
                     headroom=args.headroom, center_x=cyl.center[0], center_y=cyl.center[1], z_bottom=z0)
    v = sphere_volume(s.radius)
    cut = grid.active & (grid.inside_fraction < 1.0 - 1e-12)
    print(f"{args.specimen.name}: {s.n} grains, radii {s.radius.min() * 2e3:.2f}-{s.radius.max() * 2e3:.2f} mm, "
          f"grid {grid.shape} of {args.cell * 1e3:g} mm, {int(cut[:, :, 0].sum())} wall-cut cells per layer")
    fields = {}
    for method in METHODS:
        w = grain_cell_weights(grid, s.x, s.radius, method)
        t0 = time.perf_counter()
        for _ in range(args.repeat):
            w = grain_cell_weights(grid, s.x, s.radius, method, out=w)
            n, clamped = cell_porosity(grid, w, v, warn=False)
        dt = (time.perf_counter() - t0) / args.repeat
        n_raw, _ = cell_porosity(grid, w, v, floor=-np.inf, warn=False)
        fields[method] = n_raw
        print(f"\n{method}: {dt * 1e3:.2f} ms per mapping (weights + porosity), {clamped} cells below the floor")
        print(f"  {'layer':>5} {'min n':>7} {'mean n':>7} {'min n cut':>9} {'min n inner':>11}")
        for k in range(args.layers):
            act = grid.active[:, :, k]
            layer = n_raw[:, :, k][act]
            c = n_raw[:, :, k][cut[:, :, k]]
            inner = n_raw[:, :, k][act & ~cut[:, :, k]]
            print(f"  {k:>5} {layer.min():7.3f} {layer.mean():7.3f} {c.min() if c.size else np.nan:9.3f} "
                  f"{inner.min() if inner.size else np.nan:11.3f}")
    ref = fields["exact"]
    act = grid.active
    for method in METHODS[1:]:
        d = fields[method][act] - ref[act]
        low = ref[act] < 0.4
        print(f"\n{method} - exact over active cells: mean {d.mean():+.3f}, most negative {d.min():+.3f}, "
              f"most positive {d.max():+.3f}; in cells with n_exact < 0.4: mean {d[low].mean() if low.any() else 0:+.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

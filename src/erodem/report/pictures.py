"""Pictures of the grains for the run report (the seed's Figs. 7-9, 15, 16 and 18), from
the run's snapshots, with matplotlib only.

- :func:`section_figure`: a vertical section of the specimen (the grains whose centres lie
  in a slab :data:`SLAB_COARSE_DIAMETERS` coarse diameters thick through the axis, as
  discs of their radius, coloured by fraction) with the measurement regions, the fluid
  cell grid and the container's lateral extent drawn over it (a cylinder's walls; a
  periodic cell's period, dashed: it has no wall);
- :func:`displacement_figure`: the same section at the end of each gradient step,
  coloured by each grain's displacement since the ramp began (one colour scale);
- :func:`force_network_figure`: the contact-force network in the slab at the start and
  at the end of each step: segments between the centres of grains in contact, width and
  colour proportional to the normal force (one scale for all panels).

Everything the pictures need is in the snapshots (grain ids, positions, radii,
fractions, displacements; contact id pairs and normal forces) and in summary.json's
``geometry`` (container, regions, fluid grid); a run without that record gets the
pictures without the overlays. The step boundaries come from the series' gradient
column; the snapshot nearest each boundary is drawn (the default snapshot interval
divides the ramp's period, so they coincide).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

#: thickness of the drawn slab, in coarse-grain diameters (the largest fraction's)
SLAB_COARSE_DIAMETERS = 1.0
#: width of a panel [in]; its height follows the section's aspect ratio
PANEL_WIDTH_IN = 3.0
#: panels per row of the step figures
PANELS_PER_ROW = 4
#: line width of the largest normal force [pt]
FORCE_LINE_WIDTH_PT = 3.0
#: margin around the container in the pictures, as a fraction of its width
FRAME_PAD = 0.03
#: resolution of the pictures [dpi]
PICTURE_DPI = 130
#: a snapshot is taken for a step boundary when within this fraction of the step's length
BOUNDARY_MATCH = 0.25
#: a contact segment longer than this times the two radii is an image across a period: not drawn
MAX_SEGMENT_RADII = 1.5


@dataclass
class Snapshot:
    """One snapshot's grains and contacts (SI units)."""

    time: float
    ids: np.ndarray
    x: np.ndarray  # (n, 3) m
    radius: np.ndarray  # m
    fraction: np.ndarray
    displacement: np.ndarray  # (n, 3) m, since the reference (the ramp's start)
    pairs: np.ndarray  # (m, 2) grain ids
    normal_force: np.ndarray  # (m,) N

    @classmethod
    def read(cls, path: Path) -> "Snapshot":
        with h5py.File(path, "r") as f:
            g, c = f["grains"], f["contacts"]
            pairs = np.asarray(c["id_pair"][()], np.int64).reshape(-1, 2)
            fn = np.asarray(c["normal_force"][()], float)
            if len(fn) != len(pairs):  # not the same contacts: draw none rather than wrong ones
                pairs, fn = np.zeros((0, 2), np.int64), np.zeros(0)
            return cls(float(f.attrs["time [s]"]), np.asarray(g["id"][()], np.int64),
                       np.asarray(g["position"][()], float), np.asarray(g["radius"][()], float),
                       np.asarray(g["fraction"][()]), np.asarray(g["displacement"][()], float), pairs, fn)


def snapshot_times(run_dir: Path) -> list[tuple[float, Path]]:
    """(time [s], path) of every snapshot of the run, in time order."""
    out = []
    for p in sorted((Path(run_dir) / "snapshots").glob("snapshot_*.h5")):
        try:
            with h5py.File(p, "r") as f:
                out.append((float(f.attrs["time [s]"]), p))
        except (OSError, KeyError):
            continue  # a snapshot cut short by a kill
    return sorted(out, key=lambda tp: tp[0])


def step_boundaries(series) -> tuple[list[float], list[float]]:
    """(gradient of each step, time of each boundary [s]): the run's start, then each step's
    last row (the series' gradient is the one the grains felt up to the row)."""
    g, t = np.asarray(series["gradient"], float), np.asarray(series["time"], float)
    if g.size == 0:
        return [], []
    cuts = np.flatnonzero(np.diff(g) != 0) + 1
    groups = np.split(np.arange(g.size), cuts)
    return [float(g[grp[-1]]) for grp in groups], [float(t[0])] + [float(t[grp[-1]]) for grp in groups]


def _nearest(times: list[tuple[float, Path]], t: float, tol: float) -> Path | None:
    if not times:
        return None
    k = int(np.argmin([abs(ts - t) for ts, _ in times]))
    return times[k][1] if abs(times[k][0] - t) <= tol else None


# ------------------------------------------------------------------ the section
@dataclass(frozen=True)
class Section:
    """The vertical plane y = ``y0`` the pictures show, and the slab around it [m]."""

    y0: float
    half_thickness: float
    x_range: tuple[float, float]
    z_range: tuple[float, float]

    @classmethod
    def of(cls, snap: Snapshot, geometry: dict) -> "Section":
        cont = geometry.get("container", {})
        coarse = 2.0 * float(snap.radius.max()) if snap.radius.size else 0.0
        half = 0.5 * SLAB_COARSE_DIAMETERS * coarse
        if cont.get("kind") == "cylinder":
            cx, cy = cont["center_m"]
            r = cont["radius_m"]
            y0, xr = float(cy), (cx - r, cx + r)
        elif cont.get("kind") == "periodic":
            y0, xr = 0.5 * sum(cont["y_m"]), tuple(cont["x_m"])
        else:  # no record: the grains' own extent
            y0 = float(np.median(snap.x[:, 1])) if snap.x.size else 0.0
            xr = (float((snap.x[:, 0] - snap.radius).min()), float((snap.x[:, 0] + snap.radius).max()))
        z_lo = float(cont.get("z_bottom_m", (snap.x[:, 2] - snap.radius).min()))
        z_hi = z_lo + float(cont["sample_height_m"]) if "sample_height_m" in cont else float(
            (snap.x[:, 2] + snap.radius).max())
        return cls(y0, half, (float(xr[0]), float(xr[1])), (z_lo, max(z_hi, z_lo + 1e-9)))

    def inside(self, snap: Snapshot) -> np.ndarray:
        """Mask of the grains whose centre lies in the slab."""
        return np.abs(snap.x[:, 1] - self.y0) <= self.half_thickness

    def size_in(self, columns: int = 1, rows: int = 1) -> tuple[float, float]:
        w = self.x_range[1] - self.x_range[0]
        h = 1.08 * (self.z_range[1] - self.z_range[0])
        return PANEL_WIDTH_IN * columns, PANEL_WIDTH_IN * rows * h / w + 0.6 * rows


def _grains(ax, snap: Snapshot, mask, colors, section: Section):
    from matplotlib.collections import EllipseCollection

    d = 2.0 * snap.radius[mask]
    coll = EllipseCollection(d, d, np.zeros(d.size), units="xy", offsets=snap.x[mask][:, [0, 2]],
                             offset_transform=ax.transData, linewidths=0.0)
    if colors is not None and np.ndim(colors) == 1:
        coll.set_array(colors)
    elif colors is not None:
        coll.set_facecolor(colors)
    ax.add_collection(coll)
    _frame(ax, section)
    return coll


def _frame(ax, section: Section):
    x0, x1 = section.x_range
    pad = FRAME_PAD * (x1 - x0)
    ax.set_xlim(x0 - pad, x1 + pad)
    z0, z1 = section.z_range
    ax.set_ylim(z0, z0 + 1.08 * (z1 - z0))
    ax.set_aspect("equal")
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    for axis in (ax.xaxis, ax.yaxis):  # positions in m, labelled in mm
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{1e3 * v:.3g}"))
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    ax.tick_params(labelsize=6)
    ax.xaxis.label.set_size(7)
    ax.yaxis.label.set_size(7)


def _overlays(ax, geometry: dict, section: Section):
    """The container's lateral extent, the measurement regions and the fluid cell grid."""
    from matplotlib.patches import Circle

    cont = geometry.get("container", {})
    z0, z1 = section.z_range
    top = z0 + 1.08 * (z1 - z0)
    grid = geometry.get("fluid_grid")
    if grid:
        (x0, _, gz0), h, (nx, _, nz) = grid["origin_m"], grid["cell_size_m"], grid["shape"]
        for k in range(nx + 1):
            ax.plot([x0 + k * h] * 2, [gz0, gz0 + nz * h], color="0.35", lw=0.4, zorder=3)
        for k in range(nz + 1):
            ax.plot([x0, x0 + nx * h], [gz0 + k * h] * 2, color="0.35", lw=0.4, zorder=3)
    if cont.get("kind") == "cylinder":
        for x in section.x_range:
            ax.plot([x, x], [z0, top], color="k", lw=1.5, zorder=4)
    elif cont.get("kind") == "periodic":  # no wall: the period's ends
        for x in section.x_range:
            ax.plot([x, x], [z0, top], color="k", lw=0.8, ls="--", zorder=4)
        ax.text(0.5 * sum(section.x_range), top, "periodic", ha="center", va="bottom", fontsize=6)
    ax.plot(section.x_range, [z0, z0], color="k", lw=1.5, zorder=4)
    regions = geometry.get("regions", {})
    if regions.get("kind") == "spheres":
        r = regions["radius_m"]
        for k, (cx, cy, cz) in enumerate(regions["centres_m"], start=1):
            dy = cy - section.y0
            if abs(dy) < r:
                ax.add_patch(Circle((cx, cz), np.sqrt(r * r - dy * dy), fill=False, ec="red", lw=1.0, zorder=5))
                ax.text(cx, cz, f"{k}", color="red", fontsize=7, ha="center", va="center", zorder=5)
    elif regions.get("kind") == "slabs":
        for k, (lo, hi) in enumerate(regions["z_m"], start=1):
            ax.axhspan(lo, hi, fill=False, ec="red", lw=1.0, zorder=5)
            ax.text(section.x_range[0], 0.5 * (lo + hi), f" {k}", color="red", fontsize=7, va="center", zorder=5)


def section_figure(path: Path, snap: Snapshot, geometry: dict, section: Section) -> Path:
    """The specimen's vertical section, coloured by fraction, with regions, cell grid and container."""
    import matplotlib.pyplot as plt

    w, h = section.size_in()
    fig = plt.figure(figsize=(w + 1.6, h))
    ax = fig.add_axes([0.5 / (w + 1.6), 0.45 / h, 0.9 * w / (w + 1.6), 1.0 - 0.9 / h])
    mask = section.inside(snap)
    fractions = np.unique(snap.fraction)
    cmap = plt.get_cmap("tab10")
    colors = cmap(np.searchsorted(fractions, snap.fraction[mask]) % 10)
    _grains(ax, snap, mask, colors, section)
    _overlays(ax, geometry, section)
    from matplotlib.patches import Patch

    sizes = [2e3 * float(snap.radius[snap.fraction == f].mean()) for f in fractions]
    ax.legend(handles=[Patch(color=cmap(k % 10), label=f"fraction {f}: {d:.3g} mm")
                       for k, (f, d) in enumerate(zip(fractions, sizes))] +
              [Patch(fill=False, ec="red", label="measurement regions")],
              fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.8)
    ax.set_title(f"section y = {section.y0:.3g} m, slab {2e3 * section.half_thickness:.3g} mm\n"
                 f"{int(mask.sum())} of {snap.x.shape[0]} grains, t = {snap.time:.3g} s", fontsize=7)
    return _save(fig, path)


def _panels(n: int, section: Section):
    import matplotlib.pyplot as plt

    cols = min(n, PANELS_PER_ROW)
    rows = -(-n // cols)
    w, h = section.size_in(cols, rows)
    # fixed margins (a layout engine measures every artist: seconds for a 64k-grain panel)
    fig = plt.figure(figsize=(w + 1.0, h))
    fig_w = w + 1.0
    left, right_bar, top_pad, bottom_pad = 0.5 / fig_w, 1.0 / fig_w, 0.45 / h, 0.45 / h
    pw = (1.0 - left - right_bar) / cols
    ph = (1.0 - top_pad - bottom_pad) / rows
    axes = [fig.add_axes([left + (k % cols) * pw + 0.08 * pw, 1.0 - top_pad - (k // cols + 1) * ph + 0.1 * ph,
                          0.84 * pw, 0.78 * ph]) for k in range(n)]
    fig._erodem_bar = fig.add_axes([1.0 - 0.85 * right_bar, 0.15, 0.12 * right_bar, 0.7])
    return fig, axes


def displacement_figure(path: Path, snaps: list[tuple[float, Snapshot]], geometry: dict,
                        section: Section) -> Path:
    """The section at the end of each step (``snaps``: (gradient, snapshot)), coloured by the
    displacement since the ramp began [mm], one scale for all."""

    fig, axes = _panels(len(snaps), section)
    mags = [1e3 * np.linalg.norm(s.displacement[section.inside(s)], axis=1) for _, s in snaps]
    vmax = max([float(m.max()) for m in mags if m.size] + [1e-9])
    coll = None
    for ax, (gradient, s), m in zip(axes, snaps, mags):
        coll = _grains(ax, s, section.inside(s), m, section)
        coll.set_cmap("viridis")
        coll.set_clim(0.0, vmax)
        _overlays(ax, {"container": geometry.get("container", {})}, section)
        ax.set_title(f"end of i = {gradient:g}, t = {s.time:.3g} s\ndisplacement since the ramp began", fontsize=7)
    if coll is not None:
        fig.colorbar(coll, cax=fig._erodem_bar, label="displacement [mm]")
    return _save(fig, path)


def _segments(snap: Snapshot, mask):
    """Contact segments (x, z) between the centres of grains both in the slab, and their forces."""
    order = np.argsort(snap.ids)
    sorted_ids = snap.ids[order]
    if not len(snap.pairs) or not len(sorted_ids):
        return np.zeros((0, 2, 2)), np.zeros(0)
    k = np.searchsorted(sorted_ids, snap.pairs)
    k = np.clip(k, 0, len(sorted_ids) - 1)
    found = (sorted_ids[k] == snap.pairs).all(axis=1)
    a, b = order[k[found, 0]], order[k[found, 1]]
    fn = snap.normal_force[found]
    keep = mask[a] & mask[b]
    a, b, fn = a[keep], b[keep], fn[keep]
    length = np.linalg.norm(snap.x[a] - snap.x[b], axis=1)
    near = length <= MAX_SEGMENT_RADII * (snap.radius[a] + snap.radius[b])  # not an image across a period
    a, b, fn = a[near], b[near], fn[near]
    return np.stack([snap.x[a][:, [0, 2]], snap.x[b][:, [0, 2]]], axis=1), fn


def force_network_figure(path: Path, snaps: list[tuple[str, Snapshot]], geometry: dict,
                         section: Section) -> Path:
    """The contact-force network in the slab at each step boundary (``snaps``: (title,
    snapshot)); width and colour proportional to the normal force, one scale for all."""
    from matplotlib.collections import LineCollection

    fig, axes = _panels(len(snaps), section)
    drawn = [_segments(s, section.inside(s)) for _, s in snaps]
    fmax = max([float(fn.max()) for _, fn in drawn if fn.size] + [1e-300])
    lc = None
    for ax, (title, s), (seg, fn) in zip(axes, snaps, drawn):
        lc = LineCollection(seg, linewidths=FORCE_LINE_WIDTH_PT * fn / fmax, cmap="inferno_r")
        lc.set_array(fn)
        lc.set_clim(0.0, fmax)
        ax.add_collection(lc)
        _frame(ax, section)
        _overlays(ax, {"container": geometry.get("container", {})}, section)
        ax.set_title(f"{title}\n{len(fn)} contacts", fontsize=7)
    if lc is not None:
        fig.colorbar(lc, cax=fig._erodem_bar, label="normal force [N]")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=PICTURE_DPI)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ all of them
def write_pictures(run_dir: Path, fig_dir: Path, series) -> list[Path]:
    """The section, displacement and force-network pictures of the run in ``run_dir``
    into ``fig_dir`` (none without snapshots); returns their paths."""
    run_dir, fig_dir = Path(run_dir), Path(fig_dir)
    times = snapshot_times(run_dir)
    if not times:
        return []
    try:
        geometry = json.loads((run_dir / "summary.json").read_text()).get("geometry") or {}
    except (OSError, ValueError):
        geometry = {}
    first = Snapshot.read(times[0][1])
    section = Section.of(first, geometry)
    made = [section_figure(fig_dir / "section.png", first, geometry, section)]
    gradients, bounds = step_boundaries(series)
    if not gradients:
        return made
    tol = BOUNDARY_MATCH * min(np.diff(bounds)) if len(bounds) > 1 else 0.0
    cache: dict[Path, Snapshot] = {times[0][1]: first}

    def at(t):
        p = _nearest(times, t, tol)
        if p is not None and p not in cache:
            cache[p] = Snapshot.read(p)
        return cache.get(p) if p is not None else None

    ends = [(g, at(t)) for g, t in zip(gradients, bounds[1:])]
    ends = [(g, s) for g, s in ends if s is not None]
    if ends:
        made.append(displacement_figure(fig_dir / "displacement_steps.png", ends, geometry, section))
    network = []
    start = at(bounds[0])
    if start is not None:
        network.append((f"start, t = {start.time:.3g} s", start))
    network += [(f"end of i = {g:g}, t = {s.time:.3g} s", s) for g, s in ends]
    if network:
        made.append(force_network_figure(fig_dir / "force_network.png", network, geometry, section))
    return made

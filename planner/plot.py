"""The planner figure: map, safety band coloured by k, grid path, jump points, flown waypoints.

Like Figure 6 of the paper, with the inflation coefficient made visible: an operator can see
where the planner kept the full margin D (k = 1) and where a narrow passage forced it down
towards the body radius (k = r / D).

Rendering uses matplotlib's Agg canvas directly (no pyplot state, no display), so it is safe in
threads, servers and CI. Maps larger than `max_pixels` on a side are block-downsampled for the
raster (an obstacle anywhere in a block shows the block as obstacle) while every line is still
drawn at full precision in cell coordinates.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["plot_plan"]

_FREE = (1.0, 1.0, 1.0, 1.0)
_OBSTACLE = (0.0, 0.0, 0.0, 1.0)
# Low k (margin cut back towards the body radius) dark, full margin bright.
_CMAP = "viridis"
# Markers for every cell are noise past this many cells; the line alone stays.
_MAX_CELL_MARKERS = 3000


# Raster categories, in display priority: a block shows its highest category.
_CAT_FREE, _CAT_OPENED, _CAT_BAND, _CAT_OBSTACLE = 0, 1, 2, 3
# How much white is mixed into the k colour of cells a reduced coefficient opened.
_OPENED_TINT = 0.55


def _block_reduce(cat, k, f):
    """Downsample by `f`: each block takes its highest category and that category's mean k."""
    h, w = cat.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f

    def pad(a, fill):
        out = np.full((hp, wp), fill, dtype=a.dtype)
        out[:h, :w] = a
        return out.reshape(hp // f, f, wp // f, f)

    c = pad(cat, _CAT_FREE)
    top = c.max(axis=(1, 3))
    mask = c == top[:, None, :, None]
    ksum = np.where(mask, pad(k, 0.0), 0.0).sum(axis=(1, 3))
    return top, ksum / np.maximum(mask.sum(axis=(1, 3)), 1)


def _categories(inflated):
    """Obstacle, safety band (free but not traversable), cells opened by a k < 1, free."""
    blocked = np.asarray(inflated.grid.blocked, dtype=bool)
    cat = np.full(blocked.shape, _CAT_FREE, dtype=np.int8)
    k = np.asarray(inflated.coefficient, dtype=np.float64)
    if inflated.mode != "none":
        traversable = np.asarray(inflated.traversable, dtype=bool)
        clearance = getattr(inflated, "clearance_m", None)
        if clearance is not None:
            # Traversable only because k < 1: without the reduction they would be band.
            opened = traversable & (k < 1.0) & (np.asarray(clearance) < inflated.drone.inflation_m)
            cat[opened] = _CAT_OPENED
        cat[~blocked & ~traversable] = _CAT_BAND
    cat[blocked] = _CAT_OBSTACLE
    return cat, k


def _raster(inflated, max_pixels, norm, cmap):
    cat, k = _categories(inflated)
    h, w = cat.shape
    f = max(1, math.ceil(max(h, w) / max_pixels))
    if f > 1:
        cat, k = _block_reduce(cat, k, f)
    rgba = np.empty((*cat.shape, 4), dtype=np.float64)
    rgba[:] = _FREE
    band = cat == _CAT_BAND
    if band.any():
        rgba[band] = cmap(norm(k[band]))
    opened = cat == _CAT_OPENED
    if opened.any():
        rgba[opened] = (1.0 - _OPENED_TINT) * cmap(norm(k[opened])) + _OPENED_TINT * np.array(_FREE)
    rgba[cat == _CAT_OBSTACLE] = _OBSTACLE
    return rgba, f, bool(opened.any())


def plot_plan(
    inflated,
    path,
    out_png,
    *,
    title: str | None = None,
    trajectory=None,
    show_cells: bool = True,
    max_pixels: int = 2048,
    dpi: int = 120,
) -> Path:
    """Draw a plan on its inflated map and write it as a PNG (atomically).

    Parameters
    ----------
    inflated : InflatedGrid
        Uses ``grid``, ``drone``, ``mode``, ``traversable`` and ``coefficient``.
    path : GridPath or None
        Anything with ``cells``, ``jump_points`` and ``waypoints`` (cell coordinates); None
        draws the map alone.
    out_png : path-like
        Destination. Written to a temporary file in the same directory, then renamed over it,
        so a reader never sees half a PNG.
    title : str, optional
        Default: mode, drone size and route length.
    trajectory : array_like, shape (N, 2), optional
        A flown track in cell coordinates (e.g. from the simulator), drawn dashed.
    show_cells : bool
        Mark every grid-path cell (up to 3000 cells; the line is always drawn).
    max_pixels : int
        Raster side limit before block downsampling.
    dpi : int

    Returns
    -------
    pathlib.Path
        `out_png`.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out = Path(out_png)
    if max_pixels < 1:
        raise ValueError(f"max_pixels must be >= 1, got {max_pixels}")
    grid = inflated.grid
    h, w = grid.height, grid.width
    drone = inflated.drone
    kmin = float(drone.min_coefficient)
    norm = Normalize(vmin=min(kmin, 1.0 - 1e-6), vmax=1.0)
    cmap = colormaps[_CMAP]
    rgba, factor, any_opened = _raster(inflated, max_pixels, norm, cmap)

    aspect = h / w
    fig_w = 8.0
    # Axes about 6.3 in wide beside the colorbar; title, labels and legend take ~1.8 in.
    fig_h = min(max(6.3 * aspect + 1.8, 3.5), 13.0)
    fig = Figure(figsize=(fig_w, fig_h), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(
        rgba,
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
        origin="upper",
        interpolation="nearest",
        zorder=0,
    )
    handles = [Patch(facecolor="black", label="obstacle")]
    if inflated.mode != "none":
        handles.append(Patch(facecolor=cmap(norm(1.0)), label="safety band (colour = k)"))
    if any_opened:
        tint = (1.0 - _OPENED_TINT) * np.array(cmap(norm(kmin))) + _OPENED_TINT
        handles.append(Patch(facecolor=tuple(tint), label="opened by k < 1 (tinted)"))
    lw = 1.6 if max(h, w) < 400 else 1.0
    ms = max(2.0, min(8.0, 300.0 / max(h, w)))

    if path is not None:
        cells = getattr(path, "cells", None)
        jumps = getattr(path, "jump_points", None)
        ways = getattr(path, "waypoints", None)
        if cells is not None and len(cells):
            c = np.asarray(cells, dtype=float).reshape(-1, 2)
            ax.plot(c[:, 0], c[:, 1], color="#1f77b4", lw=lw * 0.8, alpha=0.8, zorder=2)
            if show_cells and len(c) <= _MAX_CELL_MARKERS:
                ax.plot(c[:, 0], c[:, 1], ls="none", marker="s", ms=ms * 0.45,
                        color="#1f77b4", alpha=0.6, zorder=2)
            handles.append(Line2D([], [], color="#1f77b4", lw=lw, label="JPS cell path"))
        if jumps is not None and len(jumps):
            j = np.asarray(jumps, dtype=float).reshape(-1, 2)
            ax.plot(j[:, 0], j[:, 1], ls="none", marker="D", ms=ms * 0.8, mfc="#ff7f0e",
                    mec="black", mew=0.4, zorder=4)
            handles.append(Line2D([], [], ls="none", marker="D", mfc="#ff7f0e", mec="black",
                                  label="jump points"))
        if ways is not None and len(ways):
            wp = np.asarray(ways, dtype=float).reshape(-1, 2)
            ax.plot(wp[:, 0], wp[:, 1], color="#d62728", lw=lw * 1.6, marker="o",
                    ms=ms, mfc="white", mec="#d62728", mew=1.2, zorder=5)
            handles.append(Line2D([], [], color="#d62728", lw=lw * 1.6, marker="o",
                                  mfc="white", mec="#d62728", label="flown waypoints"))
        ends = None
        if ways is not None and len(ways):
            ends = np.asarray(ways, dtype=float).reshape(-1, 2)
        elif cells is not None and len(cells):
            ends = np.asarray(cells, dtype=float).reshape(-1, 2)
        if ends is not None:
            # Fixed sizes: the ends must stay findable on a 4096-cell map.
            ax.plot(*ends[0], marker="^", ms=11, mfc="#2ca02c", mec="black", zorder=6)
            ax.plot(*ends[-1], marker="*", ms=15, mfc="#ffd700", mec="black", zorder=6)
            handles.append(Line2D([], [], ls="none", marker="^", mfc="#2ca02c", mec="black",
                                  ms=9, label="start"))
            handles.append(Line2D([], [], ls="none", marker="*", mfc="#ffd700", mec="black",
                                  ms=12, label="goal"))
    if trajectory is not None:
        tr = np.asarray(trajectory, dtype=float)
        if tr.ndim != 2 or tr.shape[1] != 2:
            raise ValueError(f"trajectory must have shape (N, 2), got {tr.shape}")
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], color="#9467bd", lw=lw, ls="--", zorder=7)
            handles.append(Line2D([], [], color="#9467bd", lw=lw, ls="--",
                                  label="flown trajectory"))

    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)  # row 0 (north) at the top, as the map file is written
    ax.set_xlabel("x (cells)")
    ax.set_ylabel("y (cells, row 0 = north)")
    ax.set_aspect("equal")
    if title is None:
        title = (
            f"{inflated.mode} inflation - r = {drone.radius_m:g} m, "
            f"D = {drone.inflation_m:g} m, {grid.resolution_m:g} m/cell"
        )
        flown = getattr(path, "waypoints_length_m", None) if path is not None else None
        if flown is not None:
            title += f" - route {flown:.1f} m"
    if factor > 1:
        title += f"\n(raster shown at 1/{factor} resolution)"
    ax.set_title(title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)),
               fontsize=8, framealpha=0.9)
    if inflated.mode != "none":
        from matplotlib.cm import ScalarMappable

        sm = ScalarMappable(norm=norm, cmap=cmap)
        cbar = fig.colorbar(sm, ax=ax, shrink=0.7, location="right")
        cbar.set_label("k (inflation coefficient)")

    directory = out.parent if str(out.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.1)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return out

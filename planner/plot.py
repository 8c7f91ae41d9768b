"""The planner figure: map, safety band coloured by k, grid path, jump points, flown waypoints.

Like Figure 6 of the paper, with the inflation coefficient made visible: an operator can see
where the planner kept the full margin D (k = 1) and where a narrow passage forced it down
towards the body radius (k = r / D).

Rendering uses matplotlib's Agg canvas directly (no pyplot state, no display), so it is safe in
threads, servers and CI. The layout is computed here from the font sizes (`_Layout`) instead
of by constrained layout plus a tight bounding box: those measure every text and draw the
figure twice, which was most of the drawing time on a 512 x 512 map. Maps larger than
`max_pixels` on a side are block-downsampled for the raster (an obstacle anywhere in a block
shows the block as obstacle) while every line is still drawn at full precision in cell
coordinates.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from planner.errors import PlannerArgumentError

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
    # The legend shows the colour the band mostly has (its median k): with k < 1 in force
    # the band is teal, not the k = 1 yellow, and a legend in yellow would name nothing.
    band_k = float(np.median(k[band])) if band.any() else None
    if band.any():
        rgba[band] = cmap(norm(k[band]))
    opened = cat == _CAT_OPENED
    opened_k = float(np.median(k[opened])) if opened.any() else None
    if opened.any():
        rgba[opened] = (1.0 - _OPENED_TINT) * cmap(norm(k[opened])) + _OPENED_TINT * np.array(_FREE)
    rgba[cat == _CAT_OBSTACLE] = _OBSTACLE
    # 8-bit RGBA is what the PNG holds anyway, and matplotlib resamples it without first
    # normalising a float copy (a quarter of the bytes of float64).
    return (rgba * 255.0 + 0.5).astype(np.uint8), f, band_k, opened_k


# Font sizes (points) of the figure's texts; `_Layout` sizes the margins from them.
_FONT_PT = 10.0  # tick labels and axis labels (matplotlib's default)
_TITLE_PT = 10.0
_LEGEND_PT = 8.0
_PT = 1.0 / 72.0  # inches per point
_FIG_W_IN = 8.0
_MAX_FIG_H_IN = 13.0
_LEGEND_COLUMNS = 4


class _Layout:
    """Where the axes, colorbar and legend go, in inches, for a map of `h` x `w` cells.

    Margins come from the font sizes: tick labels are at most ``len(str(h))`` digits wide,
    one text line is about 1.25 x its point size high. The axes keep the map's aspect ratio
    at the largest size the 8-inch-wide figure allows (height capped at 13 inches); the
    figure is then exactly as high as its contents, so nothing needs cropping afterwards.
    """

    def __init__(self, h, w, *, title_lines, legend_entries, colorbar, label_digits=None):
        line = 1.25 * _FONT_PT * _PT
        tick = (3.5 + 3.5) * _PT  # tick length + pad
        digits = label_digits if label_digits is not None else len(str(max(h - 1, 0)))
        self.left = 0.12 + line + 4 * _PT + tick + digits * 0.6 * _FONT_PT * _PT
        # Colorbar: gap, bar, tick labels "0.45", label.
        self.cbar_gap, self.cbar_w = 0.22, 0.18
        self.right = (self.cbar_gap + self.cbar_w + tick + 4 * 0.6 * _FONT_PT * _PT
                      + 4 * _PT + line + 0.12) if colorbar else 0.25
        self.top = 0.1 + title_lines * 1.25 * _TITLE_PT * _PT + 6 * _PT
        rows = -(-legend_entries // _LEGEND_COLUMNS)
        self.legend_h = rows * 1.6 * _LEGEND_PT * _PT + 0.12 if rows else 0.0
        self.bottom = 0.1 + self.legend_h + 0.12 + tick + 2 * line + 4 * _PT
        avail_w = _FIG_W_IN - self.left - self.right
        avail_h = _MAX_FIG_H_IN - self.top - self.bottom
        aspect = h / w
        self.ax_w = min(avail_w, avail_h / aspect)
        self.ax_h = self.ax_w * aspect
        # A long thin strip still gets a readable colorbar: the body is at least this high.
        self.body_h = max(self.ax_h, 1.6 if colorbar else 0.0)
        self.fig_h = self.top + self.body_h + self.bottom
        # Centre the axes (and colorbar) horizontally when the height cap made them narrow.
        self.x0 = self.left + 0.5 * (avail_w - self.ax_w)
        self.y0 = self.bottom + 0.5 * (self.body_h - self.ax_h)

    def axes_rect(self):
        return self._rect(self.x0, self.y0, self.ax_w, self.ax_h)

    def colorbar_rect(self):
        cbar_h = max(0.7 * self.body_h, min(1.6, self.body_h))
        y = self.bottom + 0.5 * (self.body_h - cbar_h)
        return self._rect(self.x0 + self.ax_w + self.cbar_gap, y, self.cbar_w, cbar_h)

    def legend_anchor(self):
        """Figure-fraction point the legend's lower centre sits on."""
        return (0.5, 0.1 / self.fig_h)

    def _rect(self, x, y, w, h):
        return (x / _FIG_W_IN, y / self.fig_h, w / _FIG_W_IN, h / self.fig_h)


def _metre_ticks(ax, w, h, res):
    """Ticks at round numbers of metres: east from the west edge, north from the south edge.

    The image is drawn in cell coordinates (cell (x, y) centred on (x, y), row 0 north); a
    distance of m metres east of the west edge is at x = m / res - 0.5, north of the south
    edge at y = h - 0.5 - m / res.
    """
    from matplotlib.ticker import MaxNLocator

    locator = MaxNLocator(nbins=8, steps=[1, 2, 2.5, 5, 10])
    east = [m for m in locator.tick_values(0.0, w * res) if 0.0 <= m <= w * res + 1e-9]
    north = [m for m in locator.tick_values(0.0, h * res) if 0.0 <= m <= h * res + 1e-9]
    ax.set_xticks([m / res - 0.5 for m in east], [f"{m:g}" for m in east])
    ax.set_yticks([h - 0.5 - m / res for m in north], [f"{m:g}" for m in north])


def _mark_goals(ax, goals):
    """Every goal a star; with more than one, its number in the visit order beside it."""
    ax.plot(goals[:, 0], goals[:, 1], ls="none", marker="*", ms=15, mfc="#ffd700",
            mec="black", zorder=6, clip_on=False)
    if len(goals) < 2:
        return
    for number, (gx, gy) in enumerate(goals, start=1):
        ax.annotate(str(number), (gx, gy), xytext=(7, 5), textcoords="offset points",
                    fontsize=9, fontweight="bold", zorder=9, annotation_clip=False,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "black",
                          "lw": 0.5, "alpha": 0.9})


def plot_plan(
    inflated,
    path,
    out_png,
    *,
    title: str | None = None,
    trajectory=None,
    goals=None,
    lowest_clearance=None,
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
    out_png : path-like or binary file
        Destination: a path (written in place, as matplotlib writes) or an open binary file.
        For an atomic write pass the file of ``missions.formats.write_atomic``, the project's
        one atomic writer (``missionctl plan`` does: a reader never sees half a PNG, and the
        figure gets the usual 0644).
    title : str, optional
        Default: mode, drone size and route length.
    trajectory : array_like, shape (N, 2), optional
        A flown track in cell coordinates (e.g. from the simulator), drawn dashed.
    goals : array_like, shape (G, 2), optional
        Every goal in visit order (cell coordinates); each is marked and numbered 1..G.
        Default: the path's last point.
    lowest_clearance : (x, y, clearance_m), optional
        Where the flown route (or trajectory) comes closest to an obstacle, marked and named
        in the legend with its value.
    show_cells : bool
        Mark every grid-path cell (up to 3000 cells; the line is always drawn).
    max_pixels : int
        Raster side limit before block downsampling.
    dpi : int

    Returns
    -------
    pathlib.Path or file
        `out_png` (a path as `pathlib.Path`).
    """
    from matplotlib import colormaps
    from matplotlib.artist import Artist
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out = out_png if hasattr(out_png, "write") else Path(out_png)
    if max_pixels < 1:
        raise PlannerArgumentError(f"max_pixels must be >= 1, got {max_pixels}")
    grid = inflated.grid
    h, w = grid.height, grid.width
    drone = inflated.drone
    kmin = float(drone.min_coefficient)
    norm = Normalize(vmin=min(kmin, 1.0 - 1e-6), vmax=1.0)
    cmap = colormaps[_CMAP]
    rgba, factor, band_k, opened_k = _raster(inflated, max_pixels, norm, cmap)

    # Sized and positioned at the end, when the title and the legend entries are known.
    fig = Figure(figsize=(_FIG_W_IN, _FIG_W_IN), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.imshow(
        rgba,
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
        origin="upper",
        interpolation="nearest",
        zorder=0,
    )
    handles: list[Artist] = [Patch(facecolor="black", label="obstacle")]
    if band_k is not None:
        handles.append(Patch(facecolor=cmap(norm(band_k)), edgecolor="0.5",
                             label="safety band (colour = k, bar)"))
    if opened_k is not None:
        tint = (1.0 - _OPENED_TINT) * np.array(cmap(norm(opened_k))) + _OPENED_TINT
        handles.append(Patch(facecolor=tuple(tint), edgecolor="0.5",
                             label="opened by k < 1 (k colour, tinted)"))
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
            # Fixed sizes: the ends must stay findable on a 4096-cell map. Unclipped: a goal
            # in the map's corner would otherwise be three quarters hidden.
            ax.plot(*ends[0], marker="^", ms=11, mfc="#2ca02c", mec="black", zorder=6,
                    clip_on=False)
            handles.append(Line2D([], [], ls="none", marker="^", mfc="#2ca02c", mec="black",
                                  ms=9, label="start"))
            marks = ends[-1:] if goals is None else np.asarray(goals, dtype=float).reshape(-1, 2)
            _mark_goals(ax, marks)
            handles.append(Line2D([], [], ls="none", marker="*", mfc="#ffd700", mec="black",
                                  ms=12, label="goal (n = visit order)" if len(marks) > 1
                                  else "goal"))
    if lowest_clearance is not None:
        lx, ly, lm = (float(v) for v in lowest_clearance)
        ax.plot(lx, ly, ls="none", marker="X", ms=12, mfc="#e377c2", mec="black", mew=0.8,
                zorder=8, clip_on=False)
        handles.append(Line2D([], [], ls="none", marker="X", mfc="#e377c2", mec="black",
                              ms=9, label=f"lowest {'flown ' if trajectory is not None else ''}"
                              f"clearance {lm:.2f} m"))
    if trajectory is not None:
        tr = np.asarray(trajectory, dtype=float)
        if tr.ndim != 2 or tr.shape[1] != 2:
            raise PlannerArgumentError(f"trajectory must have shape (N, 2), got {tr.shape}")
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], color="#9467bd", lw=lw, ls="--", zorder=7)
            handles.append(Line2D([], [], color="#9467bd", lw=lw, ls="--",
                                  label="flown trajectory"))

    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)  # row 0 (north) at the top, as the map file is written
    # Explicit sizes: `_Layout` sized the margins for them, whatever a matplotlibrc says.
    ax.tick_params(labelsize=_FONT_PT)
    res = float(grid.resolution_m)
    _metre_ticks(ax, w, h, res)
    ax.set_xlabel(f"east (m from the west edge; 1 cell = {res:g} m)", fontsize=_FONT_PT)
    ax.set_ylabel("north (m from the south edge)", fontsize=_FONT_PT)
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
    # An explicit y: matplotlib otherwise measures the axis decorations on every draw to
    # lift the title over top tick labels, which this figure does not have.
    ax.set_title(title, fontsize=_TITLE_PT, y=1.0, pad=6.0)
    colorbar = inflated.mode != "none"
    layout = _Layout(h, w, title_lines=title.count("\n") + 1, legend_entries=len(handles),
                     colorbar=colorbar, label_digits=len(f"{h * res:g}"))
    fig.set_size_inches(_FIG_W_IN, layout.fig_h)
    ax.set_position(layout.axes_rect())
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=layout.legend_anchor(),
               ncol=min(_LEGEND_COLUMNS, len(handles)), fontsize=_LEGEND_PT, framealpha=0.9)
    if colorbar:
        from matplotlib.cm import ScalarMappable

        sm = ScalarMappable(norm=norm, cmap=cmap)
        cbar = fig.colorbar(sm, cax=fig.add_axes(layout.colorbar_rect()))
        cbar.ax.tick_params(labelsize=_FONT_PT)
        cbar.set_label("k (inflation coefficient)", fontsize=_FONT_PT)

    # zlib level 3 instead of PIL's 6: two thirds of the encoding time (33 -> 22 ms on a
    # 512 x 512 map) for a file about 15 % larger.
    fig.savefig(out, format="png", dpi=dpi, pil_kwargs={"compress_level": 3})
    return out

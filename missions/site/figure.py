"""The figure of a route planned on a site: axes in metres east / north of the grid's south-west
corner, footprints coloured by height, no-fly zones hatched, the blocked cells underneath."""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

import numpy as np
from shapely.geometry.polygon import orient

__all__ = ["plot_site_plan"]


def _path_of(geometry):
    from matplotlib.path import Path as MplPath

    parts = getattr(geometry, "geoms", [geometry])
    paths = []
    for part in parts:
        if part.geom_type != "Polygon" or part.is_empty:
            continue
        part = orient(part, sign=1.0)
        for ring in (part.exterior, *part.interiors):
            xy = np.asarray(ring.coords)
            codes = np.full(len(xy), MplPath.LINETO)
            codes[0], codes[-1] = MplPath.MOVETO, MplPath.CLOSEPOLY
            paths.append(MplPath(xy, codes))
    return MplPath.make_compound_path(*paths) if paths else None


def plot_site_plan(site, inflated, path, out_png: str | os.PathLike | BinaryIO, *,
                   title: str | None = None, trajectory_xy=None, dpi: int = 110):
    """Draw `site` (a `missions.site.SiteGrid`), the planned `path` and optionally a flown
    trajectory (fractional cells ``(N, 2)``) to a PNG; returns its path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib import colors
    from matplotlib.patches import PathPatch

    grid = site.grid
    res = grid.resolution_m
    width_m, height_m = grid.width * res, grid.height * res
    aspect = height_m / max(width_m, 1e-9)
    fig, ax = plt.subplots(figsize=(9.0, max(4.0, min(12.0, 7.5 * aspect + 1.0))))
    # Blocked cells (what the planner sees) and the inflated band, faint, under the polygons.
    shade = np.zeros(grid.shape)
    shade[~np.asarray(inflated.traversable)] = 0.25
    shade[np.asarray(grid.blocked)] = 0.5
    ax.imshow(shade, cmap="Greys", vmin=0, vmax=1.6, origin="upper", interpolation="nearest",
              extent=(0.0, width_m, 0.0, height_m), zorder=0)

    heights = [f.height_m for f in site.site.features if not f.no_fly and f.height_m is not None]
    norm = colors.Normalize(vmin=0.0, vmax=max(heights, default=1.0) or 1.0)
    cmap = matplotlib.colormaps["viridis"]
    for feature, geometry, blocks in zip(site.site.features, site.polygons_m, site.blocking,
                                         strict=True):
        outline = _path_of(geometry)
        if outline is None:
            continue
        if feature.no_fly:
            ax.add_patch(PathPatch(outline, facecolor=(0.85, 0.1, 0.1, 0.12), edgecolor="#b00000",
                                   hatch="///", linewidth=1.6, zorder=2))
            continue
        face = "#9a9a9a" if feature.height_m is None else cmap(norm(feature.height_m))
        ax.add_patch(PathPatch(outline, facecolor=face, alpha=0.95 if blocks else 0.55,
                               edgecolor="black" if blocks else "#555555",
                               linewidth=1.2 if blocks else 0.6,
                               linestyle="-" if blocks else "--", zorder=3))
    mappable = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(mappable, ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("building height (m)")

    waypoints = site.cell_to_en_m(np.asarray(path.waypoints, dtype=float))
    cells = site.cell_to_en_m(np.asarray(path.cells, dtype=float))
    ax.plot(cells[:, 0], cells[:, 1], color="#1f77b4", linewidth=0.8, alpha=0.5, zorder=4,
            label="grid path")
    ax.plot(waypoints[:, 0], waypoints[:, 1], "-o", color="#ff7f0e", markersize=4,
            linewidth=2.0, zorder=5, label=f"route ({len(waypoints)} waypoints)")
    if trajectory_xy is not None and len(trajectory_xy):
        flown = site.cell_to_en_m(np.asarray(trajectory_xy, dtype=float).reshape(-1, 2))
        ax.plot(flown[:, 0], flown[:, 1], color="#d62728", linewidth=1.0, zorder=6,
                label="flown")
    ax.plot(*site.start_en_m, marker="^", color="#2ca02c", markersize=11, zorder=7,
            linestyle="none", label="start")
    goals = np.asarray(site.goals_en_m)
    ax.plot(goals[:, 0], goals[:, 1], marker="*", color="#d62728", markersize=14, zorder=7,
            linestyle="none", label="goal")
    ax.plot([], [], color="#b00000", linewidth=1.6, label="no-fly zone (hatched)")
    ax.plot([], [], color="black", linewidth=1.2, label=f"blocks at {site.altitude_m:g} m")
    ax.plot([], [], color="#555555", linewidth=0.6, linestyle="--", label="flown over")
    ax.plot([], [], color="#9a9a9a", linewidth=6, label="height unknown (blocks)")
    ax.set_xlim(0.0, width_m)
    ax.set_ylim(0.0, height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the south-west corner (m)")
    ax.set_ylabel("north of the south-west corner (m)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out = out_png if hasattr(out_png, "write") else Path(out_png)
    fig.savefig(out, format="png", dpi=dpi)
    plt.close(fig)
    return out

"""Drawing a floor plan (matplotlib, Agg): walls, openings, obstacles, a trajectory with the
sensor's view footprints, and the exact observed floor.

Plotting lives in ``eval`` only (DESIGN.md); nothing below imports this module.
"""

from __future__ import annotations

import io
import math
import os

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from eval.atomic import write_bytes_atomic
from kinect_model.spec import KinectSpec
from scenes.geometry import interior_wall_blocks, outline_wall_blocks
from scenes.ground_truth import free_floor, observed_floor, view_footprint
from scenes.model import Scene, Trajectory

__all__ = ["plot_scene", "save_scene_plot"]

_WALL = "#6b6253"
_LINTEL = "#b9ad95"
_OBSTACLE = "#8c5a33"
_FLOOR = "#eeeeee"
_SEEN = "#7fc97f"
_FRUSTUM = "#386cb0"


def _polygons(geometry) -> list[Polygon]:
    if geometry.is_empty:
        return []
    if isinstance(geometry, Polygon):
        return [geometry]
    if isinstance(geometry, MultiPolygon):
        return list(geometry.geoms)
    return [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon)]


def _fill(ax, geometry, **style) -> None:
    """Fill a polygon with holes (as one path, so holes stay empty)."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path

    for polygon in _polygons(geometry):
        vertices, codes = [], []
        for ring in [polygon.exterior, *polygon.interiors]:
            xy = np.asarray(ring.coords)
            vertices += xy.tolist()
            codes += [Path.MOVETO] + [Path.LINETO] * (len(xy) - 2) + [Path.CLOSEPOLY]
        ax.add_patch(PathPatch(Path(vertices, codes), **style))


def plot_scene(scene: Scene, *, trajectory: str | None = None, spec: KinectSpec | None = None,
               ax=None, title: str | None = None):
    """Draw a scene's plan from above.

    Parameters
    ----------
    scene : Scene
    trajectory : str, optional
        Name of the trajectory to draw (the scene's first by default; none if it has none).
    spec : KinectSpec, optional
        The sensor whose view footprints and observed floor are drawn (``KinectSpec()``).
    ax : matplotlib Axes, optional
        Drawn into if given; otherwise a new figure is made.
    title : str, optional
        Defaults to the scene's name and the trajectory's.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    spec = KinectSpec() if spec is None else spec
    if not isinstance(spec, KinectSpec):
        raise TypeError(f"spec must be a KinectSpec, got {type(spec).__name__}")
    traj: Trajectory | None = scene.trajectory(trajectory) if scene.trajectories else None
    if ax is None:
        outline = np.asarray(scene.outline)
        span = outline.max(axis=0) - outline.min(axis=0)
        scale = 8.0 / max(span.max(), 1e-9)
        fig, ax = plt.subplots(figsize=(max(4.0, span[0] * scale + 1.5),
                                        max(3.5, span[1] * scale + 1.0)))
    else:
        fig = ax.figure

    _fill(ax, free_floor(scene), facecolor=_FLOOR, edgecolor="none", zorder=0)
    if traj is not None:
        poses = traj.poses
        seen = [observed_floor(scene, pose, spec) for pose in poses]
        from shapely.ops import unary_union

        _fill(ax, unary_union(seen), facecolor=_SEEN, edgecolor="none", alpha=0.6, zorder=1,
              label="observed floor")
    for block in outline_wall_blocks(scene):
        _fill(ax, block.footprint(), facecolor=_WALL, edgecolor="none", zorder=3)
    for block in interior_wall_blocks(scene):
        lintel = block.z0 > 0
        _fill(ax, block.footprint(), facecolor=_LINTEL if lintel else _WALL,
              edgecolor=_WALL if lintel else "none", hatch="//" if lintel else None,
              linewidth=0.5, zorder=3)
    for obstacle in scene.obstacles:
        _fill(ax, obstacle.footprint(), facecolor=_OBSTACLE, edgecolor="black", linewidth=0.5,
              alpha=0.85, zorder=4)
        c = obstacle.footprint().representative_point()
        ax.annotate(f"{obstacle.name}\n{obstacle.height_m:g} m", (c.x, c.y), ha="center",
                    va="center", fontsize=6, color="white", zorder=5)
    if traj is not None:
        for k, pose in enumerate(traj.poses):
            footprint = view_footprint(pose, spec)
            for polygon in _polygons(footprint):
                xy = np.asarray(polygon.exterior.coords)
                ax.plot(xy[:, 0], xy[:, 1], color=_FRUSTUM, linewidth=0.6, alpha=0.6, zorder=6)
            yaw = math.radians(pose.yaw_deg)
            ax.annotate("", xy=(pose.x + 0.35 * math.cos(yaw), pose.y + 0.35 * math.sin(yaw)),
                        xytext=(pose.x, pose.y),
                        arrowprops={"arrowstyle": "->", "color": "black", "linewidth": 1.0},
                        zorder=7)
            ax.plot([pose.x], [pose.y], "o", color="black", markersize=3, zorder=7)
            ax.annotate(str(k), (pose.x, pose.y), xytext=(3, -8), textcoords="offset points",
                        fontsize=6, zorder=7)
        xy = np.array([[p.x, p.y] for p in traj.poses])
        ax.plot(xy[:, 0], xy[:, 1], color="black", linewidth=0.8, linestyle=":", zorder=6)

    outline = np.asarray(scene.outline)
    pad = scene.wall_thickness_m + 0.3
    ax.set_xlim(outline[:, 0].min() - pad, outline[:, 0].max() + pad)
    ax.set_ylim(outline[:, 1].min() - pad, outline[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title is None:
        title = scene.name + (f" / {traj.name} ({len(traj.poses)} frames)" if traj else "")
    ax.set_title(title, fontsize=9)
    from matplotlib.patches import Patch

    handles = [Patch(color=_WALL, label="wall"), Patch(facecolor=_LINTEL, edgecolor=_WALL,
                                                       hatch="//", label="lintel"),
               Patch(color=_OBSTACLE, label="obstacle"), Patch(color=_SEEN, label="observed floor"),
               Patch(facecolor="none", edgecolor=_FRUSTUM, label="view footprint")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
              frameon=False)
    fig.tight_layout()
    return fig


def save_scene_plot(scene: Scene, path: str | os.PathLike, *, trajectory: str | None = None,
                    spec: KinectSpec | None = None, dpi: int = 150) -> None:
    """Draw a scene (see :func:`plot_scene`) and write it as a PNG, atomically.

    Parameters
    ----------
    scene : Scene
    path : str or path-like
        The PNG file; its folder is created if needed.
    trajectory : str, optional
    spec : KinectSpec, optional
    dpi : int
    """
    import matplotlib.pyplot as plt

    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi <= 0:
        raise ValueError(f"dpi must be a positive integer, got {dpi!r}")
    fig = plot_scene(scene, trajectory=trajectory, spec=spec)
    try:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())

"""The exact free floor of a scene on a world-aligned grid, and geodesic distances on it.

The environment's ground truth for navigation: a cell (``cell_m`` square, centre at
``origin + (i + 0.5) * cell_m``) is free when its centre lies on the scene's free floor
(:func:`scenes.ground_truth.free_floor`, tested with ``shapely.contains_xy``); it is
*navigable* when, besides, the centre is at least the robot's radius from any cell that is not
free (the free floor eroded by the robot). Geodesic distances are shortest paths over navigable
cells (``skimage.graph.MCP_Geometric``: 8-connected, diagonal steps cost sqrt(2) cells).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy import ndimage
from skimage.graph import MCP_Geometric

from scenes.ground_truth import free_floor
from scenes.model import Scene

__all__ = ["WorldGrid"]


class WorldGrid:
    """Free and navigable floor of a scene on a grid aligned with the world axes.

    Parameters
    ----------
    scene : Scene
    cell_m : float, > 0
        Cell size, metres.
    robot_radius_m : float, >= 0
        The free floor is eroded by this radius to give the navigable cells.

    Attributes
    ----------
    origin : (2,) float
        World ``(x, y)`` of the corner of cell ``(0, 0)``.
    free, navigable : (nx, ny) bool
        Indexed ``[ix, iy]``.
    """

    def __init__(self, scene: Scene, cell_m: float = 0.05, robot_radius_m: float = 0.175):
        if not (math.isfinite(cell_m) and cell_m > 0):
            raise ValueError(f"cell_m must be > 0, got {cell_m!r}")
        if not (math.isfinite(robot_radius_m) and robot_radius_m >= 0):
            raise ValueError(f"robot_radius_m must be >= 0, got {robot_radius_m!r}")
        self.scene, self.cell_m, self.robot_radius_m = scene, float(cell_m), float(robot_radius_m)
        self.floor = free_floor(scene)
        outline = np.asarray(scene.outline, dtype=np.float64)
        low, high = outline.min(axis=0) - cell_m, outline.max(axis=0) + cell_m
        self.origin = low
        self.shape = tuple(int(v) for v in np.ceil((high - low) / cell_m))
        xs, ys = self.centres()
        self.free = shapely.contains_xy(self.floor, xs, ys)
        clearance = ndimage.distance_transform_edt(self.free) * cell_m - cell_m / 2
        self.navigable = self.free & (clearance >= robot_radius_m)
        # for a position off the navigable cells: the nearest navigable cell
        _, nearest = ndimage.distance_transform_edt(~self.navigable, return_indices=True)
        self._nearest = nearest
        self._cost = np.where(self.navigable, 1.0, np.inf)

    @property
    def free_area_m2(self) -> float:
        """Free floor area on the grid, m^2."""
        return float(self.free.sum()) * self.cell_m ** 2

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of every cell centre, two (nx, ny) float arrays."""
        ix, iy = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        return (self.origin[0] + (ix + 0.5) * self.cell_m,
                self.origin[1] + (iy + 0.5) * self.cell_m)

    def cell_of(self, xy) -> tuple[int, int]:
        """The cell holding world point ``xy``, clipped to the grid."""
        ij = np.floor((np.asarray(xy, dtype=np.float64)[:2] - self.origin) / self.cell_m)
        ij = np.clip(ij.astype(np.int64), 0, np.array(self.shape) - 1)
        return int(ij[0]), int(ij[1])

    def centre_of(self, cell) -> np.ndarray:
        """World ``(x, y)`` of a cell's centre."""
        return self.origin + (np.asarray(cell, dtype=np.float64) + 0.5) * self.cell_m

    def nearest_navigable(self, xy) -> tuple[int, int]:
        """The navigable cell nearest to the cell of ``xy``."""
        i, j = self.cell_of(xy)
        return int(self._nearest[0, i, j]), int(self._nearest[1, i, j])

    def geodesic_field(self, xy) -> np.ndarray:
        """Geodesic distance from ``xy`` to every cell, metres.

        Returns
        -------
        (nx, ny) float64
            ``inf`` where no navigable path leads (and on cells that are not navigable).
        """
        start = self.nearest_navigable(xy)
        costs, _ = MCP_Geometric(self._cost).find_costs([start])
        field = costs * self.cell_m
        field[~self.navigable] = np.inf
        return field

    def lookup(self, field: np.ndarray, xy) -> float:
        """A geodesic ``field``'s value at world point ``xy`` (via its nearest navigable cell)."""
        return float(field[self.nearest_navigable(xy)])

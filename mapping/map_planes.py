"""Planes of all frames merged into the map's planes, with extents and 2D wall segments.

The thesis's future work (ch. 4): the same surface seen in several frames becomes one plane of
the map. Every frame's RANSAC planes are put into the common map frame (the frame's levelled
planes turned by its heading and moved by its translation, the vertical measured from the first
used frame's sensor so that the floors of all frames coincide); two planes of the same kind
whose normals are within ``angle_deg`` and offsets within ``offset_m`` are one surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MapPlane", "PlaneObservation", "merge_planes", "wall_segment"]

PLANE_KINDS = ("floor", "wall", "other")


@dataclass(frozen=True, eq=False)
class PlaneObservation:
    """One frame's plane in the common map frame.

    Attributes
    ----------
    frame : int
        Index of the frame in ``capture.json``.
    plane : int
        Index in that frame's ``planes``.
    kind : {"floor", "wall", "other"}
    abcd : (4,) float64
        ``n . p + D = 0``, ``|n| = 1``, map frame, metres.
    points : (m, 3) float64, metres, map frame
        A subsample of its consensus set.
    n_points : int
        Size of the whole consensus set.
    """

    frame: int
    plane: int
    kind: str
    abcd: np.ndarray
    points: np.ndarray
    n_points: int


@dataclass(frozen=True, eq=False)
class MapPlane:
    """One surface of the map, merged over the frames that saw it.

    Attributes
    ----------
    kind : {"floor", "wall", "other"}
    abcd : (4,) float64
        Consensus-weighted mean plane, map frame, ``|n| = 1``.
    observations : tuple of (frame, plane)
        The frames' planes merged into it.
    n_points : int
        Their consensus sizes summed.
    extent_min_m, extent_max_m : (3,) float64, metres
        Axis-aligned box of its points (1st and 99th percentiles, robust to stray inliers).
    segment_m : (2, 2) float64 or None, metres
        For a wall: its trace on the floor, the two ends of the points' span along the wall.
    """

    kind: str
    abcd: np.ndarray
    observations: tuple[tuple[int, int], ...]
    n_points: int
    extent_min_m: np.ndarray
    extent_max_m: np.ndarray
    segment_m: np.ndarray | None = None

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"kind": self.kind, "abcd": [float(v) for v in self.abcd],
                "normal": [float(v) for v in self.abcd[:3]], "offset_m": float(self.abcd[3]),
                "frames": sorted({f for f, _ in self.observations}),
                "observations": [{"frame": f, "plane": p} for f, p in self.observations],
                "n_points": self.n_points,
                "extent_m": {"min": [float(v) for v in self.extent_min_m],
                             "max": [float(v) for v in self.extent_max_m]},
                "segment_m": None if self.segment_m is None else self.segment_m.tolist()}


def wall_segment(abcd: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The trace on the floor of a vertical plane, spanning its points.

    Parameters
    ----------
    abcd : (4,) float
        A plane whose normal is not vertical.
    points : (m, 3) float, metres, m >= 1

    Returns
    -------
    (2, 2) float64, metres
        The ends ``[[x0, y0], [x1, y1]]`` on the line ``n_xy . p + D = 0`` (scaled to unit
        ``n_xy``), at the 1st and 99th percentiles of the points along it.
    """
    abcd = np.asarray(abcd, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    horizontal = float(np.linalg.norm(abcd[:2]))
    if horizontal < 1e-9:
        raise ValueError(f"abcd must be a non-horizontal plane, got {abcd.tolist()}")
    if len(points) == 0:
        raise ValueError("points must hold at least one point")
    n = abcd[:2] / horizontal
    foot = -abcd[3] / horizontal * n
    along = np.array([-n[1], n[0]])
    s = (points[:, :2] - foot) @ along
    low, high = np.percentile(s, [1.0, 99.0])
    return np.array([foot + low * along, foot + high * along])


def _finish(kind: str, members: list[PlaneObservation]) -> MapPlane:
    weights = np.array([m.n_points for m in members], dtype=np.float64)
    normals = np.array([m.abcd[:3] for m in members])
    normal = (normals * weights[:, None]).sum(axis=0)
    normal /= np.linalg.norm(normal)
    points = np.concatenate([m.points for m in members])
    offset = float(np.average([m.abcd[3] for m in members], weights=weights))
    abcd = np.append(normal, offset)
    low, high = np.percentile(points, [1.0, 99.0], axis=0)
    segment = wall_segment(abcd, points) if kind == "wall" else None
    return MapPlane(kind=kind, abcd=abcd,
                    observations=tuple((m.frame, m.plane) for m in members),
                    n_points=int(weights.sum()), extent_min_m=low, extent_max_m=high,
                    segment_m=segment)


def merge_planes(observations: list[PlaneObservation], *, angle_deg: float = 5.0,
                 offset_m: float = 0.05) -> list[MapPlane]:
    """Merge the frames' planes that are the same surface (module docstring).

    Greedy, largest consensus first: an observation joins the first map plane of its kind whose
    running mean normal is within ``angle_deg`` and offset within ``offset_m``, else starts a
    new one. Two planes of one frame are never merged (RANSAC already split them).

    Parameters
    ----------
    observations : list of PlaneObservation
    angle_deg : float, degrees
    offset_m : float, metres

    Returns
    -------
    list of MapPlane
        Floor planes first, then walls, then others; each group largest first.
    """
    if not 0 <= angle_deg <= 90:
        raise ValueError(f"angle_deg must be in [0, 90], got {angle_deg!r}")
    if not offset_m > 0:
        raise ValueError(f"offset_m must be > 0, got {offset_m!r}")
    cos_gate = math.cos(math.radians(angle_deg))
    clusters: list[dict] = []
    for obs in sorted(observations, key=lambda o: -o.n_points):
        if obs.kind not in PLANE_KINDS:
            raise ValueError(f"observation kind must be one of {PLANE_KINDS}, got {obs.kind!r}")
        for cluster in clusters:
            if cluster["kind"] != obs.kind or obs.frame in cluster["frames"]:
                continue
            normal = cluster["normal_sum"] / np.linalg.norm(cluster["normal_sum"])
            offset = cluster["offset_sum"] / cluster["weight"]
            if normal @ obs.abcd[:3] >= cos_gate and abs(obs.abcd[3] - offset) <= offset_m:
                break
        else:
            cluster = {"kind": obs.kind, "members": [], "frames": set(),
                       "normal_sum": np.zeros(3), "offset_sum": 0.0, "weight": 0.0}
            clusters.append(cluster)
        cluster["members"].append(obs)
        cluster["frames"].add(obs.frame)
        cluster["normal_sum"] = cluster["normal_sum"] + obs.n_points * obs.abcd[:3]
        cluster["offset_sum"] += obs.n_points * float(obs.abcd[3])
        cluster["weight"] += obs.n_points
    merged = [_finish(c["kind"], c["members"]) for c in clusters]
    order = {kind: k for k, kind in enumerate(PLANE_KINDS)}
    return sorted(merged, key=lambda p: (order[p.kind], -p.n_points))

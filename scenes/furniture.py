"""A small furniture library: tables, chairs, desks, shelves, sofas, beds, thresholds and steps
as the boxes they are made of.

Every helper returns a tuple of :class:`~scenes.model.BoxObstacle` (each an upright box between
its ``z0_m`` and ``height_m``), so the ground truth, the MuJoCo model and the scene files treat
furniture as any other obstacle: the floor under a table top is floor, its legs are not. A
scene file names a piece of furniture as an obstacle of that ``type`` (``"table"``, ...) with
``center``, optional ``size`` (width along the piece's own x, depth along its y), ``height_m``
and ``yaw_deg``; it is expanded into its boxes when the file is read, named
``<name>-<part>`` (``desk-1-top``, ``desk-1-leg0``, ...).

Local frame of a piece: x along its width, y along its depth, the front (where one sits) at
-y, the back (a chair's or sofa's backrest, a bed's headboard) at +y; ``yaw_deg`` turns it
counter-clockwise about its centre.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from scenes.model import BoxObstacle

__all__ = ["FURNITURE", "FURNITURE_DEFAULTS", "table", "chair", "desk", "shelf", "sofa", "bed",
           "threshold", "step", "furniture"]

#: Thickness of a table's or desk's top, metres.
TOP_M = 0.04
#: Side of a square leg, metres.
LEG_M = 0.05
#: Thickness of a panel (desk side, shelf side or board, backrest), metres.
PANEL_M = 0.03


def _part(name: str, center, yaw_deg: float, local_xy, size, z0: float, z1: float) -> BoxObstacle:
    """One box at ``local_xy`` in the piece's frame (centre ``center``, turned by ``yaw_deg``)."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    x, y = local_xy
    world = (round(center[0] + c * x - s * y, 9), round(center[1] + s * x + c * y, 9))
    return BoxObstacle(name=name, center=world, size=(float(size[0]), float(size[1])),
                       height_m=float(z1), yaw_deg=float(yaw_deg), z0_m=float(z0))


def _check(kind: str, size, height: float, low: float) -> tuple[float, float]:
    w, d = float(size[0]), float(size[1])
    if not (w > 0 and d > 0 and math.isfinite(w) and math.isfinite(d)):
        raise ValueError(f"{kind}: size must be two positive numbers, got {size!r}")
    if not (math.isfinite(height) and height > low):
        raise ValueError(f"{kind}: height_m must be > {low:g}, got {height!r}")
    return w, d


def _legs(name: str, center, yaw: float, w: float, d: float, z1: float) -> list[BoxObstacle]:
    hx, hy = w / 2 - LEG_M / 2, d / 2 - LEG_M / 2
    return [_part(f"{name}-leg{k}", center, yaw, (sx * hx, sy * hy), (LEG_M, LEG_M), 0.0, z1)
            for k, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))]


def table(name: str, center, size=(1.2, 0.8), height_m: float = 0.75,
          yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A table: a top :data:`TOP_M` thick at ``height_m`` on four square legs at its corners.

    Parameters
    ----------
    name : str
    center : (2,) float, metres
    size : (2,) float, metres
        Width and depth of the top.
    height_m : float
        Height of the top's upper face.
    yaw_deg : float

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-top`` (from ``height_m - TOP_M`` to ``height_m``) and ``<name>-leg0..3``.
    """
    w, d = _check("table", size, height_m, TOP_M)
    top = _part(f"{name}-top", center, yaw_deg, (0.0, 0.0), (w, d), height_m - TOP_M, height_m)
    return (top, *_legs(name, center, yaw_deg, w, d, height_m - TOP_M))


def chair(name: str, center, size=(0.45, 0.45), height_m: float = 0.45,
          yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A chair: a seat at ``height_m`` on four legs, and a backrest at its back up to 0.9 m.

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-seat``, ``<name>-leg0..3`` and ``<name>-back`` (a panel along the back edge,
        from the seat to ``height_m + 0.45``).
    """
    w, d = _check("chair", size, height_m, TOP_M)
    seat = _part(f"{name}-seat", center, yaw_deg, (0.0, 0.0), (w, d), height_m - TOP_M, height_m)
    back = _part(f"{name}-back", center, yaw_deg, (0.0, d / 2 - PANEL_M / 2), (w, PANEL_M),
                 height_m, height_m + 0.45)
    return (seat, *_legs(name, center, yaw_deg, w, d, height_m - TOP_M), back)


def desk(name: str, center, size=(1.4, 0.7), height_m: float = 0.75,
         yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A desk: a top on two full-depth side panels, with a modesty panel at the back.

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-top``, ``<name>-side0`` / ``-side1`` (floor to the top) and ``<name>-panel``
        (between the sides at the back, from 0.3 m to the top): the knee space under it is
        floor.
    """
    w, d = _check("desk", size, height_m, 0.3 + TOP_M)
    z = height_m - TOP_M
    parts = [_part(f"{name}-top", center, yaw_deg, (0.0, 0.0), (w, d), z, height_m)]
    for k, sx in enumerate((-1, 1)):
        parts.append(_part(f"{name}-side{k}", center, yaw_deg, (sx * (w / 2 - PANEL_M / 2), 0.0),
                           (PANEL_M, d), 0.0, z))
    parts.append(_part(f"{name}-panel", center, yaw_deg, (0.0, d / 2 - PANEL_M / 2),
                       (w - 2 * PANEL_M, PANEL_M), 0.3, z))
    return tuple(parts)


def shelf(name: str, center, size=(0.8, 0.35), height_m: float = 1.8,
          yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """An open shelf: two side panels, a plinth on the floor and a board every ~0.4 m.

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-side0`` / ``-side1`` (floor to ``height_m``), ``<name>-plinth`` (floor to
        0.08 m) and ``<name>-board<k>`` (:data:`PANEL_M` thick, the last one the top).
    """
    w, d = _check("shelf", size, height_m, 0.3)
    parts = []
    for k, sx in enumerate((-1, 1)):
        parts.append(_part(f"{name}-side{k}", center, yaw_deg, (sx * (w / 2 - PANEL_M / 2), 0.0),
                           (PANEL_M, d), 0.0, height_m))
    inner = (w - 2 * PANEL_M, d)
    parts.append(_part(f"{name}-plinth", center, yaw_deg, (0.0, 0.0), inner, 0.0, 0.08))
    n = max(1, round((height_m - 0.08) / 0.4))
    for k in range(1, n + 1):
        top = 0.08 + (height_m - 0.08) * k / n
        parts.append(_part(f"{name}-board{k - 1}", center, yaw_deg, (0.0, 0.0), inner,
                           top - PANEL_M, top))
    return tuple(parts)


def sofa(name: str, center, size=(2.0, 0.9), height_m: float = 0.85,
         yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A sofa on short legs: a seat base, a backrest at the back and an arm at each end.

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-leg0..3`` (floor to 0.1 m), ``<name>-base`` (0.1 to 0.42 m), ``<name>-back``
        (0.1 m to ``height_m``, 0.2 m deep) and ``<name>-arm0`` / ``-arm1`` (0.1 to 0.62 m,
        0.2 m wide): the 10 cm under it is floor.
    """
    w, d = _check("sofa", size, height_m, 0.45)
    legs = _legs(name, center, yaw_deg, w, d, 0.1)
    base = _part(f"{name}-base", center, yaw_deg, (0.0, -0.1), (w - 0.4, d - 0.2), 0.1, 0.42)
    back = _part(f"{name}-back", center, yaw_deg, (0.0, d / 2 - 0.1), (w, 0.2), 0.1, height_m)
    arms = [_part(f"{name}-arm{k}", center, yaw_deg, (sx * (w / 2 - 0.1), -0.1), (0.2, d - 0.2),
                  0.1, 0.62) for k, sx in enumerate((-1, 1))]
    return (*legs, base, back, *arms)


def bed(name: str, center, size=(1.6, 2.0), height_m: float = 0.5,
        yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A bed: a mattress on a frame 0.2 m above the floor on four legs, a headboard at the back.

    Returns
    -------
    tuple of BoxObstacle
        ``<name>-leg0..3`` (floor to 0.2 m), ``<name>-mattress`` (0.2 m to ``height_m``) and
        ``<name>-head`` (a panel along the back edge, floor to ``height_m + 0.4``).
    """
    w, d = _check("bed", size, height_m, 0.25)
    hx, hy, cy = w / 2 - LEG_M / 2, (d - PANEL_M) / 2 - LEG_M / 2, -PANEL_M / 2
    legs = [_part(f"{name}-leg{k}", center, yaw_deg, (sx * hx, cy + sy * hy), (LEG_M, LEG_M),
                  0.0, 0.2) for k, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))]
    mattress = _part(f"{name}-mattress", center, yaw_deg, (0.0, -PANEL_M / 2), (w, d - PANEL_M),
                     0.2, height_m)
    head = _part(f"{name}-head", center, yaw_deg, (0.0, d / 2 - PANEL_M / 2), (w, PANEL_M), 0.0,
                 height_m + 0.4)
    return (*legs, mattress, head)


def threshold(name: str, center, size=(0.9, 0.1), height_m: float = 0.02,
              yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A door threshold: a low box on the floor (not floor: its top is ``height_m`` up)."""
    w, d = _check("threshold", size, height_m, 0.0)
    return (_part(name, center, yaw_deg, (0.0, 0.0), (w, d), 0.0, height_m),)


def step(name: str, center, size=(1.0, 0.3), height_m: float = 0.15,
         yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A low step or platform: a box on the floor (not floor: its top is ``height_m`` up)."""
    w, d = _check("step", size, height_m, 0.0)
    return (_part(name, center, yaw_deg, (0.0, 0.0), (w, d), 0.0, height_m),)


#: The furniture types a scene file knows, by ``type``.
FURNITURE: dict[str, Callable[..., tuple[BoxObstacle, ...]]] = {
    "table": table, "chair": chair, "desk": desk, "shelf": shelf, "sofa": sofa, "bed": bed,
    "threshold": threshold, "step": step,
}

#: Default ``(size, height_m)`` of every type.
FURNITURE_DEFAULTS: dict[str, tuple[tuple[float, float], float]] = {
    "table": ((1.2, 0.8), 0.75), "chair": ((0.45, 0.45), 0.45), "desk": ((1.4, 0.7), 0.75),
    "shelf": ((0.8, 0.35), 1.8), "sofa": ((2.0, 0.9), 0.85), "bed": ((1.6, 2.0), 0.5),
    "threshold": ((0.9, 0.1), 0.02), "step": ((1.0, 0.3), 0.15),
}


def furniture(kind: str, name: str, center, size=None, height_m: float | None = None,
              yaw_deg: float = 0.0) -> tuple[BoxObstacle, ...]:
    """A piece of furniture of type ``kind`` (a key of :data:`FURNITURE`), with its defaults."""
    if kind not in FURNITURE:
        raise ValueError(f"unknown furniture type {kind!r} (known: {', '.join(FURNITURE)})")
    default_size, default_height = FURNITURE_DEFAULTS[kind]
    return FURNITURE[kind](name, center, default_size if size is None else size,
                           default_height if height_m is None else height_m, yaw_deg)

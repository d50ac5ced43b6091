"""Procedural floor plans in the spirit of ProcTHOR's floor-plan stage, deterministic per seed.

``procedural_scene_dict(seed)`` builds, from ``np.random.default_rng(seed)`` alone:

1. a house on a 0.5 m grid, 7-10 x 5-7 m, a rectangle or an L (a corner cut off);
2. optionally a straight corridor (1.5 or 2 m wide) across it;
3. rooms: every region left is split recursively along grid lines (BSP) into rooms at least
   2 m thick everywhere; a leaf that keeps the L's corner is an L-shaped room;
4. interior walls on every boundary between two rooms (maximal straight runs), with door
   openings (0.8-1.0 m wide, 2.0-2.1 m high): every room adjacent to the corridor gets a door
   to it, then a random spanning tree over the rooms makes the plan connected, plus a few extra
   doors;
5. a trajectory: a walk from room to room through the doors, planned in the
   floor eroded by the clearance (:data:`CLEARANCE_M` from every wall) on a 5 cm grid,
   string-pulled, sampled
   every 0.6 m, heading along the walk;
6. obstacles (boxes, cylinders, extruded L-shapes and triangles) placed in the rooms by
   rejection sampling, clear of the walk (:data:`OBSTACLE_CLEARANCE_M`), of the doorways and
   of each other;
7. a check that every pose sees floor (at least :data:`MIN_SEEN_M2` of observed floor); a pose
   that does not is turned in 20 degree steps, and dropped if no heading helps.

All coordinates are rounded (millimetres, 0.1 degree) so the JSON is the same on every run and
machine. A layout that fails a step (no connected door graph, fewer than 3 poses) is redrawn
from the same generator, so the result is still a function of the seed.

Version history
---------------
procedural-v1
    The generator above.

Apartments (``apartment_scene_dict(seed)``, scenes ``apartment:<seed>`` / ``apartment-v1:<seed>``)
are the same generator, redrawn until the plan has 3 to 6 rooms, furnished from
:mod:`scenes.furniture` instead of plain solids: every room gets one to three pieces (a table,
a desk, a shelf, a sofa, a bed or a chair, axis-aligned or turned by 90 degrees), placed by
the same rejection sampling, so a table's top and a bed's mattress stand off the floor on legs.

apartment-v1
    The furnished generator above.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import polylabel, unary_union

from kinect_model.errors import SceneError
from kinect_model.spec import KinectSpec

__all__ = ["PROCEDURAL_PREFIX", "PROCEDURAL_VERSION", "procedural_scene_dict",
           "parse_procedural_name", "APARTMENT_PREFIX", "APARTMENT_VERSION",
           "apartment_scene_dict", "parse_apartment_name", "APARTMENT_ROOMS", "CLEARANCE_M", "OBSTACLE_CLEARANCE_M", "MIN_SEEN_M2"]

PROCEDURAL_PREFIX = "procedural"
PROCEDURAL_VERSION = 1
APARTMENT_PREFIX = "apartment"
APARTMENT_VERSION = 1
#: An apartment has this many rooms (inclusive).
APARTMENT_ROOMS = (3, 6)
#: Grid of the floor plan, metres.
CELL_M = 0.5
#: Rooms are at least this many cells thick in every row and column (2 m).
MIN_ROOM_CELLS = 4
#: A room larger than this along a side is always split (4.5 m).
MAX_ROOM_CELLS = 9
WALL_THICKNESS_M = 0.1
#: The walk keeps at least this far from every wall (the sensor's robot radius).
CLEARANCE_M = 0.3
#: Obstacles keep at least this far from the walk.
OBSTACLE_CLEARANCE_M = 0.45
#: Every pose sees at least this much floor.
MIN_SEEN_M2 = 0.3
#: Door openings keep at least this far from the ends of their straight stretch of wall.
DOOR_MARGIN_M = 0.3
STEP_M = 0.6
MAX_POSES = 12
_MAX_ATTEMPTS = 40


def _parse_seeded_name(name: str, prefix: str, version: int, what: str) -> int:
    """The seed of ``<prefix>:<seed>`` or ``<prefix>-v<version>:<seed>``."""
    head, sep, tail = name.partition(":")
    if head not in (prefix, f"{prefix}-v{version}") or not sep:
        raise SceneError(f"unknown scene {name!r}: {what} are named '{prefix}:<seed>' or "
                         f"'{prefix}-v{version}:<seed>'")
    if not tail.isdigit():
        raise SceneError(f"scene {name!r}: the seed must be an integer >= 0, got {tail!r}")
    return int(tail)


def parse_procedural_name(name: str) -> int:
    """The seed of ``procedural:<seed>`` or ``procedural-v1:<seed>``.

    Raises
    ------
    SceneError
        Another version, or a seed that is not an integer >= 0.
    """
    return _parse_seeded_name(name, PROCEDURAL_PREFIX, PROCEDURAL_VERSION, "procedural scenes")


def parse_apartment_name(name: str) -> int:
    """The seed of ``apartment:<seed>`` or ``apartment-v1:<seed>``.

    Raises
    ------
    SceneError
        Another version, or a seed that is not an integer >= 0.
    """
    return _parse_seeded_name(name, APARTMENT_PREFIX, APARTMENT_VERSION, "apartments")


def apartment_scene_dict(seed: int) -> dict:
    """The scene JSON dict of one furnished apartment of 3-6 rooms (module docstring).

    Parameters
    ----------
    seed : int
        >= 0; the same seed gives the same dict on every run.

    Returns
    -------
    dict
        Validated and canonical (furniture expanded into its boxes), named
        ``apartment-v1:<seed>``.
    """
    from scenes.io import scene_from_dict, scene_to_dict

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng([int(seed), 19])
    for _ in range(_MAX_ATTEMPTS * 5):
        data = _attempt(rng, int(seed), furnished=True)
        if data is not None:
            return scene_to_dict(scene_from_dict(data, source=f"apartment seed {seed}"))
    raise RuntimeError(f"apartment seed {seed}: no valid layout in {_MAX_ATTEMPTS * 5} attempts")


def procedural_scene_dict(seed: int) -> dict:
    """The scene JSON dict of one procedural floor plan.

    Parameters
    ----------
    seed : int
        >= 0; the same seed gives the same dict (and JSON) on every run.

    Returns
    -------
    dict
        In the format of :mod:`scenes.io` (as :func:`scenes.io.scene_to_dict` writes it, so
        validated and canonical), named ``procedural-v1:<seed>``.
    """
    from scenes.io import scene_from_dict, scene_to_dict

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    for _ in range(_MAX_ATTEMPTS):
        data = _attempt(rng, int(seed))
        if data is not None:
            return scene_to_dict(scene_from_dict(data, source=f"procedural seed {seed}"))
    raise RuntimeError(f"procedural seed {seed}: no valid layout in {_MAX_ATTEMPTS} attempts")


# --------------------------------------------------------------------------------------------
# One attempt
# --------------------------------------------------------------------------------------------

def _attempt(rng: np.random.Generator, seed: int, *, furnished: bool = False) -> dict | None:
    nx, ny = int(rng.integers(14, 21)), int(rng.integers(10, 15))
    inside = np.ones((ny, nx), dtype=bool)          # [row = y, column = x]
    shape = "rectangle"
    if rng.random() < 0.45:
        shape = "L"
        cx = int(rng.integers(MIN_ROOM_CELLS, nx // 2 + 1))
        cy = int(rng.integers(MIN_ROOM_CELLS, ny // 2 + 1))
        rows = slice(ny - cy, ny) if rng.random() < 0.5 else slice(0, cy)
        cols = slice(nx - cx, nx) if rng.random() < 0.5 else slice(0, cx)
        inside[rows, cols] = False

    labels = np.full((ny, nx), -1, dtype=np.int64)
    corridor = None
    if rng.random() < 0.5:
        corridor = _corridor(rng, inside)
    next_label = 0
    if corridor is not None:
        labels[corridor] = 0
        next_label = 1
    for region in _regions(inside & (labels < 0)):
        for leaf in _bsp(rng, region):
            labels[leaf] = next_label
            next_label += 1
    n_rooms = next_label
    if n_rooms < 2:
        return None
    if furnished and not APARTMENT_ROOMS[0] <= n_rooms <= APARTMENT_ROOMS[1]:
        return None
    for k in range(n_rooms):
        if not _thick_enough(labels == k, 3 if (corridor is not None and k == 0)
                             else MIN_ROOM_CELLS):
            return None

    outline = _cells_polygon(labels >= 0)
    rooms = [_cells_polygon(labels == k) for k in range(n_rooms)]
    if outline.geom_type != "Polygon" or any(r.geom_type != "Polygon" for r in rooms):
        return None
    runs = _wall_runs(labels)
    doors = _choose_doors(rng, runs, n_rooms, 0 if corridor is not None else None)
    if doors is None:
        return None
    walls = _walls(runs, doors, outline, rng)
    wall_height = float(rng.choice([2.5, 2.6, 2.8]))
    height = round(float(rng.uniform(0.45, 1.0)), 2)
    tilt = round(float(rng.uniform(-20.0, -10.0)) * 2) / 2

    walkable = _walkable(outline, walls)
    route = _route(rng, rooms, doors, walkable, corridor is not None)
    if route is None:
        return None
    obstacles = _obstacles(rng, rooms, walls, doors, route, outline, wall_height,
                           furnished=furnished)
    if furnished:
        name = f"{APARTMENT_PREFIX}-v{APARTMENT_VERSION}:{seed}"
        pieces = ", ".join(o["type"] for o in obstacles) or "no furniture"
        description = (f"Procedural apartment (seed {seed}): a {nx * CELL_M:g} x "
                       f"{ny * CELL_M:g} m {shape} plan, {n_rooms} rooms"
                       f"{' (one a corridor)' if corridor is not None else ''}, "
                       f"{len(doors)} doors; furniture: {pieces}.")
    else:
        name = f"{PROCEDURAL_PREFIX}-v{PROCEDURAL_VERSION}:{seed}"
        kinds = {"box": 0, "cylinder": 0, "polygon": 0}
        for o in obstacles:
            kinds[o["type"]] += 1
        description = (f"Procedural floor plan (seed {seed}): a {nx * CELL_M:g} x "
                       f"{ny * CELL_M:g} m {shape} house, {n_rooms} rooms"
                       f"{' (one a corridor)' if corridor is not None else ''}, "
                       f"{len(doors)} doors, {kinds['box']} boxes, {kinds['cylinder']} "
                       f"cylinders, {kinds['polygon']} extruded polygons.")
    data = {
        "name": name,
        "description": description,
        "outline": _coords(outline),
        "wall_height_m": wall_height,
        "wall_thickness_m": WALL_THICKNESS_M,
        "walls": walls,
        "obstacles": obstacles,
        "trajectories": [],
    }
    poses = _poses(data, route, height, tilt)
    if len(poses) < 3:
        return None
    data["trajectories"] = [{"name": "walk", "poses": poses}]
    return data


# --------------------------------------------------------------------------------------------
# Rooms on the grid
# --------------------------------------------------------------------------------------------

def _corridor(rng: np.random.Generator, inside: np.ndarray) -> np.ndarray | None:
    """A straight strip across the house (along its longer side), or None if it does not fit."""
    ny, nx = inside.shape
    width = int(rng.choice([3, 4]))
    horizontal = nx >= ny
    span = ny if horizontal else nx
    # each side of the corridor is empty or at least a room thick
    options = [s for s in range(span - width + 1)
               if (s == 0 or s >= MIN_ROOM_CELLS)
               and (span - s - width == 0 or span - s - width >= MIN_ROOM_CELLS)
               and 0 < s < span - width]
    if not options:
        return None
    start = int(rng.choice(options))
    mask = np.zeros_like(inside)
    if horizontal:
        mask[start:start + width, :] = True
    else:
        mask[:, start:start + width] = True
    mask &= inside
    if not _thick_enough(mask, min_cells=width):
        return None
    return mask


def _regions(mask: np.ndarray) -> list[np.ndarray]:
    """The 4-connected components of a boolean mask, in a fixed order."""
    from scipy.ndimage import label

    labelled, n = label(mask)
    return [labelled == k for k in range(1, n + 1)]


def _runs(line: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a 1-D boolean array."""
    padded = np.concatenate([[False], line, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(edges[1::2] - edges[::2])


def _thick_enough(mask: np.ndarray, min_cells: int = MIN_ROOM_CELLS) -> bool:
    """Every row run and every column run of ``mask`` is at least ``min_cells`` long."""
    if not mask.any():
        return False
    for axis_lines in (mask, mask.T):
        for line in axis_lines:
            if any(r < min_cells for r in _runs(line)):
                return False
    return True


def _bsp(rng: np.random.Generator, region: np.ndarray) -> list[np.ndarray]:
    """Split a region along grid lines into rooms that are thick enough."""
    rows, cols = np.nonzero(region)
    height, width = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
    must = max(height, width) > MAX_ROOM_CELLS
    if not must and (region.sum() * CELL_M ** 2 < 12.0 or rng.random() < 0.45):
        return [region]
    candidates = []
    for axis, lo, size in ((0, rows.min(), height), (1, cols.min(), width)):
        for cut in range(lo + MIN_ROOM_CELLS, lo + size - MIN_ROOM_CELLS + 1):
            a = region.copy()
            b = region.copy()
            if axis == 0:
                a[cut:, :] = False
                b[:cut, :] = False
            else:
                a[:, cut:] = False
                b[:, :cut] = False
            if _thick_enough(a) and _thick_enough(b) and len(_regions(a)) == 1 \
                    and len(_regions(b)) == 1:
                candidates.append((a, b))
    if not candidates:
        return [region]
    a, b = candidates[int(rng.integers(len(candidates)))]
    return _bsp(rng, a) + _bsp(rng, b)


def _cells_polygon(mask: np.ndarray) -> Polygon:
    """The union of a mask's cells as a polygon in metres, without collinear vertices."""
    rows, cols = np.nonzero(mask)
    cells = [box(c * CELL_M, r * CELL_M, (c + 1) * CELL_M, (r + 1) * CELL_M)
             for r, c in zip(rows.tolist(), cols.tolist())]
    merged = unary_union(cells).simplify(0.0)
    return shapely.geometry.polygon.orient(merged, 1.0) if merged.geom_type == "Polygon" \
        else merged


def _coords(polygon: Polygon) -> list[list[float]]:
    return [[round(float(x), 3), round(float(y), 3)] for x, y in polygon.exterior.coords[:-1]]


# --------------------------------------------------------------------------------------------
# Walls and doors
# --------------------------------------------------------------------------------------------

def _wall_runs(labels: np.ndarray) -> list[dict]:
    """Maximal straight runs of boundary between two different rooms.

    Returns
    -------
    list of dict
        ``{"axis": "x" or "y", "line": grid coordinate, "a": start, "b": end (grid units),
        "pairs": [(start, end, (room, room)), ...]}``; an ``x`` run lies on the horizontal grid
        line ``y = line`` from ``x = a`` to ``b``.
    """
    ny, nx = labels.shape
    runs = []
    # horizontal boundaries: between rows r - 1 and r
    for r in range(1, ny):
        pair = [(min(labels[r - 1, c], labels[r, c]), max(labels[r - 1, c], labels[r, c]))
                if labels[r - 1, c] >= 0 and labels[r, c] >= 0
                and labels[r - 1, c] != labels[r, c] else None for c in range(nx)]
        runs += _collect(pair, "x", r)
    for c in range(1, nx):
        pair = [(min(labels[r, c - 1], labels[r, c]), max(labels[r, c - 1], labels[r, c]))
                if labels[r, c - 1] >= 0 and labels[r, c] >= 0
                and labels[r, c - 1] != labels[r, c] else None for r in range(ny)]
        runs += _collect(pair, "y", c)
    return runs


def _collect(pair: list, axis: str, line: int) -> list[dict]:
    runs, k = [], 0
    while k < len(pair):
        if pair[k] is None:
            k += 1
            continue
        start = k
        pieces = []
        while k < len(pair) and pair[k] is not None:
            piece_start = k
            while k < len(pair) and pair[k] == pair[piece_start]:
                k += 1
            pieces.append((piece_start, k, (int(pair[piece_start][0]), int(pair[piece_start][1]))))
        runs.append({"axis": axis, "line": line, "a": start, "b": k, "pairs": pieces})
    return runs


def _choose_doors(rng: np.random.Generator, runs: list[dict], n_rooms: int,
                  corridor: int | None) -> list[dict] | None:
    """Door openings that connect every room; None if the rooms cannot all be connected."""
    # candidate stretches per room pair: long enough for a door and its margins
    stretches: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for i, run in enumerate(runs):
        for a, b, pair in run["pairs"]:
            if (b - a) * CELL_M >= 1.0 + 2 * DOOR_MARGIN_M:
                stretches.setdefault(pair, []).append((i, a, b))
    pairs = sorted(stretches)
    order = rng.permutation(len(pairs))
    parent = list(range(n_rooms))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    chosen = []
    for k in order:     # corridor doors first, then a random spanning tree, then extras
        pair = pairs[k]
        if corridor is not None and corridor in pair:
            chosen.append(pair)
            parent[find(pair[0])] = find(pair[1])
    for k in order:
        pair = pairs[k]
        if pair in chosen:
            continue
        if find(pair[0]) != find(pair[1]):
            chosen.append(pair)
            parent[find(pair[0])] = find(pair[1])
        elif rng.random() < 0.15:
            chosen.append(pair)
    if len({find(k) for k in range(n_rooms)}) != 1:
        return None
    doors = []
    for pair in chosen:
        options = stretches[pair]
        i, a, b = options[int(rng.integers(len(options)))]
        width = float(rng.choice([0.8, 0.9, 1.0]))
        lo, hi = a * CELL_M + DOOR_MARGIN_M, b * CELL_M - DOOR_MARGIN_M - width
        start = round(float(rng.uniform(lo, hi)) * 20) / 20       # 5 cm steps
        doors.append({"run": i, "rooms": pair, "start": start, "width": width,
                      "height": float(rng.choice([2.0, 2.1]))})
    return doors


def _walls(runs: list[dict], doors: list[dict], outline: Polygon,
           rng: np.random.Generator) -> list[dict]:
    """One interior wall per run, lengthened by half a thickness at ends inside the house (so
    walls meeting at an L leave no notch), with the run's doors as openings."""
    boundary = outline.exterior
    half = WALL_THICKNESS_M / 2
    walls = []
    for i, run in enumerate(runs):
        line = run["line"] * CELL_M
        a, b = run["a"] * CELL_M, run["b"] * CELL_M

        def point(s: float, line=line, axis=run["axis"]) -> tuple[float, float]:
            return (s, line) if axis == "x" else (line, s)

        ext_a = 0.0 if boundary.distance(Point(point(a))) < 1e-9 else half
        ext_b = 0.0 if boundary.distance(Point(point(b))) < 1e-9 else half
        start, end = point(a - ext_a), point(b + ext_b)
        openings = [{"offset_m": round(d["start"] - (a - ext_a), 3), "width_m": d["width"],
                     "height_m": d["height"]}
                    for d in sorted(doors, key=lambda d: d["start"]) if d["run"] == i]
        walls.append({"name": f"wall-{i}", "start": [round(start[0], 3), round(start[1], 3)],
                      "end": [round(end[0], 3), round(end[1], 3)],
                      "thickness_m": WALL_THICKNESS_M, "openings": openings})
    for d in doors:
        run = runs[d["run"]]
        line = run["line"] * CELL_M
        mid = d["start"] + d["width"] / 2
        d["center"] = (mid, line) if run["axis"] == "x" else (line, mid)
        d["normal"] = (0.0, 1.0) if run["axis"] == "x" else (1.0, 0.0)
    return walls


def _wall_polygons(walls: list[dict], *, standing_only: bool = True) -> list[Polygon]:
    """Footprints of the wall pieces standing on the floor (the openings left out)."""
    out = []
    for w in walls:
        s, e = np.asarray(w["start"], float), np.asarray(w["end"], float)
        length = float(np.hypot(*(e - s)))
        d = (e - s) / length
        n = np.array([-d[1], d[0]]) * (w["thickness_m"] / 2)
        cursor = 0.0
        spans = []
        for o in w["openings"]:
            spans.append((cursor, o["offset_m"]))
            cursor = o["offset_m"] + o["width_m"]
        spans.append((cursor, length))
        for lo, hi in spans:
            if hi - lo > 1e-9:
                p, q = s + d * lo, s + d * hi
                out.append(Polygon([p - n, q - n, q + n, p + n]))
    return out


def _walkable(outline: Polygon, walls: list[dict]) -> Polygon:
    return outline.difference(unary_union(_wall_polygons(walls)))


# --------------------------------------------------------------------------------------------
# The walk
# --------------------------------------------------------------------------------------------

def _route(rng: np.random.Generator, rooms: list[Polygon], doors: list[dict], walkable,
           has_corridor: bool) -> list[tuple[float, float]] | None:
    """A walk through up to four rooms, as a polyline clear of the walls."""
    clear = walkable.buffer(-CLEARANCE_M)
    adjacency: dict[int, list[dict]] = {}
    for d in doors:
        for k in d["rooms"]:
            adjacency.setdefault(k, []).append(d)
    start = 0 if has_corridor and rng.random() < 0.5 else int(rng.integers(len(rooms)))
    sequence, visited, room = [], {start}, start
    targets = [_anchor(rooms[start], clear)]
    while len(visited) < 4:
        options = [d for d in adjacency.get(room, []) if
                   (d["rooms"][0] if d["rooms"][1] == room else d["rooms"][1]) not in visited]
        if not options:
            break
        door = options[int(rng.integers(len(options)))]
        nxt = door["rooms"][0] if door["rooms"][1] == room else door["rooms"][1]
        targets += [tuple(door["center"]), _anchor(rooms[nxt], clear)]
        sequence.append(door)
        visited.add(nxt)
        room = nxt
    if any(t is None for t in targets) or len(targets) < 3:
        return None
    path = [targets[0]]
    for a, b in zip(targets, targets[1:]):
        leg = _plan(a, b, clear)
        if leg is None:
            return None
        path += leg[1:]
    return _dedupe(path)


def _anchor(room: Polygon, clear) -> tuple[float, float] | None:
    """The point of a room farthest from its walls (inside the clear floor)."""
    area = clear.intersection(room.buffer(-CLEARANCE_M))
    if area.is_empty:
        return None
    if area.geom_type != "Polygon":
        area = max(area.geoms, key=lambda g: g.area)
    p = polylabel(area, tolerance=0.05)
    return (round(p.x, 2), round(p.y, 2))


def _plan(a, b, clear) -> list[tuple[float, float]] | None:
    """Shortest grid path (5 cm, 8-connected) from ``a`` to ``b`` in ``clear``, string-pulled."""
    from skimage.graph import route_through_array

    step = 0.05
    minx, miny, maxx, maxy = clear.bounds
    xs = np.arange(minx, maxx + step, step)
    ys = np.arange(miny, maxy + step, step)
    gx, gy = np.meshgrid(xs, ys)
    free = shapely.contains_xy(clear, gx, gy)
    cost = np.where(free, 1.0, 1e6)

    def cell(p):
        return (int(round((p[1] - miny) / step)), int(round((p[0] - minx) / step)))

    ca, cb = cell(a), cell(b)
    for c in (ca, cb):
        if not (0 <= c[0] < free.shape[0] and 0 <= c[1] < free.shape[1]):
            return None
    cost[ca], cost[cb] = 1.0, 1.0
    indices, total = route_through_array(cost, ca, cb, fully_connected=True, geometric=True)
    if total >= 1e5:
        return None
    points = [a] + [(float(xs[c]), float(ys[r])) for r, c in indices[1:-1]] + [b]
    # string-pulling: from each kept point, jump to the farthest point still in clear sight
    covered = clear.buffer(1e-6)
    shapely.prepare(covered)
    out, i = [points[0]], 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not covered.covers(LineString([points[i], points[j]])):
            j -= 1
        out.append(points[j])
        i = j
    return out


def _dedupe(path: list) -> list[tuple[float, float]]:
    out = [path[0]]
    for p in path[1:]:
        if math.hypot(p[0] - out[-1][0], p[1] - out[-1][1]) > 1e-6:
            out.append(p)
    return out


def _samples(route: list[tuple[float, float]]) -> list[tuple[float, float, float]]:
    """(x, y, yaw_deg) every :data:`STEP_M` along the route, and at every corner."""
    out = []
    for (x0, y0), (x1, y1) in zip(route, route[1:]):
        length = math.hypot(x1 - x0, y1 - y0)
        yaw = math.degrees(math.atan2(y1 - y0, x1 - x0))
        n = max(1, int(math.ceil(length / STEP_M - 1e-9)))
        for k in range(n):
            t = k / n
            out.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0), yaw))
    return out


def _poses(data: dict, route, height: float, tilt: float) -> list[dict]:
    from scenes.ground_truth import observed_floor
    from scenes.io import scene_from_dict

    scene = scene_from_dict(dict(data, trajectories=[]), source="procedural")
    spec = KinectSpec()
    from scenes.model import Pose

    poses = []
    for x, y, yaw in _samples(route):
        x, y = round(x, 3), round(y, 3)
        for turn in (0.0, 20.0, -20.0, 40.0, -40.0, 60.0, -60.0):
            heading = round(((yaw + turn + 180.0) % 360.0) - 180.0, 1)
            pose = Pose(x, y, heading, height, tilt)
            if observed_floor(scene, pose, spec).area >= MIN_SEEN_M2:
                poses.append({"x": x, "y": y, "yaw_deg": heading, "height_m": height,
                              "tilt_deg": tilt})
                break
        if len(poses) == MAX_POSES:
            break
    return poses


# --------------------------------------------------------------------------------------------
# Obstacles
# --------------------------------------------------------------------------------------------

def _obstacles(rng: np.random.Generator, rooms: list[Polygon], walls: list[dict],
               doors: list[dict], route, outline: Polygon, wall_height: float, *,
               furnished: bool = False) -> list[dict]:
    keep_out = [LineString(route).buffer(OBSTACLE_CLEARANCE_M)]
    keep_out += [p.buffer(0.05) for p in _wall_polygons(walls)]
    for d in doors:   # the doorway and a metre of floor on either side
        cx, cy = d["center"]
        nx_, ny_ = d["normal"]
        tx, ty = -ny_, nx_
        half_w = d["width"] / 2 + 0.2
        corners = [(cx + sx * tx * half_w + sn * nx_ * 1.0, cy + sx * ty * half_w + sn * ny_ * 1.0)
                   for sx, sn in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        keep_out.append(Polygon(corners))
    blocked = unary_union(keep_out)
    placed: list[Polygon] = []
    out = []
    for k, room in enumerate(rooms):
        inner = room.buffer(-0.08, join_style="mitre").intersection(outline.buffer(-0.05,
                                                                                 join_style="mitre"))
        n = int(rng.integers(1, 4))
        for _ in range(n):
            for _try in range(30):
                item = (_random_furniture(rng, room) if furnished
                        else _random_obstacle(rng, room, wall_height))
                footprint = _footprint_of(item)
                if footprint is None or not footprint.within(inner):
                    continue
                if footprint.intersects(blocked):
                    continue
                if any(footprint.distance(p) < 0.25 for p in placed):
                    continue
                item["name"] = f"{item['type']}-{len(out)}"
                placed.append(footprint)
                out.append(item)
                break
    return out


def _random_obstacle(rng: np.random.Generator, room: Polygon, wall_height: float) -> dict:
    minx, miny, maxx, maxy = room.bounds
    cx = round(float(rng.uniform(minx, maxx)), 2)
    cy = round(float(rng.uniform(miny, maxy)), 2)
    kind = rng.choice(["box", "box", "cylinder", "polygon"])
    if kind == "box":
        sx = round(float(rng.uniform(0.4, 1.6)), 2)
        sy = round(float(rng.uniform(0.4, 0.8)), 2)
        yaw = float(rng.choice([0.0, 90.0, 0.0, 90.0, round(float(rng.uniform(0, 180)) / 5) * 5]))
        h = round(float(rng.uniform(0.35, min(2.0, wall_height - 0.3))), 2)
        return {"type": "box", "name": "", "center": [cx, cy], "size": [sx, sy],
                "height_m": h, "yaw_deg": yaw}
    if kind == "cylinder":
        r = round(float(rng.uniform(0.1, 0.35)), 2)
        h = round(float(rng.uniform(0.3, wall_height)), 2)
        return {"type": "cylinder", "name": "", "center": [cx, cy], "radius_m": r, "height_m": h}
    # an L-shaped desk or a triangular shelf, rotated
    if rng.random() < 0.6:
        a, b = float(rng.uniform(0.9, 1.6)), float(rng.uniform(0.9, 1.4))
        w = float(rng.uniform(0.4, 0.6))
        local = [(0, 0), (a, 0), (a, w), (w, w), (w, b), (0, b)]
    else:
        a, b = float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.6, 1.2))
        local = [(0, 0), (a, 0), (0, b)]
    angle = math.radians(float(rng.choice([0.0, 90.0, 180.0, 270.0])))
    c, s = math.cos(angle), math.sin(angle)
    vertices = [[round(cx + c * x - s * y, 3), round(cy + s * x + c * y, 3)] for x, y in local]
    h = round(float(rng.uniform(0.5, 1.2)), 2)
    return {"type": "polygon", "name": "", "vertices": vertices, "height_m": h}


def _random_furniture(rng: np.random.Generator, room: Polygon) -> dict:
    """One piece of :mod:`scenes.furniture` somewhere in the room's bounds."""
    from scenes.furniture import FURNITURE_DEFAULTS

    minx, miny, maxx, maxy = room.bounds
    kind = str(rng.choice(["table", "desk", "shelf", "sofa", "bed", "chair"]))
    (w, d), _height = FURNITURE_DEFAULTS[kind]
    scale = float(rng.uniform(0.8, 1.1))
    return {"type": kind, "name": "", "center": [round(float(rng.uniform(minx, maxx)), 2),
                                                 round(float(rng.uniform(miny, maxy)), 2)],
            "size": [round(w * scale, 2), round(d * scale, 2)],
            "yaw_deg": float(rng.choice([0.0, 90.0, 180.0, 270.0]))}


def _footprint_of(item: dict) -> Polygon | None:
    if item["type"] in ("box", "table", "desk", "shelf", "sofa", "bed", "chair"):
        sx, sy = item["size"]
        b = box(-sx / 2, -sy / 2, sx / 2, sy / 2)
        b = shapely.affinity.rotate(b, item["yaw_deg"], origin=(0, 0))
        return shapely.affinity.translate(b, *item["center"])
    if item["type"] == "cylinder":
        return Point(item["center"]).buffer(item["radius_m"], quad_segs=16)
    polygon = Polygon(item["vertices"])
    return polygon if polygon.is_valid else None

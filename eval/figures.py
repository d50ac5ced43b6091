"""The thesis's figures of an experiment (Figs. 21-30 and 31-44), drawn with matplotlib (Agg).

Every ``figure_*`` function returns PNG bytes and leaves its inputs unchanged; no pyplot, so no
global state. :func:`experiment_figures` draws them all for one :class:`eval.experiments.
ExperimentRun`. Per-frame data come from the mapper's artifacts (decimated vertices, plane labels,
floor faces, common-point removal) when ``map_capture(keep_artifacts=True)`` provides them; without
them the figures fall back to the raw PLY frames (subsampled) and the planes and floor triangles
of the map, and say so in their notes.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FigureOut",
    "FrameView",
    "experiment_figures",
    "figure_binary",
    "figure_contour",
    "figure_contour_pixels",
    "figure_merged",
    "figure_planes",
    "figure_points_3d",
    "figure_region_growing",
    "frame_views",
]

#: Most points drawn per frame (a full frame has 300 000).
MAX_POINTS = 6000
#: Colours of frames 1, 2, 3, ... (the thesis's: blue, red, green, yellow, purple, black, ...).
FRAME_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#e6b800", "#9467bd", "#000000", "#17becf",
                 "#ff7f0e", "#8c564b", "#e377c2"]
PLANE_COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"]
DPI = 80


@dataclass(frozen=True)
class FigureOut:
    """One figure of the report.

    Attributes
    ----------
    name : str
        File stem (``figures/<name>.png``).
    thesis : str
        The thesis's figure number(s) it corresponds to, e.g. ``"Fig. 22-24"``.
    caption : str
    png : bytes or None
        None when it could not be drawn (``note`` says why).
    note : str
    """

    name: str
    thesis: str
    caption: str
    png: bytes | None
    note: str = ""


@dataclass(frozen=True, eq=False)
class FrameView:
    """What the figures show of one frame.

    Attributes
    ----------
    points_map : (n, 3) float, metres, map frame, or None
        The frame's (decimated) points; None for a frame that was not levelled (no floor).
    labels : (n,) int
        Plane index of each point, -1 for none.
    floor_triangles_map : (k, 3, 3) float, metres, map frame
    floor_points_kept : (j, 3) float or None
        Floor points left after the removal of points common with earlier frames (thesis 2.8);
        None when the mapper does not report it.
    decimated : bool
        Whether ``points_map`` are the decimated vertices (else a subsample of the raw frame).
    """

    points_map: np.ndarray | None
    labels: np.ndarray
    floor_triangles_map: np.ndarray
    floor_points_kept: np.ndarray | None
    decimated: bool


def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()


def _subsample(n: int, limit: int = MAX_POINTS) -> np.ndarray:
    """Evenly spaced indices, at most ``limit`` of ``n`` (deterministic)."""
    if n <= limit:
        return np.arange(n)
    return np.linspace(0, n - 1, limit).astype(np.int64)


# ----------------------------------------------------------------------------- frame data


def _labels_from_planes(points_cam: np.ndarray, planes: list, threshold_m: float) -> np.ndarray:
    """Label points with the first plane (RANSAC's order) within ``threshold_m`` of them."""
    labels = np.full(len(points_cam), -1, dtype=np.int64)
    for index, abcd in enumerate(planes):
        abcd = np.asarray(abcd, dtype=float)
        near = np.abs(points_cam @ abcd[:3] + abcd[3]) < threshold_m
        labels[near & (labels < 0)] = index
    return labels


def _to_map(points_cam: np.ndarray, frame) -> np.ndarray | None:
    from mapping.floor import levelling_rotation
    from mapping.merge import transform_to_map

    if frame.floor_plane is None or frame.rotation_deg is None:
        return None
    rotation = levelling_rotation(np.asarray(frame.floor_plane[:3], dtype=float))
    return transform_to_map(points_cam @ rotation.T, frame.translation_m, frame.rotation_deg)


def frame_views(result, capture_dir) -> list[FrameView]:
    """The per-frame data the figures need, from artifacts or, without them, the raw frames.

    Parameters
    ----------
    result : mapping.results.MapResult
    capture_dir : path
        The capture the map was made from (read only without artifacts).
    """
    from pathlib import Path

    from kinect_model.ply import read_ply
    from mapping.capture_io import read_capture

    views, inputs = [], None
    threshold = result.params.ransac.distance_threshold_m
    for frame in result.frames:
        artifacts = getattr(frame, "artifacts", None)
        triangles = np.asarray(frame.floor_triangles_map, dtype=float).reshape(-1, 3, 3)
        if artifacts is not None:
            vertices = np.asarray(artifacts.vertices, dtype=float)
            faces = np.asarray(artifacts.faces, dtype=np.int64).reshape(-1, 3)
            labels = np.asarray(artifacts.plane_labels, dtype=np.int64)
            kept = None
            mask = getattr(artifacts, "kept_after_common_removal", None)
            floor_faces = np.asarray(artifacts.floor_faces, dtype=np.int64)
            if mask is not None and len(floor_faces):
                kept_faces = faces[floor_faces[np.asarray(mask, dtype=bool)]]
                kept = vertices[np.unique(kept_faces.ravel())]
            views.append(FrameView(vertices, labels, triangles, kept, True))
            continue
        if inputs is None:        # the capture's readings, once: a frame's recorded roll
            inputs = {f.file: f for f in read_capture(capture_dir)}
        mesh = read_ply(Path(capture_dir) / frame.file)
        points = np.asarray(mesh.vertices, dtype=float)[_subsample(len(mesh.vertices))]
        if frame.file in inputs:  # turned out as the mapping did before levelling
            points = inputs[frame.file].unroll(points)
        labels = _labels_from_planes(points, frame.planes, threshold)
        views.append(FrameView(_to_map(points, frame), labels, triangles, None, False))
    return views


# ----------------------------------------------------------------------------- figures


def _true_proportions(axes, points: np.ndarray) -> None:
    """Metres look the same along x, y and z (a 3-D axes stretches each to a cube otherwise)."""
    if len(points):
        axes.set_box_aspect(np.maximum(np.ptp(points, axis=0), 1e-3))


def figure_points_3d(points: np.ndarray, title: str) -> bytes:
    """A 3-D scatter of one frame's points (Figs. 21 / 31).

    Parameters
    ----------
    points : (n, 3) float, metres
    """
    points = np.asarray(points, dtype=float)
    figure = _new_figure(6, 4.5)
    axes = figure.add_subplot(projection="3d")
    shown = points[_subsample(len(points))]
    axes.scatter(shown[:, 0], shown[:, 1], shown[:, 2], s=0.6, c="#d62728", depthshade=False)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_zlabel("z (m)")
    axes.set_title(title, fontsize=10)
    axes.view_init(elev=25, azim=-135)
    _true_proportions(axes, shown)
    return _png(figure)


def figure_planes(views: list[FrameView], planes_per_frame: list[int]) -> bytes:
    """Every frame's points coloured by the RANSAC plane they fit, grey for none (Figs. 22-24 /
    32-38)."""
    n = len(views)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    figure = _new_figure(3.2 * cols, 3.0 * rows)
    for k, view in enumerate(views):
        axes = figure.add_subplot(rows, cols, k + 1, projection="3d")
        axes.set_title(f"frame {k + 1}: {planes_per_frame[k]} planes", fontsize=9)
        if view.points_map is None:
            axes.text2D(0.2, 0.5, "no floor: not levelled", transform=axes.transAxes)
            continue
        index = _subsample(len(view.points_map), 2000)
        pts, labels = view.points_map[index], view.labels[index]
        palette = np.array(["#bbbbbb"] + PLANE_COLOURS * 4)
        colours = palette[np.minimum(labels + 1, len(palette) - 1)]
        # one scatter per panel (one artist) is far faster to draw than one per plane
        axes.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.4, c=colours, depthshade=False)
        axes.view_init(elev=30, azim=-135)
        _true_proportions(axes, pts)
        axes.tick_params(labelsize=6)
        if k == 0:
            from matplotlib.lines import Line2D

            handles = [Line2D([], [], marker="o", linestyle="none", markersize=4,
                              color=PLANE_COLOURS[i], label=f"plane {i + 1}")
                       for i in range(max(planes_per_frame, default=0))]
            axes.legend(handles=handles, fontsize=6, loc="upper left")
    return _png(figure)


def _legend(axes) -> None:
    """A legend whose scatter markers are readable (the points themselves are tiny).

    Placed outside the axes (right): ``loc="best"`` would test every point and triangle for
    overlap, which takes seconds.
    """
    from matplotlib.collections import PathCollection

    legend = axes.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    for handle in legend.legend_handles:
        if isinstance(handle, PathCollection):
            handle.set_sizes([12.0])


def _top_axes(figure, title: str):
    axes = figure.add_subplot()
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)  [first sensor's back]")
    axes.set_ylabel("y (m)  [first sensor's right]")
    axes.set_title(title, fontsize=10)
    return axes


def figure_region_growing(view: FrameView, title: str) -> bytes:
    """One frame's points (blue) and the triangles region growing found (Figs. 25 / 39), top
    view."""
    from matplotlib.collections import PolyCollection

    figure = _new_figure(6, 5)
    axes = _top_axes(figure, title)
    triangles = view.floor_triangles_map[:, :, :2]
    # one collection, drawn as one raster image: thousands of triangles stay fast
    axes.add_collection(PolyCollection(triangles, facecolors="#fdd0a2", edgecolors="#e6550d",
                                       linewidths=0.15, rasterized=True))
    if view.points_map is not None:
        pts = view.points_map[_subsample(len(view.points_map))]
        axes.scatter(pts[:, 0], pts[:, 1], s=0.4, c="#1f77b4", label="points")
    axes.plot([], [], color="#e6550d", label=f"floor triangles ({len(triangles)})")
    axes.autoscale_view()
    _legend(axes)
    return _png(figure)


def figure_merged(point_sets: list[np.ndarray | None], title: str) -> bytes:
    """Point sets in the map frame, one colour per frame (Figs. 26-27 / 40-41), top view."""
    figure = _new_figure(6.5, 5.5)
    axes = _top_axes(figure, title)
    for k, pts in enumerate(point_sets):
        if pts is None or len(pts) == 0:
            continue
        pts = np.asarray(pts, dtype=float)[_subsample(len(pts), 4000)]
        axes.scatter(pts[:, 0], pts[:, 1], s=0.4, c=FRAME_COLOURS[k % len(FRAME_COLOURS)],
                     label=f"frame {k + 1}")
    axes.plot([0.0], [0.0], marker="^", color="black", linestyle="none", label="first sensor")
    _legend(axes)
    return _png(figure)


def figure_binary(raster, title: str) -> bytes:
    """The binary image of the floor, white on black (Figs. 28 / 42)."""
    figure = _new_figure(6, 5)
    axes = figure.add_subplot()
    axes.imshow(raster.mask, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    axes.set_xlabel("column")
    axes.set_ylabel("row")
    axes.set_title(title, fontsize=10)
    return _png(figure)


def contour_pixels(mask: np.ndarray) -> np.ndarray:
    """Floor pixels with a non-floor 4-neighbour (or on the image edge): the traced contour's
    pixels, ``(rows, cols)`` bool."""
    mask = np.asarray(mask, dtype=bool)
    padded = np.pad(mask, 1)
    interior = (padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:])
    return mask & ~interior


def figure_contour_pixels(raster, contour_m: np.ndarray, title: str) -> bytes:
    """The binary image with its contour pixels in pink and the traced contour (Figs. 29 / 43)."""
    mask = raster.mask
    image = np.zeros(mask.shape + (3,))
    image[mask] = 1.0
    image[contour_pixels(mask)] = (1.0, 0.41, 0.71)
    figure = _new_figure(6, 5)
    axes = figure.add_subplot()
    axes.imshow(image, interpolation="nearest")
    rows, cols = raster.xy_to_pixel(np.asarray(contour_m, dtype=float))
    axes.plot(cols, rows, color="#00a0ff", linewidth=0.8, label="traced contour")
    axes.set_xlabel("column")
    axes.set_ylabel("row")
    axes.set_title(title, fontsize=10)
    _legend(axes)
    return _png(figure)


def figure_contour(floor_points: np.ndarray, contour_m: np.ndarray, truth_rings: list,
                   title: str, subpixel_m: np.ndarray | None = None,
                   pieces: list | None = None) -> bytes:
    """Floor points (black), the output contour (red) and the exact true contour (green)
    (Figs. 30 / 44), map frame.

    Parameters
    ----------
    floor_points : (n, 2) float, metres
    contour_m : (k, 2) float, metres
    truth_rings : list of (j, 2) float, metres
        The exact ground-truth contour (every ring, holes too), map frame.
    subpixel_m : (l, 2) float, metres, optional
        The sub-pixel contour, drawn in blue.
    pieces : list of ((k, 2), list of (h, 2)), optional
        Every piece of the map's contour with its holes (``contour_pieces_m``); drawn in red
        instead of ``contour_m`` alone.
    """
    figure = _new_figure(6.5, 5.5)
    axes = _top_axes(figure, title)
    pts = np.asarray(floor_points, dtype=float)
    pts = pts[_subsample(len(pts), 8000)]
    axes.scatter(pts[:, 0], pts[:, 1], s=0.3, c="black", label="floor points")
    for k, ring in enumerate(truth_rings):
        ring = np.asarray(ring, dtype=float)
        axes.plot(ring[:, 0], ring[:, 1], color="#2ca02c", linewidth=1.4, linestyle="--",
                  label="exact ground truth" if k == 0 else None)
    rings = [np.asarray(contour_m, dtype=float)]
    if pieces:
        rings = [np.asarray(ring, dtype=float) for outer, holes in pieces
                 for ring in [outer, *holes]]
    for k, contour in enumerate(rings):
        closed = np.vstack([contour, contour[:1]])
        axes.plot(closed[:, 0], closed[:, 1], color="#d62728", linewidth=1.0,
                  label=(f"output contour ({len(pieces)} piece(s) with holes)" if pieces
                         else "output contour (pixel, thesis)") if k == 0 else None)
    if subpixel_m is not None:
        sub = np.asarray(subpixel_m, dtype=float)
        sub = np.vstack([sub, sub[:1]])
        axes.plot(sub[:, 0], sub[:, 1], color="#1f77b4", linewidth=0.8,
                  label="sub-pixel contour")
    _legend(axes)
    return _png(figure)


# ----------------------------------------------------------------------------- all of them


def _fig(experiment, key: str) -> str:
    number = experiment.figures.get(key)
    if number is None:
        return "-"
    if isinstance(number, tuple):
        return f"Fig. {number[0]}-{number[1]}"
    return f"Fig. {number}"


def truth_rings_map(truth, first_pose: dict) -> list[np.ndarray]:
    """Every ring (exteriors and holes) of the observed floor, in the map frame (for drawing;
    the rings every score compares with)."""
    import shapely

    from eval.metrics import world_to_map

    rings = []
    for polygon in shapely.get_parts(truth):
        if polygon.geom_type == "Polygon" and not polygon.is_empty:
            for ring in [polygon.exterior, *polygon.interiors]:
                rings.append(world_to_map(np.asarray(ring.coords), first_pose))
    return rings


def _subpixel_contour(run) -> np.ndarray | None:
    value = getattr(run.result, "contour_subpixel_m", None)
    if value is None:
        import json

        value = json.loads((run.map_dir / "map.json").read_text()).get("contour_subpixel_m")
    if value is None or len(value) < 3:
        return None
    return np.asarray(value, dtype=float).reshape(-1, 2)


def experiment_figures(experiment, run) -> list[FigureOut]:
    """The thesis's figures for one run of ``experiment`` (an :class:`ExperimentRun`)."""
    result = run.result
    views = frame_views(result, run.capture_dir)
    planes_per_frame = [len(frame.planes) for frame in result.frames]
    figures: list[FigureOut] = []
    fallback = ("" if views and views[0].decimated else
                "The mapper kept no per-frame artifacts: drawn from the raw frame, subsampled, "
                "with points labelled by their distance to the frame's RANSAC planes.")

    first = views[0]
    if first.decimated:
        points, note = first.points_map, ""
    else:
        from kinect_model.ply import read_ply
        from mapping.decimate import decimate

        mesh = read_ply(run.capture_dir / result.frames[0].file)
        faces = result.params.decimation.target_faces
        vertices, _ = decimate(mesh.vertices, mesh.faces, faces)
        points, note = vertices, ("Decimated again for this figure (camera frame): the mapper "
                                  "kept no per-frame artifacts.")
    n_faces = result.frames[0].n_faces_decimated
    figures.append(FigureOut(
        "decimated_points", _fig(experiment, "decimated"),
        f"Frame 1 after decimation: {len(points)} points, {n_faces} faces.",
        figure_points_3d(points, f"frame 1 after decimation ({n_faces} faces)"), note))

    figures.append(FigureOut(
        "planes_per_frame", _fig(experiment, "planes"),
        "Planes found by RANSAC in every frame: the points fitting each plane in its colour "
        "(grey: no plane).", figure_planes(views, planes_per_frame), fallback))

    used = [k for k, frame in enumerate(result.frames) if frame.skipped is None]
    k0 = used[0]
    figures.append(FigureOut(
        "region_growing", _fig(experiment, "region_growing"),
        f"Frame {k0 + 1}: points (blue) and the floor triangles found by region growing, top view "
        "in the map frame.",
        figure_region_growing(views[k0], f"frame {k0 + 1}: region growing"), fallback))

    figures.append(FigureOut(
        "merged_frames", _fig(experiment, "merged"),
        "All frames' points after their transformation into the map frame, one colour per "
        "frame, top view.",
        figure_merged([v.points_map for v in views], "merged frames"), fallback))

    kept_known = all(v.floor_points_kept is not None for k, v in enumerate(views) if k in used)
    if kept_known:
        floor_sets = [v.floor_points_kept for v in views]
        note, caption_tail = "", "common points removed (thesis 2.8)"
    else:
        floor_sets = [v.floor_triangles_map.reshape(-1, 3) if len(v.floor_triangles_map) else None
                      for v in views]
        note = ("The mapper does not report the common-point removal (thesis 2.8): every floor "
                "point of every frame is drawn.")
        caption_tail = "all floor points"
    figures.append(FigureOut(
        "merged_floor", _fig(experiment, "merged_floor"),
        f"Merged floor after region growing in every frame, one colour per frame ({caption_tail}).",
        figure_merged(floor_sets, "merged floor"), note))

    raster = result.raster
    pixel_cm = 100 * raster.pixel_size_m
    figures.append(FigureOut(
        "binary_image", _fig(experiment, "binary"),
        f"Binary image of the floor ({pixel_cm:g} cm pixels, {raster.shape[0]} x "
        f"{raster.shape[1]}).", figure_binary(raster, f"binary image, {pixel_cm:g} cm pixels")))

    figures.append(FigureOut(
        "contour_pixels", _fig(experiment, "contour_pixels"),
        "The binary image's contour pixels (pink) and the traced contour.",
        figure_contour_pixels(raster, result.contour_m, "contour of the binary image")))

    first_pose = run.manifest["frames"][0]["true_pose"]
    rings = truth_rings_map(run.truth["observed_floor"], first_pose)
    floor_points = np.concatenate([s[:, :2] for s in floor_sets if s is not None and len(s)])
    subpixel = _subpixel_contour(run)
    score = run.score
    pieces = getattr(result, "contour_pieces_m", None)
    caption = (f"Floor points (black), the output contour, every piece with its holes (red, "
               f"boundary error {score.boundary_error_cm:.2f} cm; "
               f"{score.contour_error_cm:.2f} cm by thesis 2.7, mean over grid placements) "
               "and the exact ground truth, every ring (green, dashed)")
    if subpixel is not None and score.contour_error_subpixel_cm is not None:
        caption += f"; the sub-pixel contour (blue, {score.contour_error_subpixel_cm:.2f} cm)"
    figures.append(FigureOut(
        "contour", _fig(experiment, "contour"), caption + ".",
        figure_contour(floor_points, result.contour_m, rings, "output contour and ground truth",
                       subpixel, pieces=pieces),
        "" if subpixel is not None else "The mapper wrote no sub-pixel contour."))
    return figures

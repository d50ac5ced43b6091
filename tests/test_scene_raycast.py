"""The proof that the ground truth is exact: ray-cast every scene and compare with observed_floor.

Method (one frame). The scene is rendered noise-free at the full 640 x 480 by ray casting
(``DepthRenderer.render``). A pixel *hits the floor* when it has a reading whose point is at
``|z| < 1 um`` in the world (every other surface is above the floor: obstacle tops, or walls
and sides whose only points that low are on their footprint's edge). The ground
truth is rasterised into the same image by exact point sampling: a pixel is *in the polygon*
when its centre ray meets the floor plane at a point inside ``observed_floor``
(``shapely.contains_xy``). Each pixel is weighted by the floor area it covers,
``a = d^3 / (fx fy h)`` (``d`` the depth where its centre ray meets the floor, ``h`` the sensor
height: the pixel's solid angle ``1 / (fx fy L^3)``, ``L`` the length of its depth-1 ray, times
``rho^2 / cos`` at range ``rho = d L`` on a floor seen at ``cos = h / rho``), so that

    IoU = a(hit & in polygon) / a(hit | in polygon)

is the IoU of the rendered floor's footprint and the polygon, measured in square metres of floor.
The proof is two-sided: truth that no pixel can see (outside the image, nearer or farther than
the depth range) counts as a miss: the polygon's area outside the view frustum and depth range
(``view_footprint``, computed independently of the rendering) is added to the union. Inside
the image the pixel centres decide both masks.
Both masks are decided at the same pixel centres, so the raster's quantisation (the far range
limit runs along a pixel row) is the same in both and cannot bias the score: what is left is
genuine disagreement, wherever it is wider than the pixel spacing (1-5 cm). Separately, every
floor hit outside the polygon must lie within its own pixel's footprint (the longer diagonal of
the patch between its four corner rays on the floor) of it (``shapely.distance``).

Every frame of every trajectory of every built-in scene runs in the default suite; of the 20
procedural seeds of the acceptance (seeds 0-19) three frames each (first, middle, last) run by
default (the test-time budget), and every frame with ``FLOORBENCH_RAYCAST_ALL_FRAMES=1``::

    FLOORBENCH_RAYCAST_ALL_FRAMES=1 python -m pytest tests/test_scene_raycast.py -q
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pytest
import shapely

from kinect_model.spec import KinectSpec
from scenes.builtin import get_scene, list_scenes
from scenes.ground_truth import observed_floor, view_footprint
from scenes.io import load_scene_file
from scenes.model import Pose, Scene
from sim.render import DepthRenderer

SPEC = KinectSpec()          # 640 x 480, 57 x 43 degrees, 0.8-3.5 m
MIN_IOU = 0.995
PROCEDURAL_SEEDS = range(20)
ALL_FRAMES = os.environ.get("FLOORBENCH_RAYCAST_ALL_FRAMES", "") not in ("", "0")


LIBRARY = sorted((Path(__file__).resolve().parent.parent / "scenes" / "library").glob("*.json"))


@functools.lru_cache(maxsize=4)
def _renderer(name: str) -> tuple[Scene, DepthRenderer]:
    scene = load_scene_file(name) if name.endswith(".json") else get_scene(name)
    return scene, DepthRenderer(scene, SPEC)


@functools.lru_cache(maxsize=1)
def _rays() -> np.ndarray:
    return SPEC.pixel_rays().reshape(-1, 3)


def floor_hits(renderer: DepthRenderer, pose: Pose) -> np.ndarray:
    """Ray-cast one frame; which pixels hit the floor.

    Returns
    -------
    hit : (H * W,) bool
        Flat over the image (``row * width + column``).
    """
    depth = renderer.render(pose).reshape(-1).astype(np.float64)
    rotation, centre = pose.camera_to_world(), pose.position
    valid = np.flatnonzero(depth > 0)
    z = centre[2] + depth[valid] * (_rays()[valid] @ rotation[2])
    hit = np.zeros(depth.shape, dtype=bool)
    hit[valid[np.abs(z) < 1e-6]] = True
    return hit


def compare_floor(hit: np.ndarray, pose: Pose, polygon) -> dict:
    """Floor hits against a polygon (module docstring).

    Parameters
    ----------
    hit : (H * W,) bool
        From :func:`floor_hits`.
    pose : Pose
    polygon : shapely Polygon or MultiPolygon

    Returns
    -------
    dict
        ``iou``; ``precision`` and ``recall`` (area shares of the hits in the polygon and of
        the polygon's pixels hit); ``unseen_truth_m2`` (the polygon's area outside the view
        and range, a miss); ``floor_area_m2`` (the area of the hits); ``n_floor`` (floor
        hits); ``n_outside`` (hits outside the polygon); ``worst_excess_m`` (largest distance
        of an outside hit beyond its pixel's footprint; negative or -inf when all are within).
    """
    rotation, centre = pose.camera_to_world(), pose.position
    world_z = _rays() @ rotation[2]                    # depth-1 rays, world z
    # depth where each centre ray meets z = 0; only rays meeting it in range can see floor
    depth = np.divide(pose.height_m, -world_z, out=np.full(world_z.shape, np.inf),
                      where=world_z < 0)
    down = np.flatnonzero((depth >= SPEC.min_range_m - 1e-6) & (depth <= SPEC.max_range_m + 1e-6))
    if hit.sum() != hit[down].sum():
        raise AssertionError("a floor hit on a ray that does not meet the floor in range")
    depth = depth[down]
    xy = centre[:2] + depth[:, None] * (_rays()[down] @ rotation[:2].T)
    area = depth ** 3 / (SPEC.fx * SPEC.fy * pose.height_m)
    shapely.prepare(polygon)
    inside = shapely.contains_xy(polygon, xy[:, 0], xy[:, 1])
    floor = hit[down]
    unseen = float(polygon.difference(view_footprint(pose, SPEC)).area)
    common, union = area[floor & inside].sum(), area[floor | inside].sum() + unseen
    iou = 1.0 if union == 0 else common / union
    outside = floor & ~inside
    excess = -np.inf
    if outside.any():
        size = _pixel_footprint(down[outside], pose)
        distance = shapely.distance(polygon, shapely.points(xy[outside]))
        excess = float((distance - size).max())
    total, truth = area[floor].sum(), area[inside].sum()
    return {"iou": float(iou), "precision": float(common / total) if total else 1.0,
            "recall": float(common / truth) if truth else 1.0, "floor_area_m2": float(total),
            "unseen_truth_m2": unseen,
            "n_floor": int(floor.sum()), "n_outside": int(outside.sum()),
            "worst_excess_m": excess}


def floor_agreement(renderer: DepthRenderer, scene: Scene, pose: Pose) -> dict:
    """One frame's floor hits against its ``observed_floor`` (see :func:`compare_floor`)."""
    return compare_floor(floor_hits(renderer, pose), pose, observed_floor(scene, pose, SPEC))


def _pixel_footprint(pixel: np.ndarray, pose: Pose) -> np.ndarray:
    """The longer diagonal (metres) of each pixel's patch of floor, from its corner rays."""
    v, u = np.divmod(pixel, SPEC.width)
    rotation = pose.camera_to_world()
    corners = []
    for du, dv in ((-0.5, -0.5), (0.5, 0.5), (0.5, -0.5), (-0.5, 0.5)):
        cam = np.column_stack([(u + du - SPEC.cx) / SPEC.fx, -(v + dv - SPEC.cy) / SPEC.fy,
                               -np.ones(len(u))])
        world = cam @ rotation.T
        t = pose.height_m / -np.minimum(world[:, 2], -1e-12)
        corners.append(t[:, None] * world[:, :2])
    return np.maximum(np.hypot(*(corners[0] - corners[1]).T),
                      np.hypot(*(corners[2] - corners[3]).T))


def _check_scene(name: str, frames: str = "all") -> list[dict]:
    scene, renderer = _renderer(name)
    results = []
    for trajectory in scene.trajectories:
        poses = list(enumerate(trajectory.poses))
        if frames == "some" and len(poses) > 3:
            poses = [poses[0], poses[len(poses) // 2], poses[-1]]
        for k, pose in poses:
            result = floor_agreement(renderer, scene, pose)
            results.append(result)
            where = f"{name} {trajectory.name}[{k}]"
            assert result["n_floor"] > 1000, where          # each frame sees floor
            assert result["iou"] >= MIN_IOU, (where, result)
            assert result["worst_excess_m"] <= 0.0, (where, result)
    return results


@pytest.mark.slow
@pytest.mark.parametrize("name", list_scenes())
def test_builtin_scene_floor_hits_agree_with_the_ground_truth(name):
    results = _check_scene(name)
    assert len(results) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("seed", PROCEDURAL_SEEDS)
def test_twenty_procedural_seeds_agree_with_the_ground_truth(seed):
    _check_scene(f"procedural:{seed}", "all" if ALL_FRAMES else "some")


@pytest.mark.slow
@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.stem)
def test_library_scenes_agree_with_the_ground_truth(path):
    # furniture (tables, chairs, desks, shelves off the floor), thresholds, pillars, a door in
    # an interior wall and doors in the outline (the scene ends beyond them)
    assert len(_check_scene(str(path))) >= 10


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_furnished_apartments_agree_with_the_ground_truth(seed):
    _check_scene(f"apartment:{seed}", "all" if ALL_FRAMES else "some")


def test_furniture_and_outline_doors_agree_and_a_wrong_truth_is_caught():
    # A frame of the cluttered office looking under a desk, and one of the corridor
    # looking past its outline doors: the truth agrees; the truth that takes the table top's
    # footprint from the floor (z0_m ignored), or counts floor beyond an outline door, fails.
    from shapely.geometry import Polygon

    from scenes.ground_truth import view_footprint

    office = str(LIBRARY[[p.stem for p in LIBRARY].index("cluttered_office")])
    scene, renderer = _renderer(office)
    pose = scene.trajectory().poses[5]
    hits = floor_hits(renderer, pose)
    truth = observed_floor(scene, pose, SPEC)
    good = compare_floor(hits, pose, truth)
    assert good["iou"] >= MIN_IOU and good["worst_excess_m"] <= 0, good
    top = next(o for o in scene.obstacles if o.name == "desk-2-top")
    assert top.z0_m > 0 and truth.intersection(top.footprint()).area > 0.1   # floor under it
    solid_top = truth.difference(top.footprint())
    assert compare_floor(hits, pose, solid_top)["iou"] < 0.95

    corridor = str(LIBRARY[[p.stem for p in LIBRARY].index("long_corridor")])
    scene, renderer = _renderer(corridor)
    for pose in scene.trajectory().poses:
        beyond = view_footprint(pose, SPEC).difference(Polygon(scene.outline).buffer(0.2))
        if beyond.area > 0.5:
            break
    truth = observed_floor(scene, pose, SPEC)
    hits = floor_hits(renderer, pose)
    assert compare_floor(hits, pose, truth)["iou"] >= MIN_IOU
    assert compare_floor(hits, pose, truth.union(beyond))["iou"] < 0.9


def test_truth_no_pixel_sees_counts_as_a_miss():
    # The whole free floor of the L-room as the "truth" of one frame: the floor outside the
    # view has no pixel, and the proof must count it missed (two-sided), not ignore it.
    from scenes.ground_truth import free_floor

    scene, renderer = _renderer("l_room-v1")
    pose = scene.trajectory().poses[1]
    hits = floor_hits(renderer, pose)
    truth = observed_floor(scene, pose, SPEC)
    everything = free_floor(scene)
    result = compare_floor(hits, pose, everything)
    assert result["unseen_truth_m2"] > 1.0
    assert result["iou"] < 0.8
    assert compare_floor(hits, pose, truth)["unseen_truth_m2"] < 0.01


def test_the_agreement_detects_a_wrong_ground_truth():
    # A frame of the L-shaped room that looks past the re-entrant corner, scored against two
    # wrong polygons: the truth moved 3 cm, and the truth without the walls' shadows (what a
    # clip to the outline gives). Both must fail: the test can tell them from the truth.
    from shapely.affinity import translate

    from scenes.ground_truth import free_floor, shadows, view_footprint

    scene, renderer = _renderer("l_room-v1")
    pose = scene.trajectory().poses[1]
    hits = floor_hits(renderer, pose)
    truth = observed_floor(scene, pose, SPEC)
    good = compare_floor(hits, pose, truth)
    assert good["iou"] >= MIN_IOU and good["worst_excess_m"] <= 0
    moved = compare_floor(hits, pose, translate(truth, 0.03, 0.0))
    assert moved["iou"] < MIN_IOU and moved["worst_excess_m"] > 0.0
    unoccluded = view_footprint(pose, SPEC).intersection(free_floor(scene)) \
        .difference(shadows(scene, pose))
    assert unoccluded.area > truth.area + 0.1
    assert compare_floor(hits, pose, unoccluded)["iou"] < 0.98


def test_pixel_areas_add_up_to_the_hand_computed_trapezoid():
    # A level sensor 1 m high in an empty 20 x 20 m room: the floor it sees is the trapezoid
    # between the depths where the lowest ray (21.5 deg down) meets the floor and 3.5 m, within
    # the side planes |y| <= x tan(28.5 deg). The pixel areas must add up to it.
    scene = Scene("big", ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)), 2.5)
    pose = Pose(0.0, 0.0, 0.0, 1.0, 0.0)
    renderer = DepthRenderer(scene, SPEC)
    result = floor_agreement(renderer, scene, pose)
    near = 1.0 / np.tan(np.radians(21.5))
    far, tan_h = 3.5, np.tan(np.radians(28.5))
    trapezoid = tan_h * (far ** 2 - near ** 2)
    assert observed_floor(scene, pose, SPEC).area == pytest.approx(trapezoid, rel=1e-9)
    assert result["iou"] >= 0.9999
    assert result["floor_area_m2"] == pytest.approx(trapezoid, rel=5e-3)

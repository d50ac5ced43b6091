"""The translation along parallel walls from their segment ends (issue 11, mapping.pose)."""

import json
import math

import numpy as np
import pytest

from kinect_model.ply import write_ply
from mapping.floor import levelling_rotation
from mapping.params import DecimationParams, PipelineParams, WallParams
from mapping.pipeline import map_capture
from mapping.pose import SegmentEnd, SegmentEndParams, along_wall_offset, wall_segment_ends

WIDTH, HEIGHT = 160, 120
HEIGHT_M, TILT_DEG = 0.64, -15.0
FRONT_WALL = ("x", 4.0, (-9.0, 9.0), (0.0, 3.0))        # x = 4, facing the sensor
DESK = ("x", 3.0, (-3.0, 0.5), (0.0, 0.75))             # a face 1 m before it: real end y = 0.5
PILLAR = ("x", 3.0, (-0.2, 0.2), (0.0, 3.0))            # hides the wall behind it


def _camera(y: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world rotation (Kinect axes: x right, y up, z back) and centre of a sensor
    at (0, y) facing world +x, tilted TILT_DEG."""
    tilt = math.radians(TILT_DEG)
    forward = np.array([math.cos(tilt), 0.0, math.sin(tilt)])
    right = np.array([0.0, -1.0, 0.0])
    return np.column_stack([right, np.cross(right, forward), -forward]), \
        np.array([0.0, y, HEIGHT_M])


def _depth_points(y: float, boxes) -> np.ndarray:
    """Ray-cast the floor and axis-aligned rectangles ``(axis, value, (lo, hi), (zlo, zhi))``
    (all facing -x here); the organized (HEIGHT, WIDTH, 3) camera-frame points, NaN = none."""
    rotation, centre = _camera(y)
    f = 0.5 * WIDTH / math.tan(math.radians(28.5))
    u, v = np.meshgrid(np.arange(WIDTH) + 0.5 - WIDTH / 2, np.arange(HEIGHT) + 0.5 - HEIGHT / 2)
    rays_cam = np.stack([u / f, -v / f, -np.ones_like(u)], axis=-1)
    rays = rays_cam @ rotation.T
    best = np.full(u.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -centre[2] / rays[..., 2]                    # the floor z = 0
        best = np.where(t > 0, t, best)
        for _, x, (lo, hi), (zlo, zhi) in boxes:
            t = (x - centre[0]) / rays[..., 0]
            hit = centre + t[..., None] * rays
            inside = (t > 0) & (hit[..., 1] >= lo) & (hit[..., 1] <= hi) & \
                (hit[..., 2] >= zlo) & (hit[..., 2] <= zhi)
            best = np.where(inside & (t < best), t, best)
    points = best[..., None] * rays_cam
    points[~np.isfinite(best) | (best > 12)] = np.nan
    return points


def _frame(y: float, boxes, rng=None) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and the pixel grid's faces (m, 3) without depth jumps."""
    grid = _depth_points(y, boxes)
    if rng is not None:
        grid = grid + rng.normal(0, 0.002, grid.shape)
    index = np.arange(HEIGHT * WIDTH).reshape(HEIGHT, WIDTH)
    depth = -grid[..., 2]
    faces = []
    for a, b, c in ((index[:-1, :-1], index[1:, :-1], index[:-1, 1:]),
                    (index[:-1, 1:], index[1:, :-1], index[1:, 1:])):
        tri = np.stack([a.ravel(), b.ravel(), c.ravel()], axis=1)
        d = depth.ravel()[tri]
        ok = np.all(np.isfinite(d), axis=1) & (d.max(axis=1) - d.min(axis=1) < 0.05 * d.min(axis=1))
        faces.append(tri[ok])
    faces = np.concatenate(faces)
    used = np.unique(faces)
    remap = np.full(HEIGHT * WIDTH, -1)
    remap[used] = np.arange(len(used))
    return grid.reshape(-1, 3)[used], remap[faces]


def _ends(y: float, boxes) -> list[SegmentEnd]:
    vertices, _ = _frame(y, boxes)
    rotation, _ = _camera(y)
    floor_cam = np.append(rotation.T @ [0.0, 0.0, 1.0], HEIGHT_M)
    walls = np.array([np.append(rotation.T @ [-1.0, 0.0, 0.0], x) for x in
                      sorted({b[1] for b in boxes}, reverse=True)])
    return wall_segment_ends(vertices, walls, levelling_rotation(floor_cam[:3]), floor_cam)


def test_segment_ends_are_told_from_the_border_and_occlusions():
    # The wall (plane 0, x = 4) behind the desk face (plane 1, x = 3): both run out of the
    # image on the left; the desk ends at y = 0.5, beyond it the farther wall.
    ends = _ends(0.0, [FRONT_WALL, DESK])
    desk = {e.kind: e for e in ends if e.plane == 1}
    assert sorted(desk) == ["border", "end"]
    # the levelled frame (as the map frame): x backwards, y to the right
    np.testing.assert_allclose(desk["end"].point, [-3.0, -0.5], atol=0.01)
    np.testing.assert_allclose(desk["end"].outward, [0.0, -1.0], atol=1e-3)
    assert {e.kind for e in ends if e.plane == 0} == {"border"}
    # Nothing beside the desk's end within range (no wall behind it): had it gone on, it
    # would have been seen; an end too.
    alone = sorted(_ends(0.0, [DESK]), key=lambda e: e.kind)
    assert [(e.kind, e.real) for e in alone] == [("border", False), ("missing", True)]
    # A pillar hides part of the wall: the wall's ends at the pillar are occlusions, the
    # pillar's own are ends.
    ends = _ends(0.0, [FRONT_WALL, PILLAR])
    assert sorted(e.kind for e in ends if e.plane == 0) == ["border", "border", "occluded",
                                                             "occluded"]
    pillar = sorted((e for e in ends if e.plane == 1), key=lambda e: e.point[1])
    assert [e.kind for e in pillar] == ["end", "end"]
    np.testing.assert_allclose([e.point[1] for e in pillar], [-0.2, 0.2], atol=0.01)
    assert all(e.real for e in pillar) and not any(e.real for e in ends if e.plane == 0)


def test_along_wall_offset_from_a_shared_end_and_none_without():
    ends_a, ends_b = _ends(0.0, [FRONT_WALL, DESK]), _ends(0.3, [FRONT_WALL, DESK])
    # b is 0.3 m to the left of a (y = -0.3 levelled); start from -0.22 (8 cm short)
    offset, n = along_wall_offset(ends_a, ends_b, [(0, 0), (1, 1)], np.eye(2),
                                  np.array([0.0, -0.22]), np.array([0.0, 1.0]))
    assert n == 1 and offset == pytest.approx(-0.08, abs=0.01)
    # Only the wall, cut by the image border on both sides: nothing fixes the direction.
    wall_a, wall_b = _ends(0.0, [FRONT_WALL]), _ends(0.3, [FRONT_WALL])
    assert {e.kind for e in wall_a + wall_b} == {"border"}
    assert along_wall_offset(wall_a, wall_b, [(0, 0)], np.eye(2), np.array([0.0, -0.22]),
                             np.array([0.0, 1.0])) == (None, 0)
    with pytest.raises(ValueError, match="direction"):
        along_wall_offset(ends_a, ends_b, [(1, 1)], np.eye(2), np.zeros(2), np.zeros(2))


def _write_capture(folder, boxes, odometry_y):
    rng = np.random.default_rng(3)
    (folder / "frames").mkdir(parents=True)
    frames = []
    for k, (y, odo) in enumerate([(0.0, [0.0, 0.0]), (0.3, [0.03, -odometry_y])]):
        vertices, faces = _frame(y, boxes, rng)
        write_ply(folder / f"frames/f{k}.ply", vertices, faces)
        frames.append({"file": f"frames/f{k}.ply",
                       "odometry": {"translation_m": odo, "rotation_deg": 0.0}})
    (folder / "capture.json").write_text(json.dumps({"schema_version": 1, "frames": frames}))


@pytest.mark.parametrize("boxes, source, expected_y", [
    ([FRONT_WALL, DESK], "planes+ends", -0.30),      # the desk's end fixes it
    ([FRONT_WALL], "planes+odometry", -0.22),        # nothing does: the odometry's
])
def test_pipeline_takes_the_translation_along_parallel_walls_from_their_ends(
        tmp_path, boxes, source, expected_y):
    # The sensor steps 0.3 m to its left along the walls; the odometry says 0.22 m and 3 cm
    # back (the map frame: x backwards, y to the right of the first sensor).
    _write_capture(tmp_path / "cap", boxes, odometry_y=0.22)
    params = PipelineParams(decimation=DecimationParams(enabled=False), pose_source="planes")
    frame = map_capture(tmp_path / "cap", params).frames[1]
    assert frame.pose["translation_from"] == source
    sources = [c["from"] for c in frame.pose["translation_components"]]
    assert sources == ["floor", "walls", source.split("+")[1].replace("ends", "wall_ends")]
    np.testing.assert_allclose(frame.translation_m, [0.0, expected_y], atol=0.01)


@pytest.mark.parametrize("kwargs, match", [
    ({"floor_cam": np.zeros(3)}, "floor_cam"),
    ({"rotation_cam_to_lev": np.eye(2)}, "rotation_cam_to_lev"),
])
def test_segment_ends_refuse_bad_input(kwargs, match):
    args = {"vertices_cam": np.zeros((10, 3)) - [0, 0, 1], "planes_cam": [[0, 0, 1, 1.0]],
            "rotation_cam_to_lev": np.eye(3), "floor_cam": np.array([0, 1.0, 0, 0.6])}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        wall_segment_ends(**args)


@pytest.mark.parametrize("kwargs, match", [
    ({"distance_m": 0.0}, "distance_m"),
    ({"border_margin": -0.1}, "border_margin"),
    ({"end_rank": 0}, "end_rank"),
    ({"min_points": 5}, "end_rank <= min_points"),
])
def test_segment_end_params_refuse_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SegmentEndParams(**kwargs)


def test_segment_end_options_reach_the_ends():
    # The desk's ends with the defaults; none when a segment needs more points than the
    # frame has, or when the wall test's height starts above the 0.75 m desk.
    vertices, _ = _frame(0.0, [FRONT_WALL, DESK])
    rotation, _ = _camera(0.0)
    floor_cam = np.append(rotation.T @ [0.0, 0.0, 1.0], HEIGHT_M)
    walls = np.array([np.append(rotation.T @ [-1.0, 0.0, 0.0], x) for x in (4.0, 3.0)])
    levelling = levelling_rotation(floor_cam[:3])
    kinds = {e.kind for e in wall_segment_ends(vertices, walls, levelling, floor_cam,
                                               indices=[1])}
    assert kinds == {"border", "end"}
    assert wall_segment_ends(vertices, walls, levelling, floor_cam, indices=[1],
                             params=SegmentEndParams(min_points=len(vertices) + 1)) == []
    assert wall_segment_ends(vertices, walls, levelling, floor_cam, indices=[1],
                             walls=WallParams(min_height_m=1.0)) == []


def _match_pose_walls(planes_a, planes_b, prior_deg, translation_a, translation_b,
                      rotation_a_deg, params):
    """The pose path's wall pairing (mapping.pipeline.map_frame's call)."""
    from mapping.merge import match_walls

    return match_walls(planes_a, planes_b, prior_deg=prior_deg,
                       gate_deg=params.pose.match_gate_deg,
                       max_tilt_deg=params.merge.wall_max_tilt_deg,
                       translation_a=translation_a, translation_b=translation_b,
                       rotation_a_deg=rotation_a_deg,
                       max_offset_residual_m=params.pose.match_offset_gate_m,
                       assignment="global")


def test_pose_walls_are_assigned_by_least_misfit():
    floor = [0.0, 0.0, 1.0, 0.64]
    planes_a = np.array([floor, [0.0, 1.0, 0.0, 1.2], [1.0, 0.0, 0.0, 2.0]])
    # a radiator 17 cm before the wall, listed first: the wall still pairs with the wall
    planes_b = np.array([floor, [0.0, 1.0, 0.0, 1.034], [0.0, 1.0, 0.0, 1.2],
                         [1.0, 0.0, 0.0, 1.98]])
    matches = _match_pose_walls(planes_a, planes_b, 0.0, [0.0, 0.0], [0.0, 0.0], 0.0,
                                PipelineParams())
    assert sorted((m.plane_a, m.plane_b) for m in matches) == [(1, 2), (2, 3)]
    # a wall turned further than the gate from the odometry's turn is no partner
    assert _match_pose_walls(planes_a[:2], planes_b[:3], 30.0, [0.0, 0.0], [0.0, 0.0], 0.0,
                             PipelineParams()) == []

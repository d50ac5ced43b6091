"""The whole pipeline on a tiny synthetic capture whose floor area is known."""

import dataclasses
import json
import time

import numpy as np
import pytest

from kinect_model.errors import NoFloorFound
from kinect_model.ply import write_ply
from mapping.map_io import read_artifacts
from mapping.params import (CommonPointsParams, DecimationParams, FloorParams, PipelineParams,
                            RasterParams)
from mapping.pipeline import STAGES, map_capture, read_map, write_map
from mapping.synthetic import camera_axes_in_levelled, grid_mesh, weld_meshes

HEIGHT = 0.64
WALL_X = -3.5          # map frame: the far wall, 3.5 m in front of the first sensor
# Frame k: (translation [tx, ty] in the map frame, tilt in degrees, nearest floor seen, m).
FRAMES = [((0.0, 0.0), -10.0, 1.0), ((-0.5, 0.0), -5.0, 1.0)]
# Union of the floor seen: x in [-3.5, -1.0], y in [-1, 1].
KNOWN_AREA_M2 = 2.5 * 2.0


def _frame_mesh(translation, tilt_deg, near_m, rng, cell=0.05):
    """Floor + far wall in the sensor's levelled frame, then in its Kinect camera frame."""
    wall_x = WALL_X - translation[0]                  # local x of the wall
    depth = -near_m - wall_x
    floor = grid_mesh([wall_x, -1.0, -HEIGHT], [depth, 0, 0], [0, 2.0, 0],
                      round(depth / cell), round(2.0 / cell))             # normal +z
    wall = grid_mesh([wall_x, -1.0, -HEIGHT], [0, 2.0, 0], [0, 0, 1.2],
                     round(2.0 / cell), round(1.2 / cell))               # normal +x
    vertices, faces = weld_meshes(floor, wall)
    vertices = vertices + rng.normal(0.0, 0.001, size=vertices.shape)
    return vertices @ camera_axes_in_levelled(tilt_deg), faces          # p_cam = M.T p_lev


def _write_capture(folder, frames=FRAMES, wall_only=()):
    rng = np.random.default_rng(0)
    (folder / "frames").mkdir(parents=True)
    entries = []
    for k, (translation, tilt, near) in enumerate(frames):
        vertices, faces = _frame_mesh(translation, tilt, near, rng)
        if k in wall_only:
            normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                               vertices[faces[:, 2]] - vertices[faces[:, 0]])
            faces = faces[np.abs(normals[:, 1]) < 0.5 * np.linalg.norm(normals, axis=1)]
        name = f"frames/frame_{k:03d}.ply"
        write_ply(folder / name, vertices, faces)
        entries.append({"file": name, "odometry": {"translation_m": list(translation),
                                                   "rotation_deg": 0.0}})
    manifest = {"schema_version": 1, "kind": "synthetic", "frames": entries}
    (folder / "capture.json").write_text(json.dumps(manifest))
    return folder


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return _write_capture(tmp_path_factory.mktemp("capture"))


@pytest.mark.parametrize("target_faces", [6000, 2000])   # without and with real decimation
def test_mapped_floor_area_matches_the_known_area(capture, target_faces):
    calls = []
    params = PipelineParams(decimation=DecimationParams(target_faces=target_faces))
    start = time.perf_counter()
    result = map_capture(capture, params, progress=lambda i, n: calls.append((i, n)))
    elapsed = time.perf_counter() - start

    assert result.floor_area_m2 == pytest.approx(KNOWN_AREA_M2, rel=0.05)
    assert result.warnings == []
    assert calls == [(0, 2), (1, 2)]
    for frame in result.frames:
        assert frame.sensor_height_m == pytest.approx(HEIGHT, abs=0.005)
        assert frame.n_faces_decimated <= max(target_faces, frame.n_faces)
        assert len(frame.planes) >= 2
    x_min, y_min, x_max, y_max = result.floor_geometry.bounds
    assert (x_min, x_max) == (pytest.approx(-3.5, abs=0.06), pytest.approx(-1.0, abs=0.06))
    assert (y_min, y_max) == (pytest.approx(-1.0, abs=0.06), pytest.approx(1.0, abs=0.06))
    assert set(result.timings_s["total"]) == set(STAGES) | {"all"}
    assert elapsed < 10.0


def test_map_folder_round_trip(capture, tmp_path):
    result = map_capture(capture)
    json_path, png_path = write_map(result, tmp_path / "map")
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = read_map(tmp_path / "map")
    assert data["schema_version"] == 1
    assert data["floor_area_m2"] == pytest.approx(result.floor_area_m2)
    assert data["floor_geometry"].area == pytest.approx(result.floor_area_m2)
    np.testing.assert_allclose(data["contour_m"], result.contour_m)
    np.testing.assert_array_equal(data["raster"]["mask"], result.raster.mask)
    assert data["frames"][1]["translation_m"] == [-0.5, 0.0]
    assert data["frames"][1]["estimated_rotation_deg"] == pytest.approx(0.0, abs=1.0)
    assert not list((tmp_path / "map").glob("*.tmp"))


def test_rotation_from_planes_agrees_with_odometry(capture):
    result = map_capture(capture, PipelineParams(rotation_source="planes"))
    assert result.frames[1].rotation_deg == pytest.approx(0.0, abs=1.0)
    assert result.frames[1].rotation_from == "planes" and result.notes == []
    used = [m for m in result.frames[1].rotation_matches if m["used"]]
    assert len(used) == 1 and result.frames[1].planes[used[0]["plane"]][2] == pytest.approx(
        np.cos(np.radians(5.0)), abs=0.01)                 # the far wall, seen at -5 deg tilt
    assert result.floor_area_m2 == pytest.approx(KNOWN_AREA_M2, rel=0.05)


def test_a_frame_without_floor_is_skipped_with_a_warning(tmp_path):
    capture = _write_capture(tmp_path / "one_wall", wall_only={1})
    result = map_capture(capture)
    assert len(result.warnings) == 1 and "frame 1 (frames/frame_001.ply) skipped" in \
        result.warnings[0]
    assert result.frames[1].skipped is not None and result.frames[1].floor_plane is None
    assert result.floor_area_m2 == pytest.approx(2.5 * 2.0, rel=0.05)   # frame 0 sees it all


def test_walls_only_capture_has_no_floor(tmp_path):
    capture = _write_capture(tmp_path / "walls", wall_only={0, 1})
    with pytest.raises(NoFloorFound, match="no floor found in any of 2 frames"):
        map_capture(capture)


def test_artifacts_are_kept_on_request_and_round_trip(capture, tmp_path):
    result = map_capture(capture, keep_artifacts=True)
    frame = result.frames[1]
    art = frame.artifacts
    assert art.vertices.shape == (len(art.plane_labels), 3)
    assert art.faces.shape == (frame.n_faces_decimated, 3)
    assert len(art.floor_faces) == frame.n_floor_faces
    assert art.kept_after_common_removal.sum() == frame.n_floor_faces_kept
    # Floor vertices in the map frame sit at z = -height, and the floor faces are the floor.
    floor_z = art.vertices[art.faces[art.floor_faces]][..., 2]
    np.testing.assert_allclose(floor_z, -HEIGHT, atol=0.006)
    assert set(np.unique(art.plane_labels)) <= set(range(-1, len(frame.planes)))
    write_map(result, tmp_path / "map", artifacts=True)
    back = read_artifacts(tmp_path / "map")
    assert sorted(back) == [0, 1]
    np.testing.assert_array_equal(back[1].floor_faces, art.floor_faces)
    np.testing.assert_array_equal(back[1].kept_after_common_removal,
                                  art.kept_after_common_removal)
    assert map_capture(capture).frames[0].artifacts is None
    with pytest.raises(ValueError, match="keep_artifacts=True"):
        write_map(map_capture(capture), tmp_path / "other", artifacts=True)


def test_common_points_removal_drops_the_overlap_but_not_the_map(capture, tmp_path):
    on = map_capture(capture)
    off = map_capture(capture, PipelineParams(common_points=CommonPointsParams(enabled=False)))
    # Frame 1 (0.5 m further on) sees only floor frame 0 saw: almost all of it is dropped.
    assert on.frames[1].n_floor_faces_kept < 0.2 * on.frames[1].n_floor_faces
    assert off.frames[1].n_floor_faces_kept is None
    assert on.floor_area_m2 == pytest.approx(off.floor_area_m2, rel=0.01)
    write_map(on, tmp_path / "map")
    data = json.loads((tmp_path / "map" / "map.json").read_text())
    assert data["params"]["common_points"]["enabled"] is True
    assert data["frames"][1]["n_floor_faces_kept"] == on.frames[1].n_floor_faces_kept
    assert len(data["contour_subpixel_m"]) > 4 and data["contour_holes_m"] == []
    assert data["frames"][0]["seed"]["case"] == 2            # camera-frame floor: x and z


def test_manifest_tilt_levels_a_frame_without_a_floor_plane(tmp_path):
    folder = _write_capture(tmp_path / "tilted")
    manifest = json.loads((folder / "capture.json").read_text())
    for entry, (_, tilt, _) in zip(manifest["frames"], FRAMES):
        entry["tilt_deg"], entry["height_m"] = tilt, HEIGHT
    (folder / "capture.json").write_text(json.dumps(manifest))
    strict = PipelineParams(floor=FloorParams(max_tilt_deg=1.0))      # no plane qualifies
    result = map_capture(folder, strict)
    assert [f.levelling for f in result.frames] == ["manifest_tilt", "manifest_tilt"]
    assert result.floor_area_m2 == pytest.approx(KNOWN_AREA_M2, rel=0.05)
    assert len(result.warnings) == 2 and "levelled from the manifest" in result.warnings[0]
    with pytest.raises(NoFloorFound, match="no floor found"):
        map_capture(folder, PipelineParams(floor=FloorParams(max_tilt_deg=1.0,
                                                             fallback="skip")))


# A turn (thesis 2.5): the sensor stays put and turns 20 deg left twice while its odometry reports
# 27 deg per step, 7 deg too much (the match gate is 10 deg, so each step's walls still match;
# the odometry's heading drifts 14 deg by the last frame, beyond the gate).
TURN_TRUE_DEG = (0.0, 20.0, 40.0)
TURN_ODOMETRY_DEG = (0.0, 27.0, 54.0)


def _rz(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _write_turn_capture(folder):
    """A floor, a far wall (x = -3.5) and a side wall (y = 1.5) in the map frame, seen by a
    sensor at the origin turned by TURN_TRUE_DEG (p_map = Rz(yaw) p_levelled)."""
    floor = grid_mesh([-3.5, -1.5, -HEIGHT], [2.5, 0, 0], [0, 3.0, 0], 25, 30)
    far = grid_mesh([-3.5, -1.5, -HEIGHT], [0, 3.0, 0], [0, 0, 1.2], 30, 12)
    side = grid_mesh([-3.5, 1.5, -HEIGHT], [0, 0, 1.2], [2.5, 0, 0], 12, 25)
    vertices_map, faces = weld_meshes(weld_meshes(floor, far), side)
    rng = np.random.default_rng(1)
    (folder / "frames").mkdir(parents=True)
    entries = []
    for k, (yaw, odometry) in enumerate(zip(TURN_TRUE_DEG, TURN_ODOMETRY_DEG)):
        levelled = vertices_map @ _rz(yaw)           # Rz(-yaw) p for every row p
        levelled = levelled + rng.normal(0.0, 0.001, size=levelled.shape)
        name = f"frames/frame_{k:03d}.ply"
        write_ply(folder / name, levelled @ camera_axes_in_levelled(-10.0), faces)
        entries.append({"file": name, "odometry": {"translation_m": [0.0, 0.0],
                                                   "rotation_deg": odometry}})
    (folder / "capture.json").write_text(json.dumps({"schema_version": 1, "kind": "real",
                                                     "frames": entries}))
    return folder


def test_plane_rotation_is_previous_plus_estimated_not_the_drifting_odometry(tmp_path):
    capture = _write_turn_capture(tmp_path / "turn")
    result = map_capture(capture, PipelineParams(rotation_source="planes"))
    write_map(result, tmp_path / "map")
    frames = json.loads((tmp_path / "map" / "map.json").read_text())["frames"]
    assert [f["rotation_from"] for f in frames[1:]] == ["planes", "planes"]
    for k in (1, 2):
        # the thesis's step: this frame's rotation is the previous one plus the wall estimate
        assert frames[k]["rotation_deg"] == pytest.approx(
            frames[k - 1]["rotation_deg"] + frames[k]["estimated_rotation_deg"], abs=1e-9)
        assert frames[k]["estimated_rotation_deg"] == pytest.approx(20.0, abs=0.5)
        assert frames[k]["rotation_deg"] == pytest.approx(TURN_TRUE_DEG[k], abs=0.5)
        assert abs(frames[k]["rotation_deg"] - TURN_ODOMETRY_DEG[k]) > 6.0
        # map.json's fingerprint records what was used, and from where
        assert frames[k]["fingerprint"]["rotation"] == {
            "used_deg": pytest.approx(frames[k]["rotation_deg"], abs=1e-5), "source": "planes",
            "estimated_deg": pytest.approx(frames[k]["estimated_rotation_deg"], abs=1e-5)}
    # with the odometry's rotation the same capture is merged 7 and 14 deg off
    odometry = map_capture(capture, PipelineParams(rotation_source="odometry"))
    assert [f.rotation_deg for f in odometry.frames] == list(TURN_ODOMETRY_DEG)
    assert [f.rotation_from for f in odometry.frames] == ["odometry"] * 3


def test_ransac_consensus_is_the_points_within_the_threshold():
    """Thesis 2.3.1: a point is in a plane's consensus set when it lies within the distance
    threshold (1.5 cm in experiment 2). A slab 2.8 cm above the floor is a plane of its own, not
    part of the floor's consensus (it would be at twice the threshold)."""
    from mapping.params import RansacParams
    from mapping.ransac import find_planes

    xs, zs = np.meshgrid(np.linspace(-1.0, 1.0, 30), np.linspace(-3.0, -1.0, 30))
    floor = np.column_stack([xs.ravel(), np.full(xs.size, -0.6), zs.ravel()])
    box = (np.abs(floor[:, 0]) < 0.35) & (np.abs(floor[:, 2] + 2.0) < 0.35)
    floor = floor[~box]                                   # the slab stands on the floor here
    xs, zs = np.meshgrid(np.linspace(-0.3, 0.3, 20), np.linspace(-2.3, -1.7, 20))
    slab = np.column_stack([xs.ravel(), np.full(xs.size, -0.572), zs.ravel()])
    planes = find_planes(np.concatenate([floor, slab]),
                         RansacParams(distance_threshold_m=0.015, min_consensus_fraction=0.12),
                         np.random.default_rng(0))
    assert len(floor) == 900 - 100
    assert [len(p.inliers) for p in planes] == [800, 400]
    assert sorted(planes[0].inliers.tolist()) == list(range(800))
    assert planes[0].abcd == pytest.approx([0.0, 1.0, 0.0, 0.6], abs=1e-9)


def test_each_frame_is_decimated_to_the_wanted_face_count(capture):
    """Thesis 2.2: every frame is reduced to about ``target_faces`` triangles (not far below:
    half the faces would lose the floor's detail)."""
    result = map_capture(capture, PipelineParams(decimation=DecimationParams(target_faces=1500)))
    for frame in result.frames:
        assert frame.n_faces > 1500
        assert 0.9 * 1500 <= frame.n_faces_decimated <= 1500, frame.n_faces_decimated
        assert frame.fingerprint["decimate"] == {"faces": frame.n_faces_decimated}


def test_common_points_triangle_test_keeps_a_triangle_over_a_hole_of_the_floor_before():
    from mapping.pipeline import remove_common_points

    # the floor before: 2 m x 2 m of 5 cm cells (two triangles each) without a 15 cm square
    cells = []
    for i in range(40):
        for j in range(40):
            if 18 <= i < 21 and 18 <= j < 21:
                continue                                   # the hole, 0.90-1.05 m
            x, y = 0.05 * i, 0.05 * j
            a, b, c, d = (x, y, 0), (x + 0.05, y, 0), (x + 0.05, y + 0.05, 0), (x, y + 0.05, 0)
            cells += [(a, b, c), (a, c, d)]
    before = np.asarray(cells, dtype=float)
    new = np.asarray([[(0.80, 0.80, 0), (1.20, 0.80, 0), (1.00, 1.25, 0)],   # over the hole
                      [(0.20, 0.20, 0), (0.40, 0.20, 0), (0.30, 0.40, 0)]],  # inside the floor
                     dtype=float)
    params = PipelineParams(raster=RasterParams(pixel_size_m=0.05),
                            common_points=CommonPointsParams(test="all_vertices"))  # the thesis's
    by_vertices = remove_common_points(new, before, params)
    by_triangle = remove_common_points(new, before, dataclasses.replace(
        params, common_points=CommonPointsParams(test="triangle")))
    assert by_vertices.tolist() == [False, False]       # all three corners lie on floor before
    assert by_triangle.tolist() == [True, False]         # it covers the hole: kept to fill it

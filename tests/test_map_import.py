"""Maps in: other mappers' map files scored against exact ground truth (eval/map_import.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image
from shapely.geometry import box, mapping

from eval.cli import main
from eval.map_import import (
    MapImportError,
    grid_floor,
    read_floor_map,
    read_map_server,
    score_floor_map,
    to_world,
)
from kinect_model.ply import write_ply

CELL = 0.05
#: An L-shaped observed floor whose edges lie on the 5 cm grid (world frame, metres).
L_SHAPE = shapely.union_all([box(0.3, -0.45, 2.3, 0.55), box(0.3, -0.45, 1.3, 1.55)])
FIRST_POSE = {"x": 1.0, "y": 0.5, "z": 0.64, "yaw_deg": 90.0, "tilt_deg": -10.0}


def _capture(folder: Path, observed, free) -> Path:
    """A capture folder holding just what scoring reads: true poses and ground truth."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "capture.json").write_text(json.dumps({
        "schema_version": 1, "kind": "simulated",
        "frames": [{"file": "frames/frame_000.ply", "true_pose": FIRST_POSE,
                    "odometry": {"translation_m": [0, 0], "rotation_deg": 0}}]}))
    features = [{"type": "Feature", "properties": {"name": name}, "geometry": mapping(g)}
                for name, g in (("free_floor", free), ("observed_floor", observed))]
    (folder / "ground_truth.geojson").write_text(json.dumps(
        {"type": "FeatureCollection", "features": features}))
    return folder


def _map_server(folder: Path, free: np.ndarray, origin, *, name: str = "map",
                negate: int = 0, extra: str = "") -> Path:
    """A map_server map: free cells 254, occupied 0, as the map_saver writes them."""
    values = np.where(free, 0 if negate else 254, 254 if negate else 0).astype(np.uint8)
    Image.fromarray(values).save(folder / f"{name}.pgm")
    path = folder / f"{name}.yaml"
    path.write_text(f"image: {name}.pgm\nresolution: {CELL}\norigin: [{origin[0]}, {origin[1]}, "
                    f"0.0]\nnegate: {negate}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
                    + extra)
    return path


def _draw(truth, cell: float = CELL, margin: int = 3):
    """Cells whose centres lie in ``truth``: the grid image (row 0 on top) and its origin."""
    x0, y0, x1, y1 = truth.bounds
    x0, y0 = math.floor(x0 / cell) * cell - margin * cell, math.floor(y0 / cell) * cell \
        - margin * cell
    width = int(math.ceil((x1 - x0) / cell)) + margin
    height = int(math.ceil((y1 - y0) / cell)) + margin
    xs = x0 + (np.arange(width) + 0.5) * cell
    ys = y0 + (height - 1 - np.arange(height) + 0.5) * cell
    grid_x, grid_y = np.meshgrid(xs, ys)
    return shapely.contains_xy(truth, grid_x, grid_y), (x0, y0)


@pytest.fixture()
def l_capture(tmp_path) -> Path:
    return _capture(tmp_path / "cap", L_SHAPE, box(-1, -1, 4, 4))


def test_grid_floor_is_the_free_cells():
    free = np.zeros((4, 5), dtype=bool)
    free[1:3, 1:4] = True          # rows 1-2 from the top = y cells 1-2 from the bottom
    floor = grid_floor(free, 0.5, (10.0, 20.0))
    assert floor.equals(box(10.5, 20.5, 12.0, 21.5))
    turned = grid_floor(free, 0.5, (0.0, 0.0), math.pi / 2)
    assert turned.symmetric_difference(box(-1.5, 0.5, -0.5, 2.0)).area < 1e-12


def test_hand_drawn_map_server_map_scores_zero(l_capture, tmp_path):
    free, origin = _draw(L_SHAPE)
    score = score_floor_map(l_capture, _map_server(tmp_path, free, origin))
    assert score.boundary_error_cm == pytest.approx(0.0, abs=1e-6)
    assert score.iou == pytest.approx(1.0)
    assert score.false_floor_m2 == pytest.approx(0.0, abs=1e-9)


def test_the_same_grid_one_cell_over_has_hausdorff95_of_one_cell(l_capture, tmp_path):
    free, (x0, y0) = _draw(L_SHAPE)
    score = score_floor_map(l_capture, _map_server(tmp_path, free, (x0 + CELL, y0)))
    assert score.hausdorff95_cm == pytest.approx(CELL * 100, abs=1e-3)
    # the L shifted 5 cm along x: a 0.05 x 1 m and a 0.05 x 1 m strip leave the truth
    assert score.false_floor_m2 == pytest.approx(0.0, abs=1e-9)   # free floor is wider
    assert score.iou == pytest.approx((3.0 - 0.1) / (3.0 + 0.1))


def test_a_real_scenes_truth_drawn_into_a_grid_scores_within_half_a_cell(tmp_path):
    from scenes.builtin import get_scene
    from scenes.ground_truth import ground_truth_geojson, load_ground_truth

    from kinect_model.spec import KinectSpec

    scene = get_scene("classroom")
    poses = scene.trajectory(None).poses
    folder = tmp_path / "cap"
    folder.mkdir()
    (folder / "ground_truth.geojson").write_text(json.dumps(
        ground_truth_geojson(scene, poses, KinectSpec())))
    truth = load_ground_truth(folder / "ground_truth.geojson")
    pose = poses[0]
    (folder / "capture.json").write_text(json.dumps({"schema_version": 1, "frames": [
        {"file": "x.ply", "true_pose": {"x": pose.x, "y": pose.y, "z": pose.height_m,
                                        "yaw_deg": pose.yaw_deg, "tilt_deg": pose.tilt_deg}}]}))
    free, origin = _draw(truth["observed_floor"])
    score = score_floor_map(folder, _map_server(tmp_path, free, origin))
    assert 0 < score.boundary_error_cm < CELL * 100 / 2
    assert score.iou > 0.97


def test_negate_and_thresholds(tmp_path):
    values = np.array([[254, 0, 205], [200, 254, 0]], dtype=np.uint8)
    Image.fromarray(values).save(tmp_path / "m.pgm")

    def cells(**fields) -> float:
        text = "image: m.pgm\nresolution: 1.0\norigin: [0.0, 0.0, 0.0]\n" + "".join(
            f"{k}: {v}\n" for k, v in fields.items())
        (tmp_path / "m.yaml").write_text(text)
        return read_map_server(tmp_path / "m.yaml").area

    assert cells() == 2.0                                 # the two 254 cells
    assert cells(free_thresh=0.2) == 3.0                  # 205 is p = 0.196 < 0.2
    assert cells(free_thresh=0.25) == 4.0                 # 200 is p = 0.216 < 0.25
    assert cells(negate=1) == 2.0                         # now 0 is free
    with pytest.raises(MapImportError, match="resolution"):
        (tmp_path / "bad.yaml").write_text("image: m.pgm\norigin: [0, 0, 0]\n")
        read_map_server(tmp_path / "bad.yaml")
    with pytest.raises(MapImportError, match="free_thresh <= occupied_thresh"):
        cells(free_thresh=0.9)


def test_geojson_mesh_and_first_pose_frame(l_capture, tmp_path):
    # the L in the first pose's frame: x along its heading (world +y), y to its left (-x)
    local = shapely.transform(L_SHAPE, lambda xy: np.column_stack(
        [xy[:, 1] - FIRST_POSE["y"], FIRST_POSE["x"] - xy[:, 0]]))
    assert to_world(local, "first-pose", FIRST_POSE).symmetric_difference(L_SHAPE).area < 1e-9
    path = tmp_path / "floor.geojson"
    path.write_text(json.dumps({"type": "Feature", "properties": {}, "geometry": mapping(local)}))
    score = score_floor_map(l_capture, path, map_frame="first-pose")
    assert score.boundary_error_cm == pytest.approx(0.0, abs=1e-6)
    assert score.extra == {"map_format": "geojson", "map_frame": "first-pose"}

    # a floor mesh: two triangles per rectangle of the L, z up
    corners = []
    for rect in (box(0.3, -0.45, 2.3, 0.55), box(0.3, -0.45, 1.3, 1.55)):
        x0, y0, x1, y1 = rect.bounds
        corners.append([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    vertices = np.array([[x, y, 0.0] for quad in corners for x, y in quad])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    write_ply(tmp_path / "floor.ply", vertices, faces)
    # float32 vertices in the PLY: a micrometre off
    assert read_floor_map(tmp_path / "floor.ply").symmetric_difference(L_SHAPE).area < 1e-5


def test_octomap_floor(tmp_path):
    pyoctomap = pytest.importorskip("pyoctomap", reason="pyoctomap (floorbench[octomap]) not "
                                    "installed", exc_type=ImportError)
    from eval.map_import import octree_floor

    tree = pyoctomap.OcTree(CELL)
    xs, ys = np.meshgrid(np.arange(0.5, 2.5, 0.01), np.arange(-1.0, 1.0, 0.01))
    floor_points = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.01)])
    tree.insertPointCloud(floor_points, np.array([0.0, 0.0, 0.6]))
    tree.writeBinary(str(tmp_path / "map.bt"))
    floor = read_floor_map(tmp_path / "map.bt")
    seen = box(0.5, -1.0, 2.5, 1.0)
    # rays pass the 4-15 cm band before they land: the far cells (where rays end) count too,
    # those nearer than ~0.6 m (the band lies above the sensor's reach) do not
    assert floor.intersection(seen).area / seen.area > 0.8
    assert floor.difference(seen.buffer(0.15)).area < 0.05
    assert octree_floor(tree).equals(floor)


def test_score_cli_with_a_map_file(l_capture, tmp_path, capsys):
    free, origin = _draw(L_SHAPE)
    path = _map_server(tmp_path, free, origin)
    assert main(["score", str(l_capture), "--map", str(path)]) == 0
    assert "boundary_error_cm 0.00" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "map.metrics.json").read_text())
    assert metrics["iou"] == pytest.approx(1.0)
    assert main(["score", str(l_capture), "--map", str(tmp_path / "none.yaml")]) == 2
    assert "no such map file" in capsys.readouterr().err
    (tmp_path / "x.txt").write_text("")
    assert main(["score", str(l_capture), "--map", str(tmp_path / "x.txt")]) == 2
    assert "unknown map type '.txt'" in capsys.readouterr().err

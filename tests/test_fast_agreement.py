"""The fast mode and the faithful pipeline draw the same floor, frame by frame (issue 7)."""

import numpy as np
import pytest
import shapely

from kinect_model.ply import read_ply
from kinect_model.spec import KinectSpec
from mapping.capture_io import read_capture
from mapping.fast import fast_params_from, map_capture_fast, map_frame_fast
from mapping.params import PipelineParams
from mapping.pipeline import map_capture
from scenes.builtin import get_scene
from sim.capture import write_capture


@pytest.fixture(scope="module", params=["classroom", "office"])
def classroom(request, tmp_path_factory):
    """A full-resolution noise-free capture of the scene (the classroom, then the office)."""
    out = tmp_path_factory.mktemp(request.param) / "capture"
    write_capture(get_scene(request.param), out, spec=KinectSpec())
    return out


@pytest.fixture(scope="module")
def faithful(classroom):
    return map_capture(classroom, PipelineParams(), keep_artifacts=True)


def centre_cells(polygon, pixel_size_m: float) -> set:
    """Cells (ix, iy) of the global map grid whose centre lies in ``polygon``."""
    x0, y0, x1, y1 = polygon.bounds
    ii, jj = np.meshgrid(np.arange(np.floor(x0 / pixel_size_m) - 1, np.ceil(x1 / pixel_size_m) + 1),
                         np.arange(np.floor(y0 / pixel_size_m) - 1, np.ceil(y1 / pixel_size_m) + 1),
                         indexing="ij")
    inside = shapely.contains_xy(polygon, (ii.ravel() + 0.5) * pixel_size_m,
                                 (jj.ravel() + 0.5) * pixel_size_m)
    return set(zip(ii.ravel()[inside].astype(int), jj.ravel()[inside].astype(int)))


@pytest.mark.slow
def test_fast_and_faithful_agree_per_frame(classroom, faithful):
    params = PipelineParams()
    fast = fast_params_from(params)
    for k, (frame, result) in enumerate(zip(read_capture(classroom), faithful.frames)):
        art = result.artifacts
        triangles = art.vertices[art.faces[art.floor_faces]][:, :, :2]
        theirs = centre_cells(shapely.union_all(shapely.polygons(triangles)), fast.pixel_size_m)
        mesh = read_ply(frame.path)
        ours = map_frame_fast(mesh.vertices, mesh.faces, frame.translation_m, frame.rotation_deg,
                              fast, rng=np.random.default_rng([params.seed, k]))
        ours = set(map(tuple, ours.cells.tolist()))
        iou = len(ours & theirs) / len(ours | theirs)
        assert iou >= 0.98, f"frame {k}: IoU {iou:.4f}"


@pytest.mark.slow
def test_fast_capture_map_matches_the_faithful_map(classroom, faithful):
    fast = map_capture_fast(classroom, PipelineParams())
    iou = (fast.floor_geometry.intersection(faithful.floor_geometry).area
           / fast.floor_geometry.union(faithful.floor_geometry).area)
    assert iou >= 0.95  # the two rasters sit on different grids (thesis origin vs global)
    assert fast.warnings == []


@pytest.fixture(scope="module")
def kinect_classroom(tmp_path_factory):
    """The classroom at 320x240 with the Kinect noise model (seed 3), mapped faithfully with the
    rotation from plane normals (the thesis's setting) and in fast mode (odometry rotation)."""
    from kinect_model.noise import noise_from_name

    out = tmp_path_factory.mktemp("kinect") / "capture"
    write_capture(get_scene("classroom"), out, spec=KinectSpec().with_resolution(320, 240),
                  noise=noise_from_name("kinect"), seed=3)
    params = PipelineParams(rotation_source="planes")
    faithful = map_capture(out, params, keep_artifacts=True)
    fast = map_capture_fast(out, PipelineParams())
    return out, faithful, fast


@pytest.mark.slow
def test_fast_mode_refuses_plane_rotation_and_records_what_it_used(kinect_classroom, tmp_path):
    from mapping.map_io import write_map

    capture, _, fast = kinect_classroom
    with pytest.raises(ValueError, match="mode='fast'.*rotation_source='planes'"):
        map_capture_fast(capture, PipelineParams(rotation_source="planes"))
    with pytest.raises(ValueError, match="mode='fast'"):
        map_capture(capture, PipelineParams(mode="fast", pose_source="planes"))
    write_map(fast, tmp_path / "map")
    import json

    data = json.loads((tmp_path / "map" / "map.json").read_text())
    assert data["params"]["mode"] == "fast"
    assert data["params"]["rotation_source"] == "odometry"
    assert {f["rotation_from"] for f in data["frames"]} == {"odometry"}
    assert {f["fingerprint"]["rotation"]["source"] for f in data["frames"]} == {"odometry"}


@pytest.mark.slow
def test_fast_mode_refuses_plane_rotation_on_the_command_line(kinect_classroom, tmp_path, capsys):
    from eval.cli import main

    capture, _, _ = kinect_classroom
    code = main(["map", str(capture), "--out", str(tmp_path / "map"), "--mode", "fast",
                 "--rotation", "planes"])
    assert code == 2
    assert "rotation_source='planes'" in capsys.readouterr().err


#: The bar of the maps under Kinect noise: the faithful reference's IoU with the true floor meets
#: it, and the fast mode's must too; and the least IoU of the two maps with each other.
KINECT_MAP_IOU_WITH_TRUTH = 0.94
KINECT_FAST_FAITHFUL_IOU = 0.93


@pytest.mark.slow
def test_fast_and_faithful_agree_under_kinect_noise_with_plane_rotation(kinect_classroom,
                                                                        tmp_path):
    """At 320x240 single frames differ more (the faithful frame is decimated to 6000 faces,
    the fast one is not: frame 0 agrees at IoU 0.78 here), so the bar is on the maps."""
    from eval.score import score_capture_map
    from mapping.map_io import write_map

    capture, faithful, fast_map = kinect_classroom
    assert [f.rotation_from for f in faithful.frames[1:]].count("planes") >= 4
    scores = {}
    for name, result in (("faithful", faithful), ("fast", fast_map)):
        write_map(result, tmp_path / name)
        scores[name] = score_capture_map(capture, tmp_path / name).iou
    assert scores["faithful"] >= KINECT_MAP_IOU_WITH_TRUTH, scores
    assert scores["fast"] >= KINECT_MAP_IOU_WITH_TRUTH, scores
    iou = (fast_map.floor_geometry.intersection(faithful.floor_geometry).area
           / fast_map.floor_geometry.union(faithful.floor_geometry).area)
    assert iou >= KINECT_FAST_FAITHFUL_IOU, (iou, scores)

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

"""mapping.raised_floor: floor a nearer frame saw raised, cut from the merged map (issue 19)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from shapely.geometry import box

from mapping.contour import Contours
from mapping.params import RULE_PARAMS, PipelineParams, RaisedFloorParams, RegionGrowingParams
from mapping.raised_floor import (
    RaisedEvidence,
    band_at_range_m,
    floor_evidence,
    raised_patches,
    raised_region,
)
from mapping.results import FrameArtifacts
from mapping.synthetic import grid_mesh

BAND = RegionGrowingParams()
SILL = (1.0, 1.1)           # x range of a 2 cm door sill across the whole floor strip
SILL_HEIGHT = 0.02
HALF_WIDTH = 0.7            # the floor strip: x in [0, 3], y in [-0.7, 0.7]
HEIGHT = 0.8                # sensor height above the floor


def floor_with_sill(sill_height=SILL_HEIGHT):
    """A 2 cm grid of the floor strip in the map frame (floor at z = -HEIGHT), the sill's
    vertices raised; returns vertices, faces and the faces not on the sill (the floor a frame
    that sees the sill raised grows)."""
    vertices, faces = grid_mesh([0.0, -HALF_WIDTH, -HEIGHT], [3.0, 0, 0], [0, 2 * HALF_WIDTH, 0],
                                150, 70)
    on_sill = (vertices[:, 0] > SILL[0] - 1e-9) & (vertices[:, 0] < SILL[1] + 1e-9)
    vertices[on_sill, 2] += sill_height
    return vertices, faces, ~on_sill[faces].any(axis=1)


def frame_result(vertices, faces, floor_faces, sensor_xy):
    return SimpleNamespace(
        translation_m=[float(sensor_xy[0]), float(sensor_xy[1])], sensor_height_m=HEIGHT,
        floor_triangles_map=vertices[faces[floor_faces]],
        artifacts=FrameArtifacts(vertices=vertices, faces=faces,
                                 plane_labels=np.full(len(vertices), -1),
                                 floor_faces=np.flatnonzero(floor_faces)))


def test_band_at_range_is_the_region_growing_band():
    # 3 mm + 4 mm/m^2 r^2: 7 mm at 1 m, 39 mm at 3 m
    band = band_at_range_m(np.array([[1.0, 0.0, 0.0], [0.0, 3.0, 0.0]]), np.zeros(2), BAND)
    np.testing.assert_allclose(band, [0.007, 0.039])


def test_near_frame_sees_the_sill_raised_the_far_one_does_not():
    vertices, faces, _ = floor_with_sill()
    rf = RaisedFloorParams()
    near = raised_patches(vertices, faces, np.array([0.2, 0.0]), HEIGHT, rf, BAND)
    assert len(near) == 1
    # the sill's top, 2 cm up; its corners' mean band, 3 mm + 4 mm/m^2 r^2 over the sill's
    # 6 x 71 grid vertices, r^2 = (x - 0.2)^2 + y^2 + 0.78^2
    x, y = np.meshgrid(np.linspace(1.0, 1.1, 6), np.linspace(-0.7, 0.7, 71))
    mean_band = np.mean(0.003 + 0.004 * ((x - 0.2) ** 2 + y ** 2 + 0.78 ** 2))
    assert near[0].height_m == pytest.approx(0.02, abs=1e-9)
    assert near[0].band_m == pytest.approx(mean_band, abs=1e-9)
    assert near[0].footprint.area == pytest.approx(0.11 * 1.41, rel=0.03)
    # from 3 m the sill is inside the band: no evidence
    assert raised_patches(vertices, faces, np.array([-2.0, 0.0]), HEIGHT, rf, BAND) == []


def test_far_floor_on_the_sill_cut_the_floor_around_it_kept():
    """A far frame maps the sill as floor; a near frame sees it raised: the merged floor
    loses the sill (within the 5 mm buffer and one 2 cm grid cell) and keeps the rest."""
    vertices, faces, off_sill = floor_with_sill()
    params = PipelineParams()
    evidence = RaisedEvidence(params)
    everything = np.ones(len(faces), dtype=bool)
    evidence.add(0, frame_result(vertices, faces, everything, (-2.0, 0.0)))   # far: all floor
    evidence.add(1, frame_result(vertices, faces, off_sill, (0.2, 0.0)))      # near
    floor = box(0.0, -HALF_WIDTH, 3.0, HALF_WIDTH)
    ring = np.asarray(floor.exterior.coords)
    contours = Contours(outer_px=np.zeros((0, 2), int), holes_px=[], outer_m=ring, holes_m=[],
                        pieces_m=[(ring, [])])
    geometry, contours, region = evidence.clip(floor, contours)
    sill = box(SILL[0], -HALF_WIDTH, SILL[1], HALF_WIDTH)
    assert region is not None
    # the sill is gone (all but a sliver where the near frame's own floor overlaps the buffer)
    assert geometry.intersection(sill).area < 0.002
    # nothing beyond 2.5 cm of the sill is cut
    assert region.intersection(floor).difference(sill.buffer(0.025)).area == 0.0
    # what is cut: the sill grown by the 5 mm buffer on both sides (the far floor beside it is
    # farther from the near sensor than the sill's far corner, so no surer floor claim)
    assert geometry.area == pytest.approx(floor.area - (0.1 + 2 * 0.005) * 1.4, abs=0.002)
    # the contour pieces lose the same area
    pieces_area = sum(shapely.Polygon(outer, holes).area for outer, holes in contours.pieces_m)
    assert pieces_area == pytest.approx(geometry.area, abs=1e-6)


def test_surer_floor_claim_keeps_the_floor():
    """A frame closer to the patch than the one that saw it raised, mapping it as floor,
    keeps it: the raised claim is the less sure one (a frame that would have seen the sill
    raised, had it been, saw floor)."""
    vertices, faces, _ = floor_with_sill()
    rf = RaisedFloorParams()
    patches = raised_patches(vertices, faces, np.array([0.2, 0.0]), HEIGHT, rf, BAND)
    closer = floor_evidence(vertices[faces], np.array([1.05, 0.0]), BAND)
    farther = floor_evidence(vertices[faces], np.array([-2.0, 0.0]), BAND)
    # all but the buffer's strips beyond the floor's edges (y = +-0.7), where no floor was seen
    strip = box(0.0, -HALF_WIDTH, 3.0, HALF_WIDTH)
    assert raised_region(patches, [closer]).intersection(strip).area < 1e-9
    assert raised_region(patches, [farther]).area == pytest.approx(patches[0].footprint.area)


def test_no_evidence_from_noise_a_table_top_or_a_flat_floor():
    rng = np.random.default_rng(3)
    vertices, faces, _ = floor_with_sill(sill_height=0.0)
    rf = RaisedFloorParams()
    sensor = np.array([-1.5, 0.0])
    # noise of a third of the band at each vertex's range: nothing clearly raised
    noisy = vertices.copy()
    noisy[:, 2] += rng.normal(size=len(noisy)) * band_at_range_m(noisy, sensor, BAND) / 3
    assert raised_patches(noisy, faces, sensor, HEIGHT, rf, BAND) == []
    # a table top 0.7 m up, seen from close: above max_height_m, the floor under it is floor
    table = vertices.copy()
    table[:, 2] += 0.7
    assert raised_patches(table, faces, np.array([0.2, 0.0]), HEIGHT, rf, BAND) == []


def test_rules_turn_it_on_and_off():
    assert RULE_PARAMS["floorbench"]["raised_floor"] == {"enabled": True}
    assert RULE_PARAMS["thesis"]["raised_floor"] == {"enabled": False}
    off = PipelineParams.from_dict({"raised_floor": {"enabled": False}})
    assert RaisedEvidence(off).clip(box(0, 0, 1, 1), None) == (box(0, 0, 1, 1), None, None)
    with pytest.raises(ValueError, match="max_height_m"):
        RaisedFloorParams(min_height_m=0.2, max_height_m=0.1)


def test_a_box_face_or_a_wall_foot_is_no_evidence():
    """A vertical face from the floor up to 10 cm, seen from 1 m: raised, but not level (depth
    noise scatters its points over the floor in front of it), so no patch."""
    face, faces = grid_mesh([1.0, -0.5, -HEIGHT], [0, 1.0, 0], [0, 0, 0.1], 50, 10)
    assert raised_patches(face, faces, np.array([0.0, 0.0]), HEIGHT, RaisedFloorParams(),
                          BAND) == []
    # the same face laid level 5 cm up is evidence
    level, faces = grid_mesh([1.0, -0.5, -HEIGHT + 0.05], [0, 1.0, 0], [0.1, 0, 0], 50, 10)
    patches = raised_patches(level, faces, np.array([0.0, 0.0]), HEIGHT, RaisedFloorParams(),
                             BAND)
    assert len(patches) == 1 and patches[0].height_m == pytest.approx(0.05)


#: A 5 x 2 m room with a 2 cm sill across it (x 3.5-3.6, y 0.2-1.8): frame 0 sees the sill
#: from 3.3 m (band 4.7 cm, so region growing maps it as floor), frame 1 from 1.3 m (band 1 cm).
SILL_SCENE = {
    "name": "sill", "outline": [[0, 0], [5, 0], [5, 2], [0, 2]], "wall_height_m": 2.5,
    "obstacles": [{"type": "box", "name": "sill", "center": [3.55, 1.0], "size": [0.1, 1.6],
                   "height_m": 0.02, "yaw_deg": 0.0}],
    "trajectories": [{"name": "t", "poses": [
        {"x": 0.3, "y": 1.0, "yaw_deg": 0.0, "height_m": 0.64, "tilt_deg": -15.0},
        {"x": 2.4, "y": 1.0, "yaw_deg": 0.0, "height_m": 0.64, "tilt_deg": -15.0}]}],
}


def test_map_capture_cuts_the_far_frames_sill(tmp_path):
    import json

    from eval.experiments import params_for_rules
    from eval.metrics import world_to_map
    from kinect_model.spec import KinectSpec
    from mapping.pipeline import map_capture
    from scenes.io import scene_from_dict
    from sim.capture import write_capture

    capture = tmp_path / "capture"
    write_capture(scene_from_dict(SILL_SCENE), capture,
                  spec=KinectSpec().with_resolution(160, 120), seed=0)
    first = json.loads((capture / "capture.json").read_text())["frames"][0]["true_pose"]

    def in_map(geometry):
        return shapely.transform(geometry, lambda xy: world_to_map(xy, first))

    exp2 = PipelineParams.for_experiment("exp2")
    on = map_capture(capture, params_for_rules(exp2, "floorbench"))
    off = map_capture(capture, PipelineParams.from_dict(
        {**exp2.to_dict(), "raised_floor": {"enabled": False}}))
    thesis = map_capture(capture, params_for_rules(exp2, "thesis"))
    assert off.raised_floor is None and thesis.raised_floor is None
    sill = in_map(box(3.5, 0.2, 3.6, 1.8))                   # 0.16 m^2
    rest = in_map(box(0.0, 0.0, 5.0, 2.0)).difference(sill.buffer(0.05))
    assert off.floor_geometry.intersection(sill).area > 0.12
    assert on.floor_geometry.intersection(sill).area < 0.03
    pieces = shapely.union_all([shapely.Polygon(o, h) for o, h in on.contour_pieces_m])
    assert pieces.intersection(sill).area < 0.03
    # the floor more than 5 cm from the sill is not touched
    assert on.floor_geometry.intersection(rest).area == pytest.approx(
        off.floor_geometry.intersection(rest).area, abs=1e-6)

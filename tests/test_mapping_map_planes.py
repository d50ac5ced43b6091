"""Planes merged across frames (issue 11): same surface -> one map plane with its extent."""

import numpy as np
import pytest

from mapping.map_planes import MapPlane, PlaneObservation, merge_planes, wall_segment
from mapping.merge import match_walls
from mapping.params import MapPlanesParams, PipelineParams, PoseParams


def _wall(frame, plane, x, y0, y1, tilt=0.0, n=1000):
    """The wall x = const (normal -x, towards the origin side) from y0 to y1."""
    t = np.radians(tilt)
    normal = np.array([-np.cos(t), -np.sin(t), 0.0])
    ys = np.linspace(y0, y1, 50)
    points = np.column_stack([np.full(50, x), ys, np.linspace(0, 2, 50)])
    return PlaneObservation(frame=frame, plane=plane, kind="wall",
                            abcd=np.append(normal, -normal @ points[0]), points=points,
                            n_points=n)


def test_same_wall_in_two_frames_is_one_plane_with_the_union_extent():
    merged = merge_planes([_wall(0, 1, 4.0, 0.0, 2.0), _wall(1, 2, 4.01, 1.5, 3.5),
                           _wall(1, 3, 4.5, 0.0, 1.0)])           # parallel, 50 cm behind
    assert len(merged) == 2
    first = merged[0]
    assert isinstance(first, MapPlane) and first.observations == ((0, 1), (1, 2))
    assert first.n_points == 2000
    np.testing.assert_allclose(first.segment_m[:, 0], 4.0, atol=0.06)
    assert first.segment_m[:, 1].min() == pytest.approx(0.03, abs=0.05)
    assert first.segment_m[:, 1].max() == pytest.approx(3.47, abs=0.05)
    assert first.to_dict()["frames"] == [0, 1]


def test_planes_of_one_frame_or_of_other_kinds_never_merge():
    a = _wall(0, 1, 4.0, 0.0, 2.0)
    b = _wall(0, 2, 4.0, 2.5, 3.0)
    floor = PlaneObservation(frame=1, plane=0, kind="other", abcd=a.abcd, points=a.points,
                             n_points=10)
    assert len(merge_planes([a, b, floor])) == 3


def test_wall_segment_of_a_known_wall():
    points = np.array([[1.0, y, 0.5] for y in np.linspace(-1, 1, 101)])
    segment = wall_segment([-1.0, 0.0, 0.0, 1.0], points)
    np.testing.assert_allclose(segment, [[1.0, 0.98], [1.0, -0.98]], atol=1e-9)
    with pytest.raises(ValueError, match="non-horizontal"):
        wall_segment([0.0, 0.0, 1.0, 1.0], points)


def test_bad_merge_arguments():
    with pytest.raises(ValueError, match="offset_m"):
        merge_planes([], offset_m=0)
    with pytest.raises(ValueError, match="kind"):
        merge_planes([PlaneObservation(0, 0, "ceiling", np.array([0, 0, 1.0, 1]),
                                       np.zeros((1, 3)), 1)])


def test_match_walls_offset_gate_keeps_the_right_parallel_wall():
    # Frame a sees a desk face at 3.25 m; frame b, 0.7 m further on, the front wall at 3.2 m
    # (larger, matched first) and the desk face at 2.55 m. Without the gate the front wall
    # takes the desk face of a away.
    a = np.array([[1.0, 0.0, 0.0, 3.25]])
    b = np.array([[1.0, 0.0, 0.0, 3.20], [1.0, 0.0, 0.0, 2.55]])
    common = dict(sizes_b=[100, 50], translation_a=[0.0, 0.0], translation_b=[-0.7, 0.0])
    ungated = match_walls(a, b, **common)
    assert [(m.plane_a, m.plane_b) for m in ungated] == [(0, 0)]
    gated = match_walls(a, b, max_offset_residual_m=0.25, **common)
    assert [(m.plane_a, m.plane_b) for m in gated] == [(0, 1)]
    assert gated[0].offset_residual_m == pytest.approx(0.0, abs=1e-12)


def test_new_params_round_trip_and_are_checked():
    params = PipelineParams(pose_source="icp", pose=PoseParams(min_angle_deg=30),
                            map_planes=MapPlanesParams(offset_m=0.1))
    assert PipelineParams.from_dict(params.to_dict()) == params
    with pytest.raises(ValueError, match="PipelineParams.pose_source"):
        PipelineParams(pose_source="gps")
    with pytest.raises(ValueError, match="PoseParams.icp_trim_fraction"):
        PoseParams(icp_trim_fraction=1.5)
    with pytest.raises(ValueError, match="MapPlanesParams.offset_m"):
        MapPlanesParams(offset_m=-1)


def test_pose_option_on_the_command_line():
    import argparse

    from eval.commands.map_options import add_map_options, map_params_from_args

    parser = argparse.ArgumentParser()
    add_map_options(parser)
    assert map_params_from_args(parser.parse_args([])).pose_source == "odometry"
    params = map_params_from_args(parser.parse_args(["--pose", "planes", "--rotation",
                                                     "planes"]))
    assert (params.pose_source, params.rotation_source) == ("planes", "planes")

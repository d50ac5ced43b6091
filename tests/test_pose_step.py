"""The pose extension's record of a step (mapping.pose_step): what map.json says was used."""

from pathlib import Path

import numpy as np
import pytest

from mapping.capture_io import FrameInput
from mapping.merge import WallMatch
from mapping.params import PipelineParams
from mapping.pose import RelativePose
from mapping.pose_step import PoseStep, pose_record
from mapping.ransac import Plane
from mapping.results import FrameResult, PreviousFrame


def _previous() -> PreviousFrame:
    result = FrameResult(file="f0.ply", n_vertices=0, n_faces=0, n_faces_decimated=0,
                         planes=[], floor_plane=[0.0, 1.0, 0.0, 0.6], n_floor_faces=1,
                         sensor_height_m=0.6, rotation_deg=10.0, estimated_rotation_deg=None,
                         translation_m=[1.0, 2.0], skipped=None, timings_s={})
    frame = FrameInput(file="f0.ply", path=Path("f0.ply"), translation_m=(1.0, 2.0),
                       rotation_deg=10.0)
    return PreviousFrame(result=result, odometry=frame, walls=np.ones(0, bool),
                         anchors=np.ones(0, bool))


def _match(a: int, b: int) -> WallMatch:
    return WallMatch(plane_a=a, plane_b=b, angle_deg=0.0, residual_deg=0.0,
                     offset_residual_m=0.0, weight=1)


@pytest.mark.parametrize("icp, translation_from", [(False, "planes+odometry"), (True, "icp")])
def test_n_walls_counts_the_walls_kept_not_those_dropped(icp, translation_from):
    # Three walls matched, one dropped by the estimate (left over 2 deg off): two were used.
    floor = Plane(abcd=np.array([0.0, 1.0, 0.0, 0.6]), inliers=np.zeros(0, np.int64),
                  centroid=np.zeros(3))
    relative = RelativePose(np.eye(3), np.array([0.5, 0.0, 0.0]), 3, 2, 3)
    step = PoseStep(10.0, "planes", (1.5, 2.0), relative, [], [_match(0, 0), _match(1, 1),
                                                              _match(2, 2)], dropped=1, icp=icp)
    frame = FrameInput(file="f1.ply", path=Path("f1.ply"), translation_m=(1.4, 2.1),
                       rotation_deg=11.0)
    record = pose_record(_previous(), frame, floor, np.eye(3), 10.0, (1.5, 2.0), "planes",
                         step, [], PipelineParams(pose_source="planes"))
    assert record["n_walls"] == 2
    assert record["planes_constrain"] == {"rotation": True, "translation_axes": 1,
                                          "walls_dropped": 1, "walls_disagreeing": 0}
    assert record["translation_from"] == translation_from
    assert record["previous_file"] == "f0.ply"

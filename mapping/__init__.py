"""The thesis's floor-mapping pipeline: PLY frames + odometry -> floor contour (chapter 2).

Reads only PLY files and odometry, so it runs unchanged on real Kinect captures; it never
imports ``sim``, ``scenes`` or ``eval``.

Modules, in pipeline order: :mod:`mapping.capture_io` (capture folder), :mod:`mapping.decimate`
(2.2), :mod:`mapping.ransac` (2.3), :mod:`mapping.floor` (2.3.2 floor, 2.4.1 seed, levelling),
:mod:`mapping.region_growing` (2.4), :mod:`mapping.merge` (2.5, rotation from matched walls),
:mod:`mapping.contour` (2.6, ``bwtraceboundary``), :mod:`mapping.pipeline` (all of it, with
the removal of common points of 2.8), :mod:`mapping.results` and :mod:`mapping.map_io` (map
folder, ``artifacts.npz`` for figures). Parameters: :mod:`mapping.params`.
"""

from mapping.capture_io import FrameInput, read_capture
from mapping.map_io import read_artifacts, read_map, write_map
from mapping.params import (
                            EXPERIMENT_PARAMS,
                            CommonPointsParams,
                            ContourParams,
                            DecimationParams,
                            FloorParams,
                            MergeParams,
                            PipelineParams,
                            RansacParams,
                            RasterParams,
                            RegionGrowingParams,
)
from mapping.pipeline import map_capture
from mapping.results import FrameArtifacts, FrameResult, MapResult

__all__ = [
                            "EXPERIMENT_PARAMS",
                            "CommonPointsParams",
                            "ContourParams",
                            "DecimationParams",
                            "FloorParams",
                            "FrameArtifacts",
                            "FrameInput",
                            "FrameResult",
                            "MapResult",
                            "MergeParams",
                            "PipelineParams",
                            "RansacParams",
                            "RasterParams",
                            "RegionGrowingParams",
                            "map_capture",
                            "read_artifacts",
                            "read_capture",
                            "read_map",
                            "write_map",
]

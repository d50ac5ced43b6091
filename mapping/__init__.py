"""The thesis's floor-mapping pipeline: PLY frames + odometry -> floor contour (chapter 2).

Reads only PLY files and odometry, so it runs unchanged on real Kinect captures; it never
imports ``sim``, ``scenes`` or ``eval``.

Modules, in pipeline order: :mod:`mapping.capture_io` (capture folder), :mod:`mapping.decimate`
(2.2), :mod:`mapping.ransac` (2.3), :mod:`mapping.floor` (2.3.2, 2.4.1, levelling),
:mod:`mapping.region_growing` (2.4), :mod:`mapping.merge` (2.5), :mod:`mapping.contour` (2.6),
:mod:`mapping.pipeline` (all of it), :mod:`mapping.map_io` (map folder).
"""

from mapping.capture_io import FrameInput, read_capture
from mapping.map_io import read_map, write_map
from mapping.params import (DecimationParams, PipelineParams, RansacParams, RasterParams,
                            RegionGrowingParams)
from mapping.pipeline import map_capture
from mapping.results import FrameResult, MapResult

__all__ = ["map_capture", "write_map", "read_map", "read_capture", "FrameInput", "FrameResult",
           "MapResult", "PipelineParams", "DecimationParams", "RansacParams",
           "RegionGrowingParams", "RasterParams"]

"""Floor plans: rooms, obstacles, sensor trajectories and their exact ground-truth floor.

Knows nothing of MuJoCo or of the sensor's noise; see DESIGN.md.
"""

from scenes.builtin import get_scene, list_scenes
from scenes.ground_truth import (
                                 FAR_SHADOW_M,
                                 box_shadow,
                                 free_floor,
                                 ground_truth_geojson,
                                 load_ground_truth,
                                 observed_floor,
                                 obstacle_shadow,
                                 prism_shadow,
                                 shadows,
                                 view_footprint,
                                 wall_shadows,
)
from scenes.io import load_scene_file, save_scene_file, scene_from_dict, scene_to_dict
from scenes.model import (
                                 BoxObstacle,
                                 CylinderObstacle,
                                 InteriorWall,
                                 Obstacle,
                                 PolygonObstacle,
                                 Pose,
                                 Scene,
                                 Trajectory,
                                 WallOpening,
                                 odometry_of,
)
from scenes.procedural import procedural_scene_dict

__all__ = [
    "BoxObstacle", "CylinderObstacle", "PolygonObstacle", "Obstacle", "InteriorWall",
    "WallOpening", "Pose", "Scene", "Trajectory", "odometry_of",
    "get_scene", "list_scenes", "procedural_scene_dict",
    "scene_to_dict", "scene_from_dict", "load_scene_file", "save_scene_file",
    "free_floor", "view_footprint", "prism_shadow", "box_shadow", "obstacle_shadow", "shadows",
    "wall_shadows", "observed_floor", "ground_truth_geojson", "load_ground_truth",
    "FAR_SHADOW_M",
]

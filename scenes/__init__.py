"""Floor plans: rooms, obstacles, sensor trajectories and their exact ground-truth floor.

Knows nothing of MuJoCo or the sensor's noise; see DESIGN.md.
"""

from scenes.model import BoxObstacle, Pose, Scene, Trajectory, odometry_of

__all__ = ["BoxObstacle", "Pose", "Scene", "Trajectory", "odometry_of"]

"""The thesis's experiments as data: scene, parameters, and the figures the thesis reports.

An :class:`Experiment` is what ``floorbench run NAME`` runs end to end: capture the scene's
trajectory, map it with the thesis's settings for that experiment, score it, and set our figures
beside the thesis's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Experiment", "EXPERIMENTS", "get_experiment"]


@dataclass(frozen=True)
class Experiment:
    """One experiment of the thesis's chapter 3.

    Parameters
    ----------
    name : str
    scene : str
        Built-in scene name.
    title : str
    map_params : dict
        Overrides of the mapping pipeline's defaults (``PipelineParams.from_dict`` layout).
    sensor : dict
        Overrides of :class:`kinect_model.spec.KinectSpec` fields for this experiment.
    thesis : dict
        Figures the thesis reports, keyed like our metrics, with the table they come from.
    """

    name: str
    scene: str
    title: str
    map_params: dict
    sensor: dict = field(default_factory=dict)
    thesis: dict = field(default_factory=dict)


EXPERIMENTS: dict[str, Experiment] = {
    "exp1": Experiment(
        name="exp1",
        scene="corner-v1",
        title="Experiment 1 (thesis 3.1): a corner, three frames rotating ~12 deg",
        map_params={
            "decimation": {"target_faces": 6000},
            "ransac": {"distance_threshold_m": 0.008, "min_consensus_fraction": 0.20},
            "region_growing": {"normal_threshold": 0.3},
            "raster": {"pixel_size_m": 0.025},
        },
        # The thesis captured through Kinect Fusion Explorer, whose depth threshold reaches down
        # to 0.35 m (1.3.3); with the 0.8 m design-card minimum a sensor 0.31 m high and 0.9 m
        # from the walls sees almost no floor, so this experiment uses the Explorer's range.
        sensor={"min_range_m": 0.35, "max_range_m": 8.0},
        thesis={
            "contour_error_cm": (0.98, "3.1.5"),
            "n_frames": (3, "Table 2"),
            "planes_per_frame": ([3, 3, 3], "Table 3"),
            "estimated_rotation_deg": ([12.5254, 15.3176], "Table 4"),
        },
    ),
    "exp2": Experiment(
        name="exp2",
        scene="classroom-v1",
        title="Experiment 2 (thesis 3.2): a classroom, seven frames, 70 cm steps and a 28 deg turn",
        map_params={
            "decimation": {"target_faces": 6000},
            "ransac": {"distance_threshold_m": 0.015, "min_consensus_fraction": 0.12},
            "region_growing": {"normal_threshold": 0.3},
            "raster": {"pixel_size_m": 0.05},
        },
        thesis={
            "contour_error_cm": (1.34, "3.2.5 / Table 8"),
            "n_frames": (7, "Table 5"),
            "planes_per_frame": ([2, 2, 2, 4, 4, 2, 2], "Table 6"),
            "estimated_rotation_deg": ([0.8024, 2.2609, 28.3604, 0.1650, 0.7235, 1.3244],
                                       "Table 7"),
        },
    ),
}


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``; ValueError listing the known ones otherwise."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}") from None

"""The thesis's experiments as data, and running them: capture, map, score; Table 8's grid.

An :class:`Experiment` is what ``floorbench run NAME`` runs end to end: capture the scene's
trajectory, map it with the thesis's settings for that experiment, score it, and set our figures
beside the thesis's (:mod:`eval.report` writes them up). No CLI and no plotting here.

Rotation between frames
-----------------------
The thesis merges its frames with the rotation estimated from the normals of a wall seen in two
consecutive frames (2.5, Tables 4 and 7) and the translation from the odometry. Both experiments
do the same (``Experiment.rotation_source = "planes"``): a frame's rotation is the previous
frame's plus the angle between their matched walls, and the odometry's where no wall matches
(the map's ``warnings`` and each frame's ``rotation_from`` say so). ``--rotation odometry``
merges with the odometry alone. ``rotation_error_deg`` of ``metrics.json`` always measures the
rotation the map used, per consecutive frame pair, against the true headings.

Rule sets
---------
A run maps its capture by two rule sets and scores each by its own rules (``extra.rules`` of
``metrics.json``; :func:`compare_rules`): floorbench's (a pixel is floor where its centre lies
in a floor triangle, the contour along the pixels' outer edges, every piece with its holes
scored against every true ring, the 2.7 metric as the mean over placements of its grid) and
the thesis's (``--rules thesis``: pixels holding a floor point, the traced boundary pixels back
to metres as ``x = min(x) + p j``, the outer contour against the truth's exterior rings, and
the literal ``imresize`` reading of 2.7). ``--rules`` picks which one makes the main map.
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mapping.params import PipelineParams

__all__ = [
    "EXPERIMENTS",
    "THESIS_TABLE8",
    "THESIS_TABLE9",
    "THESIS_TABLE10",
    "Experiment",
    "ExperimentRun",
    "POSE_COMPARISON_KEYS",
    "RULES_KEYS",
    "Table8Cell",
    "compare_pose_sources",
    "compare_rules",
    "get_experiment",
    "map_with_artifacts",
    "params_for_rules",
    "run_experiment",
    "rules_of",
    "rules_row",
    "run_table8",
    "true_relative_yaw_deg",
]

ProgressCallback = Callable[[int, int], None]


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
        Overrides of the mapping pipeline's defaults, by section (``PipelineParams.from_dict``
        layout, sections only).
    sensor : dict
        Overrides of :class:`kinect_model.spec.KinectSpec` fields for this experiment.
    thesis : dict
        Figures the thesis reports, keyed like our metrics: ``key -> (value, source)``.
    rotation_source : {"odometry", "planes"}
        Where the map takes each frame's rotation from (module docstring).
    initialisation : tuple of ((tx_cm, ty_cm), rotation_deg)
        The thesis's Table 2 / 5, per frame.
    thesis_planes : tuple of tuple of [A, B, C, D]
        The thesis's Table 3 / 6, per frame.
    figures : dict of str to int or (int, int)
        The thesis's figure number(s) of each of our figures.
    sections : dict of str to str
        The thesis's section of each part of the report.
    scene_file : str, optional
        A scene JSON file to run instead of the built-in ``scene`` (``run --scene-file``).
    """

    name: str
    scene: str
    title: str
    map_params: dict
    sensor: dict = field(default_factory=dict)
    thesis: dict = field(default_factory=dict)
    rotation_source: str = "planes"
    initialisation: tuple = ()
    thesis_planes: tuple = ()
    figures: dict = field(default_factory=dict)
    sections: dict = field(default_factory=dict)
    scene_file: str | None = None

    def thesis_value(self, key: str):
        """The thesis's figure for ``key`` (None when it reports none)."""
        entry = self.thesis.get(key)
        return None if entry is None else entry[0]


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
            "true_rotation_deg": ([12.0, 12.0], "Table 4 (real, ~)"),
            "estimated_rotation_deg": ([12.5254, 15.3176], "Table 4"),
            "rotation_error_max_deg": (3.3176, "Table 4 (estimated - ~12)"),
            "faces_per_frame": (6000, "3.1.2"),
            "pixel_size_cm": (2.5, "3.1.5"),
        },
        initialisation=(((0, 0), 0.0), ((0, 0), 12.0), ((0, 0), 12.0)),
        thesis_planes=(
            ([-0.8512, 0.5246, 0.0151, -0.9047], [-0.0124, 0.0112, -0.9999, -0.3144],
             [-0.5050, -0.8631, -0.0021, -0.8747]),
            ([-0.6832, -0.7302, 0.0001, -0.8696], [-0.7171, 0.6967, 0.0156, -0.9130],
             [0.0085, -0.0010, 1.0000, 0.3101]),
            ([-0.8407, -0.5414, -0.0098, -0.8569], [0.0071, -0.0085, -0.9999, -0.3137],
             [-0.5082, 0.8612, -0.0032, -0.9201]),
        ),
        figures={"decimated": 21, "planes": (22, 24), "region_growing": 25, "merged": 26,
                 "merged_floor": 27, "binary": 28, "contour_pixels": 29, "contour": 30},
        sections={"init": "3.1.1", "decimation": "3.1.2", "planes": "3.1.3",
                  "floor": "3.1.4", "contour": "3.1.5"},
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
            "true_rotation_deg": ([0.0, 0.0, 28.0, 0.0, 0.0, 0.0], "Table 7 (real)"),
            "estimated_rotation_deg": ([0.8024, 2.2609, 28.3604, 0.1650, 0.7235, 1.3244],
                                       "Table 7"),
            "rotation_error_max_deg": (2.2609, "Table 7 (estimated - real)"),
            "faces_per_frame": (6000, "3.2.2"),
            "pixel_size_cm": (5.0, "3.2.5"),
        },
        initialisation=(((0, 0), 0.0), ((-70, 0), 0.0), ((-140, 0), 0.0), ((-210, 0), 28.0),
                        ((-210, -70), 28.0), ((-210, -140), 28.0), ((-210, -210), 28.0)),
        thesis_planes=(
            ([-0.0272, -0.0042, -0.9996, -0.6363], [0.0105, 0.9999, -0.0094, -0.8790]),
            ([0.0265, 0.0072, 0.9996, 0.6371], [0.0245, 0.9996, -0.0105, -0.8768]),
            ([-0.0236, -0.0015, -0.9997, -0.6288], [-0.0150, 0.9998, -0.0100, -0.8942]),
            ([0.8671, 0.4968, -0.0347, 1.8084], [-0.4879, 0.8729, 0.0074, -0.8625],
             [0.8921, 0.4507, -0.0327, 1.6700], [-0.0345, -0.0041, -0.9994, -0.6524]),
            ([-0.8759, -0.4818, 0.0246, -1.8337], [0.8616, 0.5062, -0.0360, 1.6351],
             [-0.4861, 0.8739, 0.0094, -1.5352], [0.0355, 0.0046, 0.9994, 0.6609]),
            ([-0.8814, -0.4715, 0.0295, -1.8089], [0.0207, 0.0109, 0.9997, 0.6401]),
            ([-0.8912, -0.4521, 0.0373, -1.8104], [0.0299, 0.0115, 0.9995, 0.6543]),
        ),
        figures={"decimated": 31, "planes": (32, 38), "region_growing": 39, "merged": 40,
                 "merged_floor": 41, "binary": 42, "contour_pixels": 43, "contour": 44},
        sections={"init": "3.2.1", "decimation": "3.2.2", "planes": "3.2.3",
                  "floor": "3.2.4", "contour": "3.2.5"},
    ),
}

#: Thesis Table 8 (3.2.6, experiment 2): contour error in cm by (faces, pixel size in m).
THESIS_TABLE8: dict[tuple[int, float], float] = {
    (1000, 0.05): 3.75, (1000, 0.10): 4.68, (1000, 0.20): 7.67,
    (3000, 0.05): 3.91, (3000, 0.10): 4.29, (3000, 0.20): 6.19,
    (6000, 0.05): 1.34, (6000, 0.10): 3.30, (6000, 0.20): 5.13,
}

#: Thesis Table 9: seconds per frame of each stage (AMD FX-6300, MATLAB), by experiment.
THESIS_TABLE9: dict[str, dict[str, float]] = {
    "exp1": {"read": 3.0, "decimate": 1.5, "ransac": 0.015, "region_growing": 10.0,
             "total": 15.5},
    "exp2": {"read": 10.0, "decimate": 6.0, "ransac": 0.040, "region_growing": 22.0,
             "total": 40.0},
}

#: Thesis Table 10: seconds for the contour extraction and error calculation, by experiment.
THESIS_TABLE10: dict[str, float] = {"exp1": 1.0, "exp2": 2.0}


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``; ValueError listing the known ones otherwise."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}") from None


def experiment_params(experiment: Experiment, base: PipelineParams | None = None, *,
                      seed: int = 0) -> PipelineParams:
    """The experiment's pipeline parameters (thesis settings) over ``base``'s."""
    data = (base or PipelineParams()).to_dict()
    for section, values in experiment.map_params.items():
        data[section].update(values)
    data["rotation_source"] = experiment.rotation_source
    data["seed"] = seed
    return PipelineParams.from_dict(data)


# ----------------------------------------------------------------------------- running


@dataclass(eq=False)
class ExperimentRun:
    """One seed of an experiment, run end to end.

    Attributes
    ----------
    seed : int
    out : Path
        Folder holding ``capture/``, ``map/`` and ``metrics.json``.
    result : mapping.results.MapResult
        The map, in memory (with per-frame artifacts when the mapper offers them).
    score : eval.metrics.MapScore
    manifest : dict
        The capture's ``capture.json``.
    truth : dict
        The capture's ground truth (:func:`scenes.ground_truth.load_ground_truth`).
    wall_s : dict of str to float
        Seconds of ``capture``, ``map`` (with writing it) and ``score``.
    """

    seed: int
    out: Path
    result: object
    score: object
    manifest: dict
    truth: dict
    wall_s: dict

    @property
    def capture_dir(self) -> Path:
        return self.out / "capture"

    @property
    def map_dir(self) -> Path:
        return self.out / "map"


def map_with_artifacts(capture_dir: Path, params: PipelineParams,
                       progress: ProgressCallback | None = None):
    """``mapping.pipeline.map_capture``, asking for per-frame artifacts when it offers them."""
    from mapping.pipeline import map_capture

    if "keep_artifacts" in inspect.signature(map_capture).parameters:
        return map_capture(capture_dir, params, progress=progress, keep_artifacts=True)
    return map_capture(capture_dir, params, progress=progress)


def run_experiment(experiment: Experiment, out: str | Path, *, spec, noise, seed: int,
                   params: PipelineParams, trajectory: str | None = None,
                   capture_options: dict | None = None,
                   progress: ProgressCallback | None = None,
                   compare_rule_sets: bool = True,
                   gt_phases: int | None = None) -> ExperimentRun:
    """Capture, map and score one seed of ``experiment`` into ``out``.

    Parameters
    ----------
    experiment : Experiment
    out : path
        Gets ``capture/``, ``map/`` (``map.json``, ``map.png``) and ``metrics.json``.
    spec : KinectSpec
    noise : NoiseModel
    seed : int
        Seed of the capture's noise; RANSAC's seed is ``params.seed``.
    params : PipelineParams
    trajectory : str, optional
        The scene's trajectory (its first by default).
    capture_options : dict, optional
        More keyword arguments of :func:`sim.capture.write_capture` (``encoding``, ``mesh``...).
    progress : callable(done, total), optional
        Called after each captured and each mapped frame (``total`` = 2 x frames).
    compare_rule_sets : bool
        Also map the capture by the other rule set (``out/rules/<rules>/map``) and score both
        by their own rules into ``metrics.json``'s ``extra.rules`` (:func:`compare_rules`).
    gt_phases : int, optional
        Placements per axis of the 2.7 metric's grid (1: the single placement; default
        :data:`eval.metrics.THESIS_GT_PHASES`).
    """
    from eval.atomic import write_json_atomic
    from eval.score import score_capture_map
    from mapping.pipeline import write_map
    from scenes.builtin import get_scene
    from scenes.ground_truth import load_ground_truth
    from sim.capture import write_capture

    out = Path(out)
    if experiment.scene_file is not None:
        from scenes.io import load_scene_file

        scene = load_scene_file(experiment.scene_file)
    else:
        scene = get_scene(experiment.scene)
    n = len(scene.trajectory(trajectory).poses)
    wall: dict[str, float] = {}

    clock = time.perf_counter()
    write_capture(scene, out / "capture", spec=spec, trajectory=trajectory, noise=noise,
                  seed=seed, **(capture_options or {}),
                  progress=None if progress is None else (lambda k, _t: progress(k, 2 * n)))
    wall["capture"] = time.perf_counter() - clock

    clock = time.perf_counter()
    result = map_with_artifacts(
        out / "capture", params,
        progress=None if progress is None else (lambda k, _t: progress(n + k + 1, 2 * n)))
    write_map(result, out / "map", capture_dir=str(out / "capture"))
    wall["map"] = time.perf_counter() - clock

    clock = time.perf_counter()
    score = score_capture_map(out / "capture", out / "map",
                              **({} if gt_phases is None else {"gt_phases": gt_phases}))
    wall["score"] = time.perf_counter() - clock
    manifest = json.loads((out / "capture" / "capture.json").read_text())
    score.extra.update({
        "experiment": experiment.name, "seed": int(seed), "noise": manifest.get("noise"),
        "rotation_source": params.rotation_source,
        "n_frames": len(result.frames),
        "planes_per_frame": [len(frame.planes) for frame in result.frames],
        "true_rotation_deg": true_relative_yaw_deg(manifest),
        "estimated_rotation_deg": [frame.estimated_rotation_deg for frame in result.frames[1:]],
        "wall_s": dict(wall),
    })
    if compare_rule_sets:
        score.extra["rules"] = compare_rules(out / "capture", params, out / "map",
                                             out / "rules")
        score.extra["rules_used"] = rules_of(params)
    comparison = compare_pose_sources(out / "capture", params, out / "pose_comparison")
    if comparison is not None:
        score.extra["pose_comparison"] = comparison
    write_json_atomic(out / "metrics.json", score.to_dict())

    truth = load_ground_truth(out / "capture" / "ground_truth.geojson")
    return ExperimentRun(seed=seed, out=out, result=result, score=score, manifest=manifest,
                         truth=truth, wall_s=wall)


#: The figures :func:`compare_rules` keeps per rule set.
RULES_KEYS = ("boundary_error_cm", "contour_error_cm", "contour_error_std_cm",
              "contour_error_single_cm", "contour_error_imresize_cm", "iou")


def params_for_rules(params: PipelineParams, rules: str) -> PipelineParams:
    """``params`` with the rule set ``rules`` (:data:`mapping.params.RULE_PARAMS`) applied."""
    from mapping.params import RULE_PARAMS, merge_params_dicts

    if rules not in RULE_PARAMS:
        raise ValueError(f"rules must be one of {', '.join(RULE_PARAMS)}, got {rules!r}")
    return PipelineParams.from_dict(merge_params_dicts(params.to_dict(), RULE_PARAMS[rules]))


def rules_of(params: PipelineParams) -> str:
    """``"thesis"`` when ``params`` follow the thesis's rule set, else ``"floorbench"``."""
    thesis = params_for_rules(params, "thesis")
    return "thesis" if thesis.raster == params.raster and thesis.contour == params.contour \
        else "floorbench"


def rules_row(capture_dir: str | Path, map_dir: str | Path, rules: str) -> dict:
    """One rule set's figures of a map made by it (:data:`RULES_KEYS`).

    ``"floorbench"``: every piece of the contour with its holes against every true ring (the
    primary score, the 2.7 metric as the mean over grid placements and at the single one);
    ``"thesis"``: the outer contour against the truth's exterior rings
    (:func:`eval.metrics.thesis_rules_scores`). Both carry the literal ``imresize`` metric of
    the outer contour's pixels and the IoU of the mapped floor.
    """
    from eval.score import score_capture_map

    score = score_capture_map(capture_dir, map_dir, rules="thesis")
    thesis = score.thesis_rules
    if rules == "thesis":
        return {key: thesis[key] for key in RULES_KEYS}
    return {"boundary_error_cm": score.boundary_error_cm,
            "contour_error_cm": score.contour_error_cm,
            "contour_error_std_cm": score.contour_error_std_cm,
            "contour_error_single_cm": score.contour_error_single_cm,
            "contour_error_imresize_cm": thesis["contour_error_imresize_cm"],
            "iou": score.iou}


def compare_rules(capture_dir: str | Path, params: PipelineParams, map_dir: str | Path,
                  out: str | Path) -> dict:
    """The map of ``map_dir`` (made with ``params``) and the same capture mapped by the other
    rule set (into ``out/<rules>/map``), each scored by its own rules (:func:`rules_row`).

    Returns
    -------
    dict
        ``{"floorbench": row, "thesis": row}``.
    """
    from mapping.pipeline import map_capture, write_map

    mine = rules_of(params)
    other = "thesis" if mine == "floorbench" else "floorbench"
    other_dir = Path(out) / other / "map"
    write_map(map_capture(capture_dir, params_for_rules(params, other)), other_dir,
              capture_dir=str(capture_dir))
    rows = {mine: rules_row(capture_dir, map_dir, mine),
            other: rules_row(capture_dir, other_dir, other)}
    return {rules: rows[rules] for rules in ("floorbench", "thesis")}


#: The scores :func:`compare_pose_sources` keeps per row.
POSE_COMPARISON_KEYS = ("boundary_error_cm", "contour_error_cm", "iou", "false_floor_m2")


def compare_pose_sources(capture_dir: str | Path, params: PipelineParams,
                         out: str | Path) -> dict | None:
    """A capture with noisy odometry mapped three ways: the noisy odometry, the true odometry,
    and ``params.pose_source`` when that is ``"planes"`` or ``"icp"``.

    The true odometry (``frames[k].true_odometry`` of ``capture.json``, recorded beside the
    noisy one) is the reference the plane-based pose should come back to; the noisy
    odometry is what it has to beat. Each row is mapped into ``out/<row>/map`` and scored
    against the capture's ground truth; the true-odometry row reads a copy of
    ``capture.json`` (``out/true_odometry_capture``) whose frames are hard links to the
    capture's.

    Parameters
    ----------
    capture_dir : path
        A simulated capture.
    params : PipelineParams
        The run's parameters; only ``pose_source`` changes between rows.
    out : path

    Returns
    -------
    dict or None
        ``{row: {key: value}}`` over :data:`POSE_COMPARISON_KEYS`, rows ``"odometry"``,
        ``"true_odometry"`` and the pose source's; None when the capture's odometry is the
        true one (no odometry noise), where there is nothing to compare.
    """
    from eval.score import score_capture_map
    from mapping.pipeline import map_capture, write_map

    capture_dir, out = Path(capture_dir), Path(out)
    manifest = json.loads((capture_dir / "capture.json").read_text())
    frames = manifest["frames"]
    if not all("true_odometry" in f for f in frames) or \
            all(f["true_odometry"] == f["odometry"] for f in frames):
        return None
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    true_capture = out / "true_odometry_capture"
    true_capture.mkdir()
    # hard links where the file system allows (no copy of the frames), else copies
    shutil.copytree(capture_dir / "frames", true_capture / "frames", copy_function=_link_or_copy)
    _link_or_copy(capture_dir / "ground_truth.geojson", true_capture / "ground_truth.geojson")
    true_manifest = {**manifest, "frames": [{**f, "odometry": f["true_odometry"]}
                                            for f in frames]}
    (true_capture / "capture.json").write_text(json.dumps(true_manifest, indent=2) + "\n")

    rows = {"odometry": (capture_dir, "odometry"), "true_odometry": (true_capture, "odometry")}
    if params.pose_source != "odometry":
        rows[params.pose_source] = (capture_dir, params.pose_source)
    comparison = {}
    for row, (source_dir, pose_source) in rows.items():
        row_params = dataclasses.replace(params, pose_source=pose_source)
        write_map(map_capture(source_dir, row_params), out / row / "map",
                  capture_dir=str(source_dir))
        score = score_capture_map(source_dir, out / row / "map").to_dict()
        comparison[row] = {key: score.get(key) for key in POSE_COMPARISON_KEYS}
    return comparison


def _link_or_copy(source, target) -> None:
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def true_relative_yaw_deg(manifest: dict) -> list[float]:
    """Per consecutive frame pair of a capture, the true heading change, degrees (wrapped)."""
    yaws = [float(frame["true_pose"]["yaw_deg"]) for frame in manifest["frames"]]
    return [float((b - a + 180.0) % 360.0 - 180.0) for a, b in itertools.pairwise(yaws)]


# ----------------------------------------------------------------------------- Table 8


@dataclass(frozen=True)
class Table8Cell:
    """One cell of Table 8: our errors at (faces, pixel size) beside the thesis's.

    Attributes
    ----------
    faces : int
    pixel_size_m : float
    thesis_cm : float or None
    score : dict
        ``MapScore.to_dict()`` of the cell's map.
    """

    faces: int
    pixel_size_m: float
    thesis_cm: float | None
    score: dict

    @property
    def contour_error_cm(self) -> float:
        return float(self.score["contour_error_cm"])

    @property
    def contour_error_subpixel_cm(self) -> float | None:
        value = self.score.get("contour_error_subpixel_cm")
        return None if value is None else float(value)

    @property
    def boundary_error_cm(self) -> float | None:
        """The primary score (every piece and ring, no raster)."""
        value = self.score.get("boundary_error_cm")
        return None if value is None else float(value)

    def rules_value(self, rules: str, key: str) -> float | None:
        """``key`` of the rule set ``rules`` (``score["rules"]``), when it was measured."""
        value = (self.score.get("rules") or {}).get(rules, {}).get(key)
        return None if value is None else float(value)

    @property
    def contour_error_phase_mean_cm(self) -> float | None:
        """The pixel contour's error averaged over grid placements, when it was measured."""
        value = self.score.get("contour_error_phase_mean_cm")
        return None if value is None else float(value)


def _decimated_capture(capture_dir: Path, out_dir: Path, target_faces: int,
                       progress: Callable[[], None] | None = None) -> None:
    """A copy of a capture folder whose frames are decimated to ``target_faces``.

    Decimation is the slow stage and depends on the face count only, so each face count is
    decimated once and mapped at every pixel size with decimation off.
    """
    from kinect_model.ply import read_ply, write_ply
    from mapping.decimate import decimate

    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        (tmp / "frames").mkdir()
        manifest = json.loads((capture_dir / "capture.json").read_text())
        for frame in manifest["frames"]:
            mesh = read_ply(capture_dir / frame["file"])
            vertices, faces = decimate(mesh.vertices, mesh.faces, target_faces)
            (tmp / frame["file"]).parent.mkdir(parents=True, exist_ok=True)
            write_ply(tmp / frame["file"], vertices, faces,
                      comments=[f"decimated to {target_faces} faces by floorbench table8"])
            if progress is not None:
                progress()
        manifest["decimated_to_faces"] = int(target_faces)
        (tmp / "capture.json").write_text(json.dumps(manifest, indent=2) + "\n")
        shutil.copy2(capture_dir / "ground_truth.geojson", tmp / "ground_truth.geojson")
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.replace(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def run_table8(capture_dir: str | Path, out: str | Path, params: PipelineParams, *,
               faces: Sequence[int] = (1000, 3000, 6000),
               pixel_sizes_m: Sequence[float] = (0.05, 0.10, 0.20),
               phase_samples: int = 3,
               progress: ProgressCallback | None = None,
               compare_rule_sets: bool = True) -> list[Table8Cell]:
    """Map one capture at every (faces, pixel size) of Table 8 and score each map.

    Each face count is decimated once (``out/faces_N/capture``), then mapped with decimation off
    at every pixel size (``out/faces_N/pixel_Pcm/map`` with its ``metrics.json``); the other
    pipeline parameters are ``params``'s.

    Parameters
    ----------
    capture_dir : path
        A simulated capture folder (with ground truth).
    out : path
    params : PipelineParams
    faces : sequence of int
    pixel_sizes_m : sequence of float, metres
    phase_samples : int >= 0
        Each cell's pixel contour is also scored at ``phase_samples ** 2`` placements of the
        raster grid (:func:`eval.score.phase_averaged_contour_error`), giving
        ``contour_error_phase_mean_cm`` and ``contour_error_phase_std_cm``; 0 skips it.
    progress : callable(done, total), optional
    compare_rule_sets : bool
        Also map each cell by the other rule set (``.../pixel_Pcm/rules/<rules>/map``) and
        keep both rule sets' figures in the cell's ``score["rules"]`` (:func:`compare_rules`).

    Returns
    -------
    list of Table8Cell
        In ``faces``-major order.
    """
    from eval.atomic import write_json_atomic
    from eval.score import phase_averaged_contour_error, score_capture_map
    from mapping.capture_io import read_capture
    from mapping.pipeline import map_capture, write_map

    faces = [int(f) for f in faces]
    pixel_sizes_m = [float(p) for p in pixel_sizes_m]
    if not faces or any(f < 4 for f in faces):
        raise ValueError(f"faces must be face counts >= 4, got {faces!r}")
    if not pixel_sizes_m or any(not p > 0 for p in pixel_sizes_m):
        raise ValueError(f"pixel_sizes_m must be sizes > 0, got {pixel_sizes_m!r}")
    if isinstance(phase_samples, bool) or not isinstance(phase_samples, int) or phase_samples < 0:
        raise ValueError(f"phase_samples must be an integer >= 0, got {phase_samples!r}")
    capture_dir, out = Path(capture_dir), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_frames = len(read_capture(capture_dir))
    total = len(faces) * (n_frames + len(pixel_sizes_m))
    done = 0

    def step() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    cells = []
    for n_faces in faces:
        decimated = out / f"faces_{n_faces}" / "capture"
        decimated.parent.mkdir(parents=True, exist_ok=True)
        _decimated_capture(capture_dir, decimated, n_faces, progress=step)
        for pixel in pixel_sizes_m:
            data = params.to_dict()
            data["decimation"] = {"target_faces": n_faces, "enabled": False}
            data["raster"]["pixel_size_m"] = pixel
            cell_params = PipelineParams.from_dict(data)
            map_dir = out / f"faces_{n_faces}" / f"pixel_{100 * pixel:g}cm" / "map"
            result = map_capture(decimated, cell_params)
            write_map(result, map_dir, capture_dir=str(decimated))
            score = score_capture_map(decimated, map_dir).to_dict()
            if phase_samples:
                phased = phase_averaged_contour_error(decimated, result, samples=phase_samples)
                score["contour_error_phase_mean_cm"] = phased["mean_cm"]
                score["contour_error_phase_std_cm"] = phased["std_cm"]
            if compare_rule_sets:
                score["rules"] = compare_rules(decimated, cell_params, map_dir,
                                               map_dir.parent / "rules")
            score["extra"] = {**score.get("extra", {}), "faces": n_faces, "pixel_size_m": pixel}
            write_json_atomic(map_dir.parent / "metrics.json", score)
            cells.append(Table8Cell(n_faces, pixel, THESIS_TABLE8.get((n_faces, round(pixel, 4))),
                                    score))
            step()
    return cells


def table8_trends(cells: Sequence[Table8Cell], key: str = "contour_error_cm",
                  rules: str | None = None) -> dict[str, bool]:
    """The thesis's Table 8 trends in our cells.

    ``key`` is read from each cell's score, or, with ``rules``, from that rule set's figures
    (``score["rules"][rules]``).

    Returns
    -------
    dict
        ``grows_with_pixel``: at every face count the error grows with the pixel size;
        ``more_faces_no_worse``: at every pixel size the most faces give an error no larger than
        the fewest.
    """
    by = {(c.faces, c.pixel_size_m): (c.score.get(key) if rules is None
                                      else c.rules_value(rules, key)) for c in cells}
    faces = sorted({c.faces for c in cells})
    pixels = sorted({c.pixel_size_m for c in cells})
    if any(v is None for v in by.values()):
        return {"grows_with_pixel": False, "more_faces_no_worse": False}
    grows = all(by[(f, a)] < by[(f, b)] for f in faces for a, b in itertools.pairwise(pixels))
    no_worse = all(by[(faces[-1], p)] <= by[(faces[0], p)] for p in pixels)
    return {"grows_with_pixel": bool(grows), "more_faces_no_worse": bool(no_worse)}


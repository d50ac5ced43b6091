"""Mapping options shared by ``map`` and ``run``: the thesis's parameters on the command line.

Precedence, lowest first: the pipeline's defaults, the experiment's settings (``base``, for
``run``), the rule set of ``--rules``, the TOML file of ``--params``, then the single-value
flags (``--faces`` ...).
"""

from __future__ import annotations

import argparse

__all__ = ["add_map_options", "map_params_from_args"]


def map_params_from_args(args, base: dict | None = None):
    """The :class:`mapping.params.PipelineParams` of parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From a parser given :func:`add_map_options` (missing attributes count as not given).
    base : dict, optional
        Overrides of the defaults in ``PipelineParams.from_dict`` layout (an experiment's).

    Raises
    ------
    ValueError
        For an unreadable or invalid ``--params`` file (``"<file>: <what is wrong>"``) or a bad
        value.
    """
    from mapping.params import PipelineParams, merge_params_dicts, read_params_toml

    from mapping.params import RULE_PARAMS

    data = merge_params_dicts(PipelineParams().to_dict(), base or {})
    rules = getattr(args, "rules", None)
    if rules:
        data = merge_params_dicts(data, RULE_PARAMS[rules])
    where = None
    params_file = getattr(args, "params", None)
    if params_file:
        data = merge_params_dicts(data, read_params_toml(params_file))
        where = str(params_file)
    overrides = {
        ("decimation", "target_faces"): getattr(args, "faces", None),
        ("ransac", "distance_threshold_m"): getattr(args, "ransac_threshold", None),
        ("ransac", "min_consensus_fraction"): getattr(args, "ransac_fraction", None),
        ("region_growing", "normal_threshold"): getattr(args, "normal_threshold", None),
        ("raster", "pixel_size_m"): getattr(args, "pixel_size", None),
    }
    common = getattr(args, "common_points", None)
    if common is not None:
        overrides[("common_points", "enabled")] = common == "on"
    for (section, key), value in overrides.items():
        if value is not None:
            data[section][key] = value
    if getattr(args, "rotation", None):
        data["rotation_source"] = args.rotation
    if getattr(args, "pose", None):
        data["pose_source"] = args.pose
    if getattr(args, "seed", None) is not None:
        data["seed"] = args.seed
    return PipelineParams.from_dict(data, where=where)


def add_map_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("mapping (defaults: the thesis's experiment 2)")
    group.add_argument("--params", metavar="FILE",
                       help="TOML file of pipeline parameters, tables [decimation], [ransac], "
                            "[floor], [region_growing], [merge], [common_points], [raster], "
                            "[contour], [pose], [map_planes] and top-level rotation_source / "
                            "pose_source / seed (the flags below override it; every value used is written into map.json)")
    group.add_argument("--rules", choices=["floorbench", "thesis"],
                       help="rule set: floorbench's (default: a pixel is floor where its centre "
                            "is in a floor triangle, the contour along the pixels' outer edges, "
                            "every piece scored) or the thesis's own (2.6-2.7: pixels holding "
                            "a floor point, the traced boundary back to metres as "
                            "x = min(x) + p j, outer contour only, the imresize metric)")
    group.add_argument("--faces", type=int, metavar="N",
                       help="decimate each frame to N faces (thesis 2.2; default 6000)")
    group.add_argument("--ransac-threshold", type=float, metavar="M",
                       help="RANSAC inlier distance, metres (thesis 2.3; default 0.015)")
    group.add_argument("--ransac-fraction", type=float, metavar="F",
                       help="share of points a plane needs (thesis 2.3; default 0.12)")
    group.add_argument("--normal-threshold", type=float, metavar="T",
                       help="region growing: 1 - |cos| limit (thesis 2.4; default 0.3)")
    group.add_argument("--pixel-size", type=float, metavar="M",
                       help="raster pixel size, metres (thesis 2.6; default 0.05)")
    group.add_argument("--rotation", choices=["odometry", "planes"],
                       help="rotation between frames from the odometry or from matched wall "
                            "normals, odometry as the fallback (thesis 2.5; default odometry)")
    group.add_argument("--pose", choices=["odometry", "planes", "icp"],
                       help="frame poses from the odometry (rotation by --rotation), from the "
                            "floor and the walls matched with the previous frame (full "
                            "rotation by Kabsch, translation by least squares over the plane "
                            "offsets, the odometry for what they leave open), or those refined "
                            "by point-to-plane ICP on the floor and wall points (default "
                            "odometry)")
    group.add_argument("--common-points", choices=["on", "off"],
                       help="remove the floor of each frame already inside the contour of the "
                            "frames before (thesis 2.8; default on)")

"""What the sub-commands share: consoles, progress bars, sensor and mapping options."""

from __future__ import annotations

import argparse
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["console", "err_console", "parse_resolution", "progress_bar", "load_scene",
           "noise_from_args", "spec_from_args", "map_params_from_args", "fmt",
           "add_sensor_options", "add_map_options"]

console = Console(stderr=False, highlight=False)
err_console = Console(stderr=True, highlight=False)


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    if width < 2 or height < 2:
        raise argparse.ArgumentTypeError(f"resolution must be at least 2x2, got {text!r}")
    return width, height


@contextmanager
def progress_bar(description: str, total: int, *, enabled: bool = True):
    """A progress bar; yields ``update(done, total)``."""
    if not enabled:
        yield lambda done, total: None
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn()]
    with Progress(*columns, console=err_console, transient=True) as progress:
        task = progress.add_task(description, total=total)
        yield lambda done, total_: progress.update(task, completed=done, total=total_)


# ----------------------------------------------------------------------------- sub-commands

def load_scene(args):
    from scenes.builtin import get_scene
    from scenes.io import load_scene_file

    if getattr(args, "scene_file", None):
        return load_scene_file(args.scene_file)
    return get_scene(args.scene)


def noise_from_args(args):
    from kinect_model.noise import noise_from_name

    if args.noise == "gaussian":
        return noise_from_name("gaussian", sigma_m=args.noise_sigma)
    return noise_from_name(args.noise)


def spec_from_args(args, overrides: dict | None = None):
    from dataclasses import replace

    from kinect_model.spec import KinectSpec

    width, height = args.resolution
    return replace(KinectSpec().with_resolution(width, height), **(overrides or {}))


def map_params_from_args(args, base: dict | None = None):
    from mapping.params import PipelineParams

    data = PipelineParams().to_dict()
    for section, values in (base or {}).items():
        data[section].update(values)
    overrides = {
        ("decimation", "target_faces"): getattr(args, "faces", None),
        ("ransac", "distance_threshold_m"): getattr(args, "ransac_threshold", None),
        ("ransac", "min_consensus_fraction"): getattr(args, "ransac_fraction", None),
        ("region_growing", "normal_threshold"): getattr(args, "normal_threshold", None),
        ("raster", "pixel_size_m"): getattr(args, "pixel_size", None),
    }
    for (section, key), value in overrides.items():
        if value is not None:
            data[section][key] = value
    if getattr(args, "rotation", None):
        data["rotation_source"] = args.rotation
    data["seed"] = args.seed
    return PipelineParams.from_dict(data)


def fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.2f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def add_sensor_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("sensor")
    group.add_argument("--resolution", type=parse_resolution, default=(640, 480), metavar="WxH",
                       help="depth image size (default 640x480, the Kinect v1's)")
    group.add_argument("--noise", choices=["none", "gaussian"], default="none",
                       help="depth noise model (default none)")
    group.add_argument("--noise-sigma", type=float, default=0.002, metavar="M",
                       help="sigma of the gaussian noise, metres (default 0.002)")
    group.add_argument("--trajectory", default=None, help="the scene's trajectory (default its first)")
    group.add_argument("--ascii", action="store_true", help="write ASCII PLY (default binary)")


def add_map_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("mapping (defaults: the thesis's experiment 2)")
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
                       help="rotation between frames from the odometry or from plane normals "
                            "(thesis 2.5; default odometry)")

"""Sensor options shared by ``capture`` and ``run``: preset, resolution, noise, mesh, encoding."""

from __future__ import annotations

import argparse

__all__ = ["parse_resolution", "noise_from_args", "spec_from_args", "mesh_from_args",
           "encoding_from_args", "odometry_noise_from_args", "renderer_from_args",
           "add_sensor_options", "add_renderer_option"]

_PRESETS = ("kinect-v1", "kinect-v1-near", "kinect-v1-fusion", "320x240", "80x60",
            "kinect-v1-square", "kinect-v1-real")
#: --noise choices: the models and the TOML presets (kinect_model.noise.NOISE_PRESETS).
_NOISES = ("none", "gaussian", "kinect", "kinect-v1-real")
_ENCODINGS = ("binary_little_endian", "binary_big_endian", "ascii")
_RENDERERS = ("raycast", "gl")       # sim.render.RENDERERS (not imported: mujoco loads slowly)


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    if width < 2 or height < 2:
        raise argparse.ArgumentTypeError(f"resolution must be at least 2x2, got {text!r}")
    return width, height


def parse_noise(text: str) -> str:
    """``--noise``: one of :data:`_NOISES` or the path of a noise preset file (``*.toml``, as
    ``floorbench calibrate --out`` writes); the file is read when the noise is built."""
    if text in _NOISES or text.endswith(".toml"):
        return text
    raise argparse.ArgumentTypeError(f"expected one of {', '.join(_NOISES)} or a preset file "
                                     f"(*.toml), got {text!r}")


def noise_from_args(args):
    from kinect_model.noise import noise_from_name

    name = getattr(args, "noise", "none")
    if name == "gaussian":
        return noise_from_name("gaussian", sigma_m=args.noise_sigma)
    return noise_from_name(name)


def spec_from_args(args, overrides: dict | None = None):
    """The sensor: ``--sensor`` preset, ``--resolution`` if given, then ``overrides``."""
    from dataclasses import replace

    from kinect_model.spec import spec_from_preset

    spec = spec_from_preset(getattr(args, "sensor", None) or "kinect-v1")
    resolution = getattr(args, "resolution", None)
    if resolution is not None:
        spec = spec.with_resolution(*resolution)
    return replace(spec, **(overrides or {}))


def mesh_from_args(args) -> tuple[str, object]:
    """``(mode, FusionParams or None)`` from ``--mesh`` and ``--voxels-per-metre``."""
    from kinect_model.fusion import FusionParams

    mode = getattr(args, "mesh", "grid")
    if mode != "fusion":
        return mode, None
    vpm = getattr(args, "voxels_per_metre", None)
    return mode, FusionParams() if vpm is None else FusionParams(voxels_per_metre=vpm)


def odometry_noise_from_args(args):
    """The :class:`sim.odometry.OdometryNoise` of ``--odometry-noise`` / ``--odometry-drift``.

    None when neither is given (the capture's odometry is then exact).
    """
    from sim.odometry import OdometryNoise

    sigma = getattr(args, "odometry_noise", None)
    drift = getattr(args, "odometry_drift", None)
    if sigma is None and drift is None:
        return None
    sigma_m, sigma_deg = sigma if sigma is not None else (0.0, 0.0)
    drift_scale, drift_deg = drift if drift is not None else (0.0, 0.0)
    return OdometryNoise(sigma_translation_m=sigma_m, sigma_rotation_deg=sigma_deg,
                         drift_scale=drift_scale, drift_rotation_deg=drift_deg)


def renderer_from_args(args) -> str:
    """The depth backend of ``--renderer`` (``raycast`` when the command has no such option)."""
    return getattr(args, "renderer", None) or "raycast"


def capture_options_from_args(args) -> dict:
    """The :func:`sim.capture.write_capture` keywords of the sensor options other than the
    spec and the depth noise: PLY encoding, depth backend, mesh mode and odometry noise."""
    mesh, fusion = mesh_from_args(args)
    try:
        odometry_noise = odometry_noise_from_args(args)
    except ValueError as exc:      # the CLI turns it into one line and exit 2
        raise ValueError(f"--odometry-noise/--odometry-drift: {exc}") from exc
    return {"encoding": encoding_from_args(args), "renderer": renderer_from_args(args),
            "mesh": mesh, "fusion": fusion, "odometry_noise": odometry_noise}


def encoding_from_args(args) -> str:
    if getattr(args, "ascii", False):
        return "ascii"
    return getattr(args, "ply_encoding", None) or "binary_little_endian"


def add_sensor_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("sensor")
    group.add_argument("--sensor", choices=_PRESETS, default="kinect-v1", metavar="PRESET",
                       help="sensor preset: kinect-v1 (640x480, 0.8-3.5 m; default), "
                            "kinect-v1-near (0.4-3.0 m), kinect-v1-fusion (0.35-8 m, Kinect "
                            "Fusion Explorer), 320x240, 80x60, kinect-v1-square (square "
                            "pixels: 57 x 44.3 deg), kinect-v1-real (square, 0.5-8 m: the "
                            "readings beyond 3.5 m kept)")
    group.add_argument("--resolution", type=parse_resolution, default=None, metavar="WxH",
                       help="depth image size, overriding the preset's (default 640x480)")
    group.add_argument("--noise", type=parse_noise, default="none",
                       metavar="{" + ",".join(_NOISES) + ",FILE.toml}",
                       help="depth noise model (default none); kinect = projector shadow, "
                            "lateral and axial noise (Nguyen 2012), dropout, 1/8 px disparity "
                            "quantisation; kinect-v1-real = the same calibrated on real TUM "
                            "frames (floorbench calibrate), with correlated axial noise, a "
                            "fixed disparity pattern, gradual dropout and the registration "
                            "border; FILE.toml = a preset file of floorbench calibrate --out")
    group.add_argument("--noise-sigma", type=float, default=0.002, metavar="M",
                       help="sigma of the gaussian noise, metres (default 0.002)")
    group.add_argument("--mesh", choices=["grid", "fusion"], default="grid",
                       help="frame mesh: grid (organized pixel triangulation; default) or fusion "
                            "(TSDF volume + marching cubes, as Kinect Fusion Explorer)")
    group.add_argument("--voxels-per-metre", type=float, default=None, metavar="N",
                       help="TSDF voxels per metre for --mesh fusion (default 256, the "
                            "Explorer's; its 512x384x512 volume then spans 2 x 1.5 x 2 m)")
    group.add_argument("--odometry-noise", type=float, nargs=2, default=None,
                       metavar=("SIGMA_M", "SIGMA_DEG"),
                       help="Gaussian odometry error per step: translation sigma per axis "
                            "(metres) and heading sigma (degrees), e.g. 0.05 2; capture.json "
                            "keeps the exact odometry in frames[k].true_odometry (default: exact)")
    group.add_argument("--odometry-drift", type=float, nargs=2, default=None,
                       metavar=("SCALE", "DEG"),
                       help="systematic odometry error per step: translation scale error "
                            "(0.02 = 2%% long) and heading bias (degrees)")
    group.add_argument("--trajectory", default=None, help="the scene's trajectory (default its first)")
    group.add_argument("--ply-encoding", choices=_ENCODINGS, default="binary_little_endian",
                       help="PLY encoding of the frames (default binary_little_endian)")
    group.add_argument("--ascii", action="store_true", help="write ASCII PLY (= --ply-encoding ascii)")


def add_renderer_option(parser: argparse.ArgumentParser) -> None:
    """``--renderer {raycast,gl}``, for the commands that pass it on to ``write_capture``."""
    group = next((g for g in parser._action_groups if g.title == "sensor"), parser)
    group.add_argument("--renderer", choices=_RENDERERS, default="raycast",
                       help="depth backend: raycast (mujoco.mj_multiRay, no OpenGL; default) or "
                            "gl (MuJoCo's offscreen depth rendering, needs MUJOCO_GL=egl or "
                            "osmesa; the same depth within 1 mm, several times faster)")

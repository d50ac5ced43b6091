"""Sensor options shared by ``capture`` and ``run``: resolution, noise, trajectory, PLY encoding."""

from __future__ import annotations

import argparse

__all__ = ["parse_resolution", "noise_from_args", "spec_from_args", "add_sensor_options"]


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    if width < 2 or height < 2:
        raise argparse.ArgumentTypeError(f"resolution must be at least 2x2, got {text!r}")
    return width, height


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

"""``floorbench realism``: real frames beside simulated ones at the same poses (issue 18)."""

from __future__ import annotations

from pathlib import Path

from eval.commands.calibrate import _load_options, add_common_real_options
from eval.commands.common import console, err_console
from eval.outputs import add_force_option


def run(args) -> int:
    from eval.realism import run_realism

    summary = run_realism(args.real_dir, Path(args.out), noises=tuple(args.noise),
                          replica=args.replica, seed=args.seed, backend=args.renderer,
                          pipeline=args.pipeline, tolerance=args.tolerance,
                          load_options=_load_options(args), force=args.force,
                          progress=lambda text: err_console.print(f"[dim]{text}[/dim]"))
    from eval.realism import report_markdown

    console.print(report_markdown(summary))
    console.print(f"wrote {Path(args.out) / 'realism.md'}, realism.json and realism.png")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "realism", help="statistics of real frames beside simulated ones at the real poses",
        description="Measure the statistics of issue 18 on real depth frames and on frames "
                    "simulated at the same poses against a replica (tum-cabinet: floor + box "
                    "for TUM fr3/cabinet; plane: each frame's own plane), through each --noise; "
                    "write realism.md (the table, targets checked), realism.json and "
                    "realism.png (sd vs range, autocorrelation vs lag, dropout vs incidence and "
                    "range, the fixed pattern).")
    add_common_real_options(p)
    p.add_argument("--out", required=True,
                   help="output folder (replaced only if it is an earlier realism folder, or "
                        "with --force; never the real frames' folder)")
    add_force_option(p)
    p.add_argument("--noise", nargs="+", default=["kinect-v1-real", "kinect"],
                   help="noise models to simulate (default: kinect-v1-real kinect)")
    p.add_argument("--replica", choices=["auto", "tum-cabinet", "plane"], default="auto",
                   help="the replica scene (default auto: tum-cabinet for tum_fr3_cabinet, "
                        "else plane)")
    p.add_argument("--renderer", choices=["raycast", "gl"], default="raycast",
                   help="depth backend of the tum-cabinet replica (default raycast)")
    p.add_argument("--pipeline", action="store_true",
                   help="also map real and simulated frames with run real-tum (TUM only)")
    p.add_argument("--tolerance", type=float, default=None,
                   help="relative tolerance of the targets (default 0.2 on tum_fr3_cabinet, "
                        "0.3 held out)")
    p.set_defaults(func=run)

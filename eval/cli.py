"""The ``floorbench`` command line: one entry point, a sub-command per job.

Errors a user can cause (a bad file, a bad parameter) are :class:`FloorbenchError` or
``ValueError``; each becomes one line on stderr and exit code 2. Anything else is a bug: exit
code 1 and a hint to re-run with ``--debug`` for the traceback.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
# One BLAS thread unless the user asks for more: floorbench's products are tall and thin ((n, 3)
# by (3, 3)), where OpenBLAS's threads spin rather than help. Measured on the 2-core machine on
# the exp2 capture: the same map.json, RANSAC 1.29 -> 0.70 s and region growing 1.74 -> 1.15 s
# of CPU; in the sensor's ray cast one (307200, 3) @ (3, 3) product cost 71-84 ms threaded and
# 3-6 ms single. Set before numpy is first imported (it reads the variable once); it also
# reaches sweep and Dask workers started from here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import importlib  # noqa: E402
import pkgutil  # noqa: E402

import eval.commands  # noqa: E402
from kinect_model.errors import FloorbenchError  # noqa: E402

__all__ = ["main", "build_parser"]

#: Sub-commands in the order ``--help`` lists them; any other module of ``eval.commands`` (but
#: ``common`` and ``*_options``, which hold shared options) is added after them, so a new command
#: is a new file there with ``add_parser(sub)`` and ``run(args)``.
COMMAND_ORDER = ["run", "scenes", "capture", "import_depth", "map", "score", "sweep", "regress",
                 "bench"]

EXIT_USAGE = 2
EXIT_BUG = 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="floorbench",
        description="Map the navigable floor of simulated rooms from Kinect depth frames, as the "
                    "2016 thesis 'Robot navigation and mapping using depth sensor' does, and score "
                    "the map against exact ground truth.",
        epilog="Start with 'floorbench run' (experiment 2 of the thesis, end to end).")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error instead of one line")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the noise and of RANSAC; same seed, same result (default 0)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    for name in _command_modules():
        importlib.import_module(f"eval.commands.{name}").add_parser(sub)
    for command in sub.choices.values():  # --debug and --seed also after the command's name
        shared = command.add_argument_group("shared options")
        shared.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                            help="show the full traceback of an error instead of one line")
        shared.add_argument("--seed", type=int, default=argparse.SUPPRESS,
                            help="seed of the noise and of RANSAC (default 0)")
    return parser


def _command_modules() -> list[str]:
    found = [m.name for m in pkgutil.iter_modules(eval.commands.__path__)
             if not m.name.startswith("_") and not m.name.endswith("_options")
             and m.name != "common"]
    ordered = [name for name in COMMAND_ORDER if name in found]
    return ordered + sorted(set(found) - set(ordered))


def _error_line(message: str) -> None:
    """One unwrapped line on stderr (rich would wrap it at the terminal's width)."""
    print(" ".join(message.split()), file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except (FloorbenchError, ValueError, OSError) as exc:
        if args.debug:
            raise
        _error_line(f"floorbench {args.command}: error: {exc}")
        return EXIT_USAGE
    except KeyboardInterrupt:
        _error_line("interrupted; finished outputs are kept, nothing half-written")
        return 130
    except Exception as exc:  # a bug, not the user's mistake
        if args.debug:
            raise
        _error_line(f"floorbench {args.command}: internal error: {type(exc).__name__}: {exc} "
                    "(re-run with --debug for the traceback)")
        return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())

"""Mutation check of issue 17: does a broken pipeline stage fail the tests *and* the smoke suite?

The source tree is copied once to a temporary folder and the smoke baseline is rewritten there
from the unmutated code (``regress --suite smoke --update`` in the copy), so that every mutant is
judged against the baseline of exactly the code it mutates (not the committed smoke.json, which
other changes of the tree may have moved). Then each mutation below is applied, one at a time,
to a fresh copy of that tree; the tests that pin its stage and ``floorbench regress --suite
smoke`` run in it (``PYTHONPATH`` pointing at it, so the copy's code is what runs). The table
printed at the end has, per mutation, the tests that failed and regress's verdict with the
stages it named; a mutant counts as caught when at least one test fails and regress exits 1
naming a stage.

Run from the repository root (not collected by pytest; about 15 minutes on 2 cores)::

    nice -n 10 python tests/mutants/run_mutants.py [--workers 2] [--only NAME ...]

A mutation that cannot change any output the suite could reasonably hold is an *equivalent
mutant*: it is listed in :data:`EQUIVALENT` with the reason, not counted as caught or missed.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Mutation:
    """One code change: ``old`` (exactly once in ``path``) replaced by ``new``."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS = (
    Mutation("normal threshold 0.3 -> 0.15", "mapping/params.py",
             "normal_threshold: float = 0.3", "normal_threshold: float = 0.15",
             ("tests/test_mapping_region_growing.py", "tests/test_mapping_params.py")),
    Mutation("RANSAC threshold x2", "mapping/ransac.py",
             "    threshold = params.distance_threshold_m\n",
             "    threshold = 2 * params.distance_threshold_m\n",
             ("tests/test_mapping_ransac.py", "tests/test_mapping_pipeline.py")),
    Mutation("common-point removal off", "mapping/pipeline.py",
             "    if not params.common_points.enabled:\n", "    if True:\n",
             ("tests/test_mapping_pipeline.py", "tests/test_mapping_merge.py")),
    Mutation("running mean frozen at the seed normal", "mapping/region_growing.py",
             "normal_sum += normals[other] if cos >= 0 else -normals[other]",
             "normal_sum += 0.0",
             ("tests/test_mapping_region_growing.py",)),
    Mutation("plane rotation replaced by the odometry heading", "mapping/pipeline.py",
             'rotation, rotation_from = previous.rotation_deg + estimated, "planes"',
             'rotation, rotation_from = frame.rotation_deg, "planes"',
             ("tests/test_mapping_pipeline.py", "tests/test_mapping_merge.py")),
    Mutation("decimation to half the faces", "mapping/pipeline.py",
             "decimate(vertices, faces, params.decimation.target_faces)",
             "decimate(vertices, faces, params.decimation.target_faces // 2)",
             ("tests/test_mapping_pipeline.py",)),
    Mutation("max rotation error over signed values", "eval/sweep.py",
             "magnitudes = [abs(r) for r in rotations]", "magnitudes = list(rotations)",
             ("tests/test_sweep.py::test_rotation_error_summaries_are_over_absolute_errors",)),
    Mutation("raster fill rule: points instead of triangles", "mapping/pipeline.py",
             '    if params.raster.fill == "points":\n        xy = xy.reshape(-1, 2)',
             '    if True:\n        xy = xy.reshape(-1, 2)',
             ("tests/test_mapping_contour.py", "tests/test_mapping_pipeline.py")),
    Mutation("floor = the largest plane", "mapping/floor.py",
             "    return max(near_best, key=lambda plane: plane.offset)",
             "    return max(planes, key=lambda plane: len(plane.inliers))",
             ("tests/test_mapping_floor.py", "tests/test_mapping_pipeline.py")),
)

#: Mutations of the issue's list that no input of the suite can tell apart, with the reason.
EQUIVALENT: dict[str, str] = {}

_IGNORE = shutil.ignore_patterns(".git", "__pycache__", "*.pyc", ".pytest_cache",
                                 "floorbench-out", "*.egg-info")


def _copy_tree(into: Path, source: Path = ROOT) -> Path:
    tree = into / "tree"
    shutil.copytree(source, tree, ignore=_IGNORE)
    return tree


def _apply(tree: Path, mutation: Mutation) -> None:
    path = tree / mutation.path
    text = path.read_text(encoding="utf-8")
    if text.count(mutation.old) != 1:
        raise SystemExit(f"{mutation.path}: the text to mutate for {mutation.name!r} occurs "
                         f"{text.count(mutation.old)} times (the code moved; update the script)")
    path.write_text(text.replace(mutation.old, mutation.new), encoding="utf-8")


def _env(tree: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _failing_tests(tree: Path, tests: tuple[str, ...]) -> list[str]:
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-rf", *tests], cwd=tree, env=_env(tree), capture_output=True,
                         text=True)
    failed = re.findall(r"^FAILED (\S+)", out.stdout, flags=re.M)
    errors = re.findall(r"^ERROR (\S+)", out.stdout, flags=re.M)
    return [f.split("::", 1)[-1] for f in failed + errors]


def _regress(tree: Path, workers: int, *extra: str) -> tuple[int, str]:
    out = subprocess.run([sys.executable, "-m", "eval.cli", "regress", "--suite", "smoke",
                          "--workers", str(workers), "--quiet", *extra], cwd=tree,
                         env=_env(tree), capture_output=True, text=True)
    lines = [line for line in (out.stderr + out.stdout).splitlines()
             if line.startswith("regress smoke:")]
    return out.returncode, lines[-1] if lines else (out.stderr.strip().splitlines() or ["?"])[-1]


def _check_copy_is_used(tree: Path) -> None:
    out = subprocess.run([sys.executable, "-c", "import mapping; print(mapping.__file__)"],
                         cwd=tree, env=_env(tree), capture_output=True, text=True, check=True)
    if not out.stdout.strip().startswith(str(tree)):
        raise SystemExit(f"the copy's code is not what runs: mapping from {out.stdout.strip()}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", nargs="*", help="run only the mutations whose name contains")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS
              if not args.only or any(o.lower() in m.name.lower() for o in args.only)]
    rows = []
    pristine_folder = tempfile.TemporaryDirectory(prefix="floorbench-mutants-")
    pristine = _copy_tree(Path(pristine_folder.name))
    _check_copy_is_used(pristine)
    started = time.perf_counter()
    code, verdict = _regress(pristine, args.workers, "--update")
    if code != 0:
        raise SystemExit(f"the unmutated copy's baseline could not be written: {verdict}")
    code, verdict = _regress(pristine, args.workers)
    print(f"[{time.perf_counter() - started:5.0f} s] unmutated: exit {code}: {verdict}",
          flush=True)
    if code != 0:
        raise SystemExit("the unmutated copy fails its own baseline (not deterministic?)")
    for mutation in chosen:
        if mutation.name in EQUIVALENT:
            rows.append((mutation.name, "-", f"equivalent: {EQUIVALENT[mutation.name]}", "-"))
            continue
        started = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="floorbench-mutant-") as folder:
            tree = _copy_tree(Path(folder), pristine)
            _apply(tree, mutation)
            _check_copy_is_used(tree)
            failing = _failing_tests(tree, mutation.tests)
            code, verdict = _regress(tree, args.workers)
        caught = "caught" if failing and code == 1 and "stages changed" in verdict else \
            "tests only" if failing else "regress only" if code == 1 else "MISSED"
        rows.append((mutation.name, ", ".join(failing) or "none",
                     f"exit {code}: {verdict}", caught))
        print(f"[{time.perf_counter() - started:5.0f} s] {mutation.name}: {caught}", flush=True)
    pristine_folder.cleanup()
    print()
    print("| mutation | failing tests | regress --suite smoke | verdict |")
    print("|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    for name, reason in EQUIVALENT.items():
        if all(name != m.name for m in chosen):
            print(f"| {name} | - | equivalent: {reason} | - |")
    return 0 if all(r[3] in ("caught", "-") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

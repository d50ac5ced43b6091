"""Regression checks: re-run committed parameter sets and compare their metrics to a baseline.

A *suite* is two files in ``eval/baselines/``:

- ``<suite>.toml``: its definition, in the sweep format (:mod:`eval.sweep`), plus a
  ``[tolerances]`` table: ``metric = {direction = "lower" | "higher", tolerance = X,
  relative = R}``, where ``direction`` says which way is better and ``tolerance`` how far the
  metric may move the other way (in the metric's unit) before it counts as worse; with
  ``relative``, a baseline near zero gets ``R * |baseline|`` instead when that is smaller (a
  false-floor area of 0.0002 m^2 may not grow 40-fold under an absolute 0.01 m^2);
- ``<suite>.json``: the baseline, written by ``floorbench regress --suite NAME --update``: the
  tolerances, and per case the parameters as the definition gives them, their canonical form,
  the cell hash, the metrics measured and the per-stage fingerprints of its map
  (:mod:`mapping.fingerprints`).

:func:`compare` sets fresh records against a baseline and returns one :class:`Verdict` per
(case, metric), one ``changed`` verdict per pipeline stage whose fingerprint moved beyond its
tolerance (``metric`` is ``"stage <name>"``, so a broken stage is named even when no score
moved), and a ``worse`` ``"stage score"`` verdict when a case's summary rotation errors are not
those of its own per-pair errors (a maximum over signed errors). The gate on the map's quality
is the stable primary score ``boundary_error_cm``, never the single-placement
``contour_error_cm`` (which moves by a pixel with the grid's placement).

A case keeps the parameters of its definition, not their canonical form, so that a parameter
added to the code later takes its default instead of invalidating the baseline (the canonical
form is kept for the record and reported when it changed).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from eval.sweep import (SweepError, Sweep, canonical_cell, cell_hash, flatten_params,
                        load_sweep, source_revision)

__all__ = ["BASELINE_DIR", "BASELINE_SCHEMA", "DEFAULT_TOLERANCES", "Tolerance", "Verdict",
           "list_suites", "suite_paths", "load_baseline", "baseline_cells", "make_baseline",
           "compare", "case_name", "stage_verdicts"]

#: Where the committed suites live.
BASELINE_DIR = Path(__file__).parent / "baselines"
BASELINE_SCHEMA = 1

#: Used for the metrics a suite's definition gives no tolerance for.
DEFAULT_TOLERANCES: dict[str, dict[str, Any]] = {
    "boundary_error_cm": {"direction": "lower", "tolerance": 0.1, "relative": 0.25},
    "contour_error_exact_cm": {"direction": "lower", "tolerance": 0.1},
    "gt_to_map_error_cm": {"direction": "lower", "tolerance": 0.1},
    "hausdorff95_cm": {"direction": "lower", "tolerance": 0.5},
    "iou": {"direction": "higher", "tolerance": 0.005},
    "precision": {"direction": "higher", "tolerance": 0.005},
    "recall": {"direction": "higher", "tolerance": 0.005},
    "coverage": {"direction": "higher", "tolerance": 0.005},
    "false_floor_m2": {"direction": "lower", "tolerance": 0.01, "relative": 0.25},
    "rotation_error_max_deg": {"direction": "lower", "tolerance": 0.1, "relative": 0.25},
    "n_frames_used": {"direction": "higher", "tolerance": 0},
}


@dataclass(frozen=True)
class Tolerance:
    """How far a metric may get worse.

    Parameters
    ----------
    direction : {"lower", "higher"}
        Which way is better.
    tolerance : float, >= 0, the metric's unit
        A move in the worse direction by more than this is a regression.
    relative : float >= 0, optional
        Near zero, a share of the baseline instead: the allowed move is
        ``min(tolerance, relative * |baseline|)`` (relative where ``relative * |baseline|`` is
        below ``tolerance``, absolute elsewhere).
    """

    direction: str
    tolerance: float
    relative: float | None = None

    def __post_init__(self) -> None:
        if self.direction not in ("lower", "higher"):
            raise ValueError(f"direction must be 'lower' or 'higher', got {self.direction!r}")
        for name in ("tolerance", "relative"):
            value = getattr(self, name)
            if name == "relative" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")

    def worsening(self, baseline: float, now: float) -> float:
        """How much worse ``now`` is than ``baseline`` (negative: better)."""
        return now - baseline if self.direction == "lower" else baseline - now

    def allowed(self, baseline: float) -> float:
        """How far the metric may move from ``baseline`` (the metric's unit)."""
        if self.relative is None:
            return float(self.tolerance)
        return min(float(self.tolerance), self.relative * abs(baseline))

    def to_dict(self) -> dict:
        out = {"direction": self.direction, "tolerance": self.tolerance}
        if self.relative is not None:
            out["relative"] = self.relative
        return out


@dataclass(frozen=True)
class Verdict:
    """One metric (or stage) of one case: ``status`` is ``ok``, ``better``, ``worse``,
    ``changed`` (a stage's fingerprint moved; ``metric`` is ``"stage <name>"``) or ``failed``."""

    case: str
    metric: str
    baseline: float | None
    now: float | None
    tolerance: Tolerance | None
    status: str
    note: str = ""

    @property
    def change(self) -> float | None:
        if self.baseline is None or self.now is None:
            return None
        return self.now - self.baseline


def list_suites(folder: Path = BASELINE_DIR) -> list[str]:
    """Names of the suites that have a definition or a baseline in ``folder``."""
    return sorted({p.stem for p in folder.glob("*.toml")} | {p.stem for p in folder.glob("*.json")})


def suite_paths(suite: str, folder: Path = BASELINE_DIR) -> tuple[Path, Path]:
    """``(definition .toml, baseline .json)`` of a suite.

    Raises
    ------
    SweepError
        For a suite with neither file; the message lists the known suites.
    """
    definition, baseline = folder / f"{suite}.toml", folder / f"{suite}.json"
    if not definition.exists() and not baseline.exists():
        raise SweepError(f"unknown suite {suite!r}; known suites: "
                         f"{', '.join(list_suites(folder)) or 'none'} (in {folder})")
    return definition, baseline


def _tolerances(raw: dict, where: str) -> dict[str, Tolerance]:
    if not isinstance(raw, dict):
        raise SweepError(f"{where}: tolerances must be a table, got {raw!r}")
    out = {}
    for metric, spec in raw.items():
        if not isinstance(spec, dict):
            raise SweepError(f"{where}: tolerances.{metric} must be a table "
                             "{direction = ..., tolerance = ...}")
        try:
            out[metric] = Tolerance(**spec)
        except (TypeError, ValueError) as exc:
            raise SweepError(f"{where}: tolerances.{metric}: {exc}") from None
    return out


def case_name(inputs: dict, all_inputs: list[dict], label: str | None = None) -> str:
    """A short name of a case: its label, or the parameters given for it that differ.

    Parameters
    ----------
    inputs : dict
        The case's parameters as its definition gives them.
    all_inputs : list of dict
        Those of every case of the suite (what they share is left out of the name).
    label : str, optional
    """
    if label:
        return label
    flat = flatten_params(inputs)
    others = [flatten_params(i) for i in all_inputs]
    parts = []
    for key, value in flat.items():
        if key == "scene" or any(o.get(key) != value for o in others):
            short = key.split(".")[-1] if key != "noise.name" else "noise"
            parts.append(f"{value}" if key == "scene" else f"{short}={value}")
    return " ".join(parts)


def load_baseline(path: str | os.PathLike) -> dict:
    """Read a baseline JSON and check its layout.

    Raises
    ------
    SweepError
        For a missing file (the message says how to create it) or a malformed one.
    """
    import json

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: no baseline yet; write one with 'floorbench regress --suite "
                         f"{path.stem} --update'") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SweepError(f"{path}: cannot read the baseline: {exc}") from None
    if not isinstance(data, dict) or data.get("schema_version") != BASELINE_SCHEMA:
        raise SweepError(f"{path}: not a baseline of schema version {BASELINE_SCHEMA}")
    for key in ("cases", "tolerances"):
        if key not in data:
            raise SweepError(f"{path}: field {key!r} missing")
    data["tolerances"] = _tolerances(data["tolerances"], str(path))
    for k, case in enumerate(data["cases"]):
        for key in ("name", "params", "metrics"):
            if key not in case:
                raise SweepError(f"{path}: cases[{k}].{key} missing")
    return data


def baseline_cells(baseline: dict, where: str = "baseline") -> list[dict]:
    """The canonical cells of a baseline's cases, with today's defaults filled in.

    Raises
    ------
    SweepError
        When a case's parameters are no longer valid (a parameter was renamed or removed).
    """
    from kinect_model.errors import FloorbenchError

    cells = []
    for k, case in enumerate(baseline["cases"]):
        try:
            cells.append(canonical_cell(case["params"]))
        except (ValueError, TypeError, FloorbenchError) as exc:
            raise SweepError(f"{where}: cases[{k}] ({case['name']}): {exc}; update the suite's "
                             "definition and re-run with --update") from None
    return cells


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def compare(baseline: dict, records: list[dict | None]) -> list[Verdict]:
    """Judge fresh records against a baseline, case by case, metric by metric.

    Parameters
    ----------
    baseline : dict
        From :func:`load_baseline`.
    records : list of dict or None
        A results record per case, aligned with ``baseline["cases"]`` (``None``: not run).

    Returns
    -------
    list of Verdict
        ``worse``: the metric moved the bad way by more than its tolerance, or is missing now;
        ``better``: it moved the good way by more than its tolerance (time to ``--update``);
        ``changed``: a stage's fingerprint moved beyond its tolerance (one verdict per stage
        and case, ``metric = "stage <name>"``, the first differences in ``note``);
        ``failed``: the case raised, or was lost. The metrics first, then the stages in
        pipeline order.
    """
    verdicts = []
    tolerances: dict[str, Tolerance] = baseline["tolerances"]
    for case, record in zip(baseline["cases"], records):
        if record is None or record.get("status") != "ok":
            error = (record or {}).get("error") or {}
            note = f"{error.get('type')}: {error.get('message')}" if record else "not run"
            verdicts.append(Verdict(case["name"], "-", None, None, None, "failed", note))
            continue
        for metric, tolerance in tolerances.items():
            before = _number(case["metrics"].get(metric))
            now = _number(record["metrics"].get(metric))
            if before is None:
                status, note = "ok", "no baseline value"
            elif now is None:
                status, note = "worse", "missing now"
            else:
                worse_by = tolerance.worsening(before, now)
                allowed = tolerance.allowed(before)
                status = "worse" if worse_by > allowed + 1e-12 else \
                    "better" if -worse_by > allowed + 1e-12 else "ok"
                note = "" if allowed == tolerance.tolerance else f"allowed {allowed:.3g}"
            verdicts.append(Verdict(case["name"], metric, before, now, tolerance, status, note))
        verdicts += _score_consistency(case["name"], record["metrics"])
        verdicts += stage_verdicts(case["name"], case.get("fingerprints"),
                                   record["metrics"].get("fingerprints"))
    return verdicts


def _score_consistency(name: str, metrics: dict) -> list[Verdict]:
    """A ``worse`` ``"stage score"`` verdict when the summary rotation errors are not the
    maximum and mean of the case's absolute per-pair errors."""
    errors = metrics.get("rotation_error_deg")
    if not isinstance(errors, list) or not errors:
        return []
    magnitudes = [abs(float(e)) for e in errors]
    wrong = []
    for key, expected in (("rotation_error_max_deg", max(magnitudes)),
                          ("rotation_error_mean_deg", sum(magnitudes) / len(magnitudes))):
        got = _number(metrics.get(key))
        if got is not None and abs(got - expected) > 1e-9 * max(1.0, expected):
            wrong.append(f"{key} {got:.4g} is not that of the absolute per-pair errors "
                         f"({expected:.4g})")
    if not wrong:
        return []
    return [Verdict(name, "stage score", None, None, None, "worse", "; ".join(wrong))]


def stage_verdicts(name: str, before: dict | None, now: dict | None) -> list[Verdict]:
    """One ``changed`` verdict per stage whose fingerprint moved (see
    :func:`mapping.fingerprints.compare_fingerprints`); none when the baseline has no
    fingerprints (an old baseline) and ``worse`` when the fresh record has none."""
    from mapping.fingerprints import compare_fingerprints

    if before is None:
        return []
    if now is None:
        return [Verdict(name, "stage -", None, None, None, "worse", "no fingerprints now")]
    by_stage: dict[str, list] = {}
    for change in compare_fingerprints(before, now):
        by_stage.setdefault(change.stage, []).append(change)
    out = []
    for stage, changes in by_stage.items():
        shown = "; ".join(c.describe() for c in changes[:3])
        more = f"; and {len(changes) - 3} more" if len(changes) > 3 else ""
        out.append(Verdict(name, f"stage {stage}", None, None, None, "changed", shown + more))
    return out


def make_baseline(sweep: Sweep, records: list[dict], *, suite: str, definition: str,
                  tolerances: dict[str, Tolerance]) -> dict:
    """The baseline JSON of a suite from the records of its cells (aligned with ``sweep``).

    Raises
    ------
    SweepError
        When a cell failed: a baseline must not record a failure as the expected result.
    """
    failed = [r for r in records if r.get("status") != "ok"]
    if failed:
        error = failed[0].get("error") or {}
        raise SweepError(f"suite {suite!r}: {len(failed)} cells failed, baseline not written "
                         f"(first: {error.get('type')}: {error.get('message')})")
    cases = []
    labels = sweep.labels or (None,) * len(sweep.cells)
    for inputs, label, cell, record in zip(sweep.inputs, labels, sweep.cells, records):
        cases.append({"name": case_name(inputs, list(sweep.inputs), label), "params": inputs,
                      "hash": cell_hash(cell),
                      "canonical": cell,
                      "metrics": {k: v for k, v in record["metrics"].items()
                                  if not isinstance(v, (list, dict))},
                      "fingerprints": record["metrics"].get("fingerprints")})
    names = [c["name"] for c in cases]
    for k, case in enumerate(cases):  # names must tell the cases apart
        if names.count(case["name"]) > 1:
            case["name"] = f"{case['name']} #{k}"
    return {
        "schema_version": BASELINE_SCHEMA,
        "suite": suite,
        "description": sweep.description,
        "definition": definition,
        "generated": {
            "at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "source": source_revision(),
            "versions": records[0].get("versions", {}) if records else {},
            "command": f"floorbench regress --suite {suite} --update",
        },
        "tolerances": {k: t.to_dict() for k, t in tolerances.items()},
        "cases": cases,
    }


def suite_sweep(definition: Path) -> tuple[Sweep, dict[str, Tolerance]]:
    """A suite's definition: its sweep and its tolerances (defaults for metrics it omits)."""
    sweep = load_sweep(definition)
    tolerances = {k: Tolerance(**v) for k, v in DEFAULT_TOLERANCES.items()}
    tolerances.update(_tolerances(sweep.raw.get("tolerances", {}), str(definition)))
    return sweep, tolerances

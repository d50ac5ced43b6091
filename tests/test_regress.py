"""Regression checks: verdicts by direction and tolerance, the smoke suite, a degradation."""

import copy
import json

import pytest

from eval.cli import main
from eval.regress import (BASELINE_DIR, SweepError, Tolerance, compare, list_suites,
                          load_baseline, suite_paths)


def baseline_of(metrics: dict, tolerances: dict) -> dict:
    return {"tolerances": {k: Tolerance(**v) for k, v in tolerances.items()},
            "cases": [{"name": "case", "params": {}, "metrics": metrics}]}


TOL = {"contour_error_cm": {"direction": "lower", "tolerance": 0.1},
       "iou": {"direction": "higher", "tolerance": 0.005}}


@pytest.mark.parametrize("now, expected", [
    ({"contour_error_cm": 1.05, "iou": 0.897}, {"contour_error_cm": "ok", "iou": "ok"}),
    ({"contour_error_cm": 1.2, "iou": 0.9}, {"contour_error_cm": "worse", "iou": "ok"}),
    ({"contour_error_cm": 1.0, "iou": 0.89}, {"contour_error_cm": "ok", "iou": "worse"}),
    ({"contour_error_cm": 0.8, "iou": 0.95}, {"contour_error_cm": "better", "iou": "better"}),
    ({"contour_error_cm": None, "iou": 0.9}, {"contour_error_cm": "worse", "iou": "ok"}),
])
def test_direction_and_tolerance_decide(now, expected):
    baseline = baseline_of({"contour_error_cm": 1.0, "iou": 0.9}, TOL)
    verdicts = compare(baseline, [{"status": "ok", "metrics": now}])
    assert {v.metric: v.status for v in verdicts} == expected


def test_a_failed_case_is_a_regression():
    baseline = baseline_of({"contour_error_cm": 1.0}, TOL)
    verdicts = compare(baseline, [{"status": "failed", "metrics": {},
                                   "error": {"type": "NoFloorFound", "message": "no floor"}}])
    assert [(v.status, v.note) for v in verdicts] == [("failed", "NoFloorFound: no floor")]


@pytest.mark.parametrize("spec, message", [
    ({"direction": "up", "tolerance": 0.1}, "direction must be 'lower' or 'higher'"),
    ({"direction": "lower", "tolerance": -1}, "tolerance must be a finite number >= 0"),
])
def test_bad_tolerances(spec, message):
    with pytest.raises(ValueError, match=message):
        Tolerance(**spec)


def test_suites_and_missing_baselines(tmp_path):
    assert {"smoke", "full"} <= set(list_suites())
    with pytest.raises(SweepError, match="unknown suite 'nope'; known suites: .*smoke"):
        suite_paths("nope")
    with pytest.raises(SweepError, match="no baseline yet.*--suite missing --update"):
        load_baseline(tmp_path / "missing.json")


def test_committed_smoke_baseline_is_complete():
    baseline = load_baseline(BASELINE_DIR / "smoke.json")
    assert len(baseline["cases"]) == 4
    assert baseline["tolerances"]["contour_error_cm"] == Tolerance("lower", 0.1)
    assert baseline["tolerances"]["iou"] == Tolerance("higher", 0.005)
    for case in baseline["cases"]:
        assert case["params"]["sensor"]["resolution"] == "320x240"
        assert case["metrics"]["contour_error_cm"] > 0 and case["metrics"]["iou"] > 0.8


def exp1_case(pixel_size_m: float | None = None) -> dict:
    """The smoke baseline's 'exp1' case (the corner at 320x240), optionally re-pixelled."""
    baseline = json.loads((BASELINE_DIR / "smoke.json").read_text())
    subset = copy.deepcopy(baseline)
    subset["cases"] = [c for c in subset["cases"] if c["name"] == "exp1"]
    assert len(subset["cases"]) == 1
    params = subset["cases"][0]["params"]
    assert params["pipeline"]["raster"]["pixel_size_m"] == 0.025
    if pixel_size_m is not None:
        params["pipeline"]["raster"]["pixel_size_m"] = pixel_size_m
    return subset


@pytest.mark.slow
def test_regress_passes_on_unchanged_code_and_fails_on_coarser_pixels(tmp_path, capsys):
    """The whole smoke suite is .ci/run's `floorbench regress --suite smoke`; here its exp1
    case as it is (exit 0) and with 4x coarser raster pixels (exit 1 naming the metric)."""
    same, coarse = tmp_path / "same.json", tmp_path / "coarse.json"
    same.write_text(json.dumps(exp1_case()))
    coarse.write_text(json.dumps(exp1_case(pixel_size_m=0.1)))

    assert main(["regress", "--baseline", str(same), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "no regressions in 1 cases" in out
    assert "exp1" in out and "11/11" in out  # the table of cases

    assert main(["regress", "--baseline", str(coarse), "--workers", "1", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "got worse: " in captured.err and "contour_error_cm" in captured.err
    assert "metrics not ok" in captured.out  # the table of what got worse


def test_update_writes_a_baseline_that_then_passes(tmp_path, capsys):
    definition = tmp_path / "mini.toml"
    definition.write_text("""
name = "mini"
[base]
scene = "corner"
sensor = {resolution = "80x60", min_range_m = 0.35, max_range_m = 8.0}
pipeline = {decimation = {target_faces = 300}}
[[list]]
label = "tiny-corner"
[tolerances]
iou = {direction = "higher", tolerance = 0.001}
""")
    baseline = tmp_path / "mini.json"
    assert main(["regress", "--baseline", str(baseline), "--update", "--workers", "1",
                 "--quiet"]) == 0
    written = load_baseline(baseline)
    assert [c["name"] for c in written["cases"]] == ["tiny-corner"]
    assert written["tolerances"]["iou"] == Tolerance("higher", 0.001)
    assert written["tolerances"]["contour_error_cm"] == Tolerance("lower", 0.1)  # a default
    assert written["cases"][0]["params"] == {
        "seed": 0, "scene": "corner",
        "sensor": {"resolution": "80x60", "min_range_m": 0.35, "max_range_m": 8.0},
        "pipeline": {"decimation": {"target_faces": 300}}}
    capsys.readouterr()
    assert main(["regress", "--baseline", str(baseline), "--workers", "1", "--quiet"]) == 0
    assert "no regressions in 1 cases" in capsys.readouterr().out

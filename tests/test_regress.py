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
    """The smoke suite runs every stage: plane rotation on both thesis experiments, the Kinect
    noise model, the classroom (desks and a turn) in both modes; each case with fingerprints."""
    baseline = load_baseline(BASELINE_DIR / "smoke.json")
    names = [c["name"] for c in baseline["cases"]]
    assert names == ["exp2", "exp2-kinect", "exp1", "exp2-kinect-fast",
                     "exp1-kinect-thesis-rules"]
    thesis = baseline["cases"][-1]["canonical"]["pipeline"]
    assert (thesis["raster"]["fill"], thesis["contour"]["pixel_to_world"]) == ("points", "thesis")
    assert "contour_error_cm" not in baseline["tolerances"]      # single-placement: no gate
    assert baseline["tolerances"]["boundary_error_cm"] == Tolerance("lower", 0.1, 0.25)
    assert baseline["tolerances"]["false_floor_m2"] == Tolerance("lower", 0.01, 0.25)
    assert baseline["tolerances"]["iou"] == Tolerance("higher", 0.005)
    stages = set()
    for case in baseline["cases"]:
        canonical = case["canonical"]
        assert canonical["sensor"]["width"] == 320 and canonical["sensor"]["height"] == 240
        fast = canonical["pipeline"]["mode"] == "fast"
        assert canonical["pipeline"]["rotation_source"] == ("odometry" if fast else "planes")
        assert 0.8 < case["metrics"]["iou"] <= 1.0            # the thesis rules: 0.85
        assert 0.0 < case["metrics"]["boundary_error_cm"] < 10.0
        frames = case["fingerprints"]["frames"]
        assert len(frames) == (3 if canonical["scene"].startswith("corner") else 7)
        sources = [f["rotation"]["source"] for f in frames[1:]]
        if not fast:
            assert sources.count("planes") >= 1, case["name"]
        for frame in frames:
            stages |= set(frame)
        stages |= {k for k in case["fingerprints"] if k != "frames"}
    assert {c["canonical"]["noise"]["name"] for c in baseline["cases"]} >= {"none", "kinect"}
    assert stages == {"decimate", "ransac", "floor", "region_growing", "rotation",
                      "common_points", "raster", "contour"}


@pytest.mark.parametrize("now, expected", [
    (0.00030, "ok"),        # +25 % of a near-zero baseline: allowed
    (0.0096, "worse"),      # 40x: an absolute 0.01 m^2 would have let it pass
])
def test_a_near_zero_baseline_gets_a_relative_tolerance(now, expected):
    tolerances = {"false_floor_m2": {"direction": "lower", "tolerance": 0.01, "relative": 0.25}}
    baseline = baseline_of({"false_floor_m2": 0.00024}, tolerances)
    [verdict] = compare(baseline, [{"status": "ok", "metrics": {"false_floor_m2": now}}])
    assert verdict.status == expected


def test_a_large_baseline_keeps_the_absolute_tolerance():
    tolerances = {"boundary_error_cm": {"direction": "lower", "tolerance": 0.1, "relative": 0.25}}
    baseline = baseline_of({"boundary_error_cm": 2.0}, tolerances)
    verdicts = [compare(baseline, [{"status": "ok", "metrics": {"boundary_error_cm": now}}])[0]
                for now in (2.09, 2.11)]
    assert [v.status for v in verdicts] == ["ok", "worse"]
    assert Tolerance("lower", 0.1, 0.25).allowed(2.0) == 0.1
    assert Tolerance("lower", 0.1, 0.25).allowed(0.2) == pytest.approx(0.05)


def test_max_over_signed_rotation_errors_is_caught_as_the_score_stage():
    baseline = baseline_of({}, {})
    record = {"status": "ok", "metrics": {"rotation_error_deg": [-5.0, 0.1],
                                          "rotation_error_max_deg": 0.1,
                                          "rotation_error_mean_deg": -2.45}}
    [verdict] = compare(baseline, [record])
    assert (verdict.metric, verdict.status) == ("stage score", "worse")
    assert "rotation_error_max_deg 0.1" in verdict.note and "(5)" in verdict.note
    record["metrics"].update(rotation_error_max_deg=5.0, rotation_error_mean_deg=2.55)
    assert compare(baseline, [record]) == []


def _fingerprints(floor_faces=2400, normal=(0.0, 0.9659, 0.2588), rotation=28.0):
    frame = {"decimate": {"faces": 6000},
             "ransac": {"planes": 2, "normals": [list(normal), [1.0, 0.0, 0.0]],
                        "sizes": [2000, 900]},
             "floor": {"plane": 0, "normal": list(normal), "height_m": 0.64},
             "region_growing": {"faces": floor_faces},
             "rotation": {"used_deg": rotation, "source": "planes", "estimated_deg": 0.1},
             "common_points": {"removed": 1500}}
    return {"frames": [frame], "raster": {"cells": 5000, "shape": [100, 100]},
            "contour": {"pieces": 2, "area_m2": 12.5, "hole_areas_m2": [0.72]}}


@pytest.mark.parametrize("change, stages", [
    ({}, []),
    ({"floor_faces": 2403}, []),                                # within 0.2 %
    ({"floor_faces": 2300}, ["stage region_growing"]),
    ({"rotation": 28.02}, ["stage rotation"]),
    ({"normal": (0.0, 0.9563, 0.2924)}, ["stage ransac", "stage floor"]),   # 2 deg
])
def test_a_changed_stage_is_named(change, stages):
    baseline = baseline_of({}, {})
    baseline["cases"][0]["fingerprints"] = _fingerprints()
    verdicts = compare(baseline, [{"status": "ok",
                                   "metrics": {"fingerprints": _fingerprints(**change)}}])
    assert [v.metric for v in verdicts] == stages
    assert all(v.status == "changed" for v in verdicts)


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
    assert "exp1" in out  # the table of cases

    assert main(["regress", "--baseline", str(coarse), "--workers", "1", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "got worse: " in captured.err and "boundary_error_cm" in captured.err
    assert "stages changed: " in captured.err and "raster" in captured.err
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
    assert written["tolerances"]["boundary_error_cm"] == Tolerance("lower", 0.1, 0.25)  # default
    assert "contour_error_cm" not in written["tolerances"]
    assert written["cases"][0]["params"] == {
        "seed": 0, "scene": "corner",
        "sensor": {"resolution": "80x60", "min_range_m": 0.35, "max_range_m": 8.0},
        "pipeline": {"decimation": {"target_faces": 300}}}
    capsys.readouterr()
    assert main(["regress", "--baseline", str(baseline), "--workers", "1", "--quiet"]) == 0
    assert "no regressions in 1 cases" in capsys.readouterr().out
    # a baseline whose region growing grew 10 % more faces in frame 1: named as that stage
    data = json.loads(baseline.read_text())
    frame = data["cases"][0]["fingerprints"]["frames"][1]
    frame["region_growing"]["faces"] = round(1.1 * frame["region_growing"]["faces"])
    baseline.write_text(json.dumps(data))
    assert main(["regress", "--baseline", str(baseline), "--workers", "1", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "stages changed: region_growing" in err, err

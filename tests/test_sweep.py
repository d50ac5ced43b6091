"""Sweeps: the TOML format, cell identity, results.jsonl, failed cells, CSV and plots."""

import json

import pytest

from eval.cli import main
from eval.sweep import (ResultsLog, SweepError, canonical_cell, cell_hash, execute, load_sweep,
                        run_cell, sweep_from_dict)

#: A cell that runs in about half a second: the corner's 3 frames at 80x60.
TINY = {"scene": "corner", "sensor": {"resolution": "80x60", "min_range_m": 0.35,
                                      "max_range_m": 8.0},
        "pipeline": {"decimation": {"target_faces": 400}}}


def write_toml(path, text):
    path.write_text(text)
    return path


def test_grid_times_list_expands_in_order(tmp_path):
    sweep = load_sweep(write_toml(tmp_path / "s.toml", """
name = "demo"
[base]
scene = "corner"
sensor = {resolution = "80x60"}
[[list]]
label = "clean"
[[list]]
label = "noisy"
noise = {name = "gaussian", sigma_m = 0.003}
[grid]
"pipeline.raster.pixel_size_m" = [0.05, 0.1]
seed = "0..2"
"""))
    assert sweep.name == "demo"
    assert len(sweep.cells) == 2 * 2 * 3
    first = sweep.cells[0]
    assert first["scene"] == "corner-v1" and first["trajectory"] == "thesis-table2"
    assert (first["sensor"]["width"], first["sensor"]["height"]) == (80, 60)
    assert first["noise"] == {"name": "none"}
    assert sweep.cells[6]["noise"] == {"name": "gaussian", "sigma_m": 0.003}
    assert [c["seed"] for c in sweep.cells[:3]] == [0, 1, 2]
    assert [c["pipeline"]["seed"] for c in sweep.cells[:3]] == [0, 1, 2]  # seeds RANSAC too
    assert [c["pipeline"]["raster"]["pixel_size_m"] for c in sweep.cells[:6]] == [0.05] * 3 + \
        [0.1] * 3
    assert sweep.labels[0] == "clean" and sweep.labels[-1] == "noisy"
    assert sweep.varying() == ["seed", "noise.name", "pipeline.raster.pixel_size_m",
                               "noise.sigma_m"]
    assert len(set(sweep.hashes)) == 12


def test_nested_tables_and_dotted_keys_are_the_same_parameter():
    dotted = sweep_from_dict({"base": {"scene": "corner"},
                              "grid": {"pipeline.ransac.distance_threshold_m": [0.01, 0.02]}})
    nested = sweep_from_dict({"base": {"scene": "corner"},
                              "grid": {"pipeline": {"ransac": {"distance_threshold_m":
                                                               [0.01, 0.02]}}}})
    assert dotted.hashes == nested.hashes


def test_hash_is_of_the_parameters_not_their_spelling():
    assert cell_hash(canonical_cell({"scene": "corner"})) == \
        cell_hash(canonical_cell({"scene": "corner-v1", "noise": {"name": "none"},
                                  "sensor": {"resolution": "640x480"}}))
    assert cell_hash(canonical_cell({"scene": "corner", "seed": 1})) != \
        cell_hash(canonical_cell({"scene": "corner", "seed": 2}))


def test_setting_a_noise_model_drops_the_previous_models_parameters():
    sweep = sweep_from_dict({"base": {"scene": "corner",
                                      "noise": {"name": "gaussian", "sigma_m": 0.004}},
                             "grid": {"noise": [{"name": "none"},
                                                {"name": "gaussian", "sigma_m": 0.001}]}})
    assert [c["noise"] for c in sweep.cells] == [{"name": "none"},
                                                 {"name": "gaussian", "sigma_m": 0.001}]


def test_scene_ranges_and_every_builtin_scene():
    from scenes.builtin import get_scene, list_scenes

    every = sweep_from_dict({"grid": {"scene": "*"}})
    assert [c["scene"] for c in every.cells] == list_scenes()
    get_scene("procedural:0")  # the procedural scenes are built in
    sweep = sweep_from_dict({"grid": {"scene": ["procedural:0..2"]}})
    assert [c["scene"] for c in sweep.cells] == ["procedural-v1:0", "procedural-v1:1",
                                                 "procedural-v1:2"]
    with pytest.raises(SweepError, match="scene"):
        sweep_from_dict({"grid": {"scene": ["nowhere:0..2"]}})


@pytest.mark.parametrize("data, message", [
    ({"grdi": {}}, "unknown key 'grdi'"),
    ({"grid": {"pipeline.seed": [1]}}, "unknown parameter 'pipeline.seed'.*seeds RANSAC"),
    ({"grid": {"sensor.colour": [1]}}, "unknown parameter 'sensor.colour'"),
    ({"grid": {"seed": ["a..b"]}}, "grid.seed: expected an integer or 'A..B'"),
    ({"base": {"scene": "corner"}, "grid": {"pipeline.raster.pixel_size_m": [0.05, -1]}},
     r"cell 1 \(pipeline.raster.pixel_size_m=-1\): RasterParams.pixel_size_m"),
    ({"base": {"scene": "nowhere"}}, "unknown scene 'nowhere'"),
    ({"base": {"scene": "corner", "sensor": {"resolution": "big"}}}, "sensor.resolution"),
    ({"base": {"scene": "corner", "noise": {"name": "pink"}}}, "name must be one of"),
    ({"base": {"scene": "corner"}, "plots": [{"kind": "pie", "x": "seed", "metric": "iou"}]},
     "kind must be 'heatmap' or 'line'"),
    ({"base": {"scene": "corner"}, "plots": [{"kind": "line", "x": "faces", "metric": "iou"}]},
     "unknown parameter 'faces'"),
])
def test_bad_sweeps_name_what_is_wrong(data, message):
    with pytest.raises(SweepError, match=message):
        sweep_from_dict(data)


def test_bad_toml_names_the_file(tmp_path):
    path = write_toml(tmp_path / "broken.toml", "[grid\n")
    with pytest.raises(SweepError, match="broken.toml: cannot read the sweep file"):
        load_sweep(path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2


def test_results_log_cuts_a_torn_last_line_and_keeps_the_rest(tmp_path):
    log = ResultsLog(tmp_path / "results.jsonl")
    log.append({"hash": "a", "status": "ok"})
    log.append({"hash": "b", "status": "failed"})
    with open(log.path, "ab") as handle:
        handle.write(b'{"hash": "c", "sta')  # killed in the middle of a write
    assert set(log.load()) == {"a", "b"}
    log.append({"hash": "c", "status": "ok"})
    lines = log.path.read_text().splitlines()
    assert [json.loads(line)["hash"] for line in lines] == ["a", "b", "c"]


def test_results_log_refuses_a_foreign_line(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"hash": "a"}\nnot json\n{"hash": "b"}\n')
    with pytest.raises(SweepError, match="line 2 is not a cell record"):
        ResultsLog(path).load()


def test_run_cell_records_metrics_and_is_deterministic():
    cell = canonical_cell({**TINY, "noise": {"name": "gaussian", "sigma_m": 0.002}, "seed": 3})
    first, second = run_cell(cell), run_cell(cell)
    assert first["status"] == "ok" and first["error"] is None
    assert first["hash"] == cell_hash(cell) and first["params"] == cell
    assert first["metrics"] == second["metrics"]
    assert first["metrics"]["n_frames"] == 3
    assert 0.8 < first["metrics"]["iou"] <= 1.0
    assert set(first["timings_s"]) >= {"capture", "map", "score", "total", "stages"}
    assert first["versions"]["numpy"]
    json.dumps(first, allow_nan=False)  # JSON-ready


def test_a_failed_cell_is_recorded_and_the_sweep_goes_on(tmp_path):
    good = canonical_cell(TINY)
    bad = canonical_cell({**TINY, "seed": 1})
    bad["pipeline"]["raster"]["pixel_size_m"] = -1.0  # fails inside the worker
    log = ResultsLog(tmp_path / "results.jsonl")
    report = execute([bad, good], log, workers=1)
    assert (report.ran, report.failed, report.lost) == (2, 1, [])
    records = log.load()
    failed = records[cell_hash(bad)]
    assert failed["status"] == "failed" and failed["metrics"] == {}
    assert failed["error"]["type"] == "ValueError"
    assert "RasterParams.pixel_size_m" in failed["error"]["message"]
    assert records[cell_hash(good)]["status"] == "ok"
    # a re-run skips both; --retry-failed runs the failed one again, replacing its line
    assert execute([bad, good], log, workers=1).skipped == 2
    again = execute([bad, good], log, workers=1, retry_failed=True)
    assert (again.skipped, again.ran) == (1, 1)
    assert len(log.path.read_text().splitlines()) == 2


def test_keep_writes_each_cells_capture_and_map(tmp_path):
    cell = canonical_cell(TINY)
    record = run_cell(cell, keep_dir=str(tmp_path))
    folder = tmp_path / "cells" / record["hash"]
    assert (folder / "capture" / "capture.json").is_file()
    assert (folder / "map" / "map.json").is_file()
    assert json.loads((folder / "metrics.json").read_text())["iou"] == record["metrics"]["iou"]


def test_rotation_error_summaries_are_over_absolute_errors(tmp_path):
    """A -5 deg error is as bad as +5: max 5.0 and mean 2.55 of [-5.0, 0.1], not the signed
    0.1 and -2.45 (which would let a large negative rotation error pass the gate)."""
    from eval.sweep import _metrics_of
    from kinect_model.spec import KinectSpec
    from mapping.pipeline import map_capture
    from scenes.builtin import get_scene
    from sim.capture import write_capture

    write_capture(get_scene("corner"), tmp_path / "capture",
                  spec=KinectSpec(min_range_m=0.35, max_range_m=8.0).with_resolution(80, 60))
    result = map_capture(tmp_path / "capture")
    metrics = _metrics_of({"rotation_error_deg": [-5.0, 0.1], "iou": 0.9}, result)
    assert metrics["rotation_error_max_deg"] == 5.0
    assert metrics["rotation_error_mean_deg"] == pytest.approx(2.55)
    assert metrics["rotation_error_deg"] == [-5.0, 0.1]      # the per-pair list keeps the sign
    assert [f["decimate"]["faces"] for f in metrics["fingerprints"]["frames"]] == \
        [f.n_faces_decimated for f in result.frames]

"""``floorbench run exp1|exp2|table8|table9`` on reduced frames: outputs, report, seeds, grid.

The full-resolution runs are documented commands (README); here 160x120 frames keep each run to a
few seconds (experiment 1 needs 320x240 to find its floor).
"""

import json

import pytest

from eval.cli import main
from eval.experiments import get_experiment

#: Thesis Table 8 (error of the contour, cm, by faces after decimation and pixel size) and
#: Table 9 (seconds per frame and step), copied from the thesis text, not from eval.experiments.
THESIS_TABLE8 = {(1000, 0.05): 3.75, (1000, 0.1): 4.68, (1000, 0.2): 7.67,
                 (3000, 0.05): 3.91, (3000, 0.1): 4.29, (3000, 0.2): 6.19,
                 (6000, 0.05): 1.34, (6000, 0.1): 3.30, (6000, 0.2): 5.13}
THESIS_TABLE9 = {"exp1": {"read": 3.0, "decimate": 1.5, "ransac": 0.015,
                          "region_growing": 10.0, "total": 15.5},
                 "exp2": {"read": 10.0, "decimate": 6.0, "ransac": 0.04,
                          "region_growing": 22.0, "total": 40.0}}
#: Frames and RANSAC planes per frame of the thesis's experiments (Tables 3 and 6).
THESIS_PLANES_PER_FRAME = {"exp1": [3, 3, 3], "exp2": [2, 2, 2, 4, 4, 2, 2]}

FIGURES = ["decimated_points", "planes_per_frame", "region_growing", "merged_frames",
           "merged_floor", "binary_image", "contour_pixels", "contour"]


@pytest.fixture(scope="module")
def exp2_tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp2")
    assert main(["run", "exp2", "--resolution", "160x120", "--out", str(out)]) == 0
    return out


def test_exp2_writes_every_section_and_figure_of_the_thesis(exp2_tiny):
    md = (exp2_tiny / "report.md").read_text()
    for title in ("## Setup", "## Initialisation (3.2.1, Table 5)", "## Decimation (3.2.2)",
                  "## Plane extraction (3.2.3, Table 6)", "## Rotation estimation (3.2.3, Table 7)",
                  "## Floor identification and merging (3.2.4)",
                  "## Contour extraction and error (3.2.5)", "## Running times (Table 9 / 10)"):
        assert title in md
    for name, thesis in zip(FIGURES, ["Fig. 31", "Fig. 32-38", "Fig. 39", "Fig. 40", "Fig. 41",
                                      "Fig. 42", "Fig. 43", "Fig. 44"]):
        assert f"![{thesis}: " in md and f"(figures/{name}.png)" in md
        assert (exp2_tiny / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    page = (exp2_tiny / "report.html").read_text()
    assert page.count("src='data:image/png;base64,") == len(FIGURES)
    # Table 5 row of the turn, thesis beside ours
    assert "| 4 | [-210, 0] | 28.0 | [-210.0, 0.0] | 28.0 |" in md
    assert "| contour_error_cm (2.7, mean over grid placements) | 1.340 |" in md
    # the primary score first, and both rule sets beside the thesis's figure
    assert md.index("| boundary_error_cm (primary") < md.index("| contour_error_cm (2.7")
    assert "## Rule sets: floorbench's and the thesis's (2.6 - 2.7)" in md
    assert "| floorbench's rules |" in md and "| thesis's rules (--rules thesis) |" in md
    assert "| the thesis (3.2.5 / Table 8) | - | - | - | 1.34 | - | - |" in md


def test_exp2_metrics_carry_the_experiment_and_keep_the_cli_paths(exp2_tiny):
    metrics = json.loads((exp2_tiny / "metrics.json").read_text())
    assert metrics["extra"]["experiment"] == "exp2"
    assert metrics["extra"]["true_rotation_deg"] == pytest.approx([0, 0, 28, 0, 0, 0])
    assert len(metrics["extra"]["planes_per_frame"]) == 7
    assert metrics["rotation_error_max_deg"] == pytest.approx(
        max(abs(e) for e in metrics["rotation_error_deg"]))
    for path in ("capture/capture.json", "map/map.json", "map/map.png",
                 "rules/thesis/map/map.json"):
        assert (exp2_tiny / path).is_file()
    # boundary_error_cm leads metrics.json; each rule set scored by its own rules
    assert list(metrics)[:2] == ["schema_version", "boundary_error_cm"]
    rules = metrics["extra"]["rules"]
    assert metrics["extra"]["rules_used"] == "floorbench"
    assert rules["floorbench"]["boundary_error_cm"] == metrics["boundary_error_cm"]
    assert rules["floorbench"]["contour_error_cm"] == metrics["contour_error_cm"]
    thesis_map = json.loads((exp2_tiny / "rules/thesis/map/map.json").read_text())
    assert thesis_map["params"]["raster"]["fill"] == "points"
    assert thesis_map["params"]["contour"]["pixel_to_world"] == "thesis"
    assert all(rules["thesis"][key] > 0 for key in ("contour_error_single_cm",
                                                     "contour_error_imresize_cm"))


def test_seeds_give_mean_and_spread_and_repeat_each_seed(exp2_tiny, tmp_path):
    assert main(["run", "exp2", "--resolution", "160x120", "--seeds", "2", "--no-report",
                 "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["seeds"] == [0, 1] and len(metrics["per_seed"]) == 2
    single = json.loads((exp2_tiny / "metrics.json").read_text())
    # seed 0 of the two-seed run is the single run, bit for bit
    for key in ("contour_error_cm", "iou", "precision", "mapped_area_m2"):
        assert metrics["per_seed"][0][key] == single[key]
    values = [s["contour_error_cm"] for s in metrics["per_seed"]]
    assert metrics["contour_error_cm"] == pytest.approx(sum(values) / 2)
    assert metrics["summary"]["contour_error_cm"]["std"] == pytest.approx(
        abs(values[0] - values[1]) / 2 ** 0.5)
    assert (tmp_path / "seeds" / "seed_1" / "map" / "map.json").is_file()
    assert not (tmp_path / "report.md").exists()


def test_table8_maps_every_cell_from_one_decimation_per_face_count(tmp_path):
    assert main(["run", "table8", "--resolution", "160x120", "--faces-grid", "1000,3000",
                 "--pixel-grid", "0.05,0.1", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    cells = {(c["faces"], c["pixel_size_m"]): c for c in metrics["cells"]}
    assert sorted(cells) == [(1000, 0.05), (1000, 0.1), (3000, 0.05), (3000, 0.1)]
    for key, cell in cells.items():
        assert cell["thesis_cm"] == THESIS_TABLE8[key]
        assert cell["contour_error_cm"] > 0
        cell_dir = tmp_path / "table8" / f"faces_{key[0]}" / f"pixel_{100 * key[1]:g}cm"
        params = json.loads((cell_dir / "map" / "map.json").read_text())["params"]
        assert params["raster"]["pixel_size_m"] == key[1]
    # each face count decimated once, into its own capture
    decimated = tmp_path / "table8" / "faces_1000" / "capture"
    assert json.loads((decimated / "capture.json").read_text())["decimated_to_faces"] == 1000
    md = (tmp_path / "report.md").read_text()
    assert "Table 8" in md and "| 3000 | 10 cm | 4.29 |" in md
    assert len(metrics["trends_pixel_contour"]) == 1
    # the grid-phase mean: 3 x 3 placements whose (0, 0) is the thesis's own raster
    assert len(metrics["trends_pixel_contour_phase_mean"]) == 1
    assert all(c["contour_error_phase_mean_cm"] > 0 for c in cells.values())
    assert "2.7 averaged over grid phases of the map raster too" in md
    # every cell also mapped by the thesis's rules, and its trends checked
    assert all(c["rules"]["thesis"]["contour_error_imresize_cm"] > 0 for c in cells.values())
    assert len(metrics["trends_thesis_rules_imresize"]) == 1
    assert "thesis's rules, 2.7 read literally (imresize)" in md


def test_the_grid_phase_average_of_one_placement_is_the_thesis_error(tmp_path):
    from eval.score import phase_averaged_contour_error, score_capture_map
    from mapping.params import PipelineParams
    from mapping.pipeline import map_capture, write_map

    assert main(["capture", "classroom-v1", "--resolution", "160x120", "--trajectory",
                 "thesis-table5", "--out", str(tmp_path / "cap")]) == 0
    params = PipelineParams.from_dict({"decimation": {"target_faces": 1000},
                                       "raster": {"pixel_size_m": 0.1}})
    result = map_capture(tmp_path / "cap", params)
    write_map(result, tmp_path / "map", capture_dir=str(tmp_path / "cap"))
    thesis = score_capture_map(tmp_path / "cap", tmp_path / "map").contour_error_cm
    one = phase_averaged_contour_error(tmp_path / "cap", result, samples=1)
    assert one["mean_cm"] == pytest.approx(thesis, abs=1e-12) and one["std_cm"] == 0.0
    nine = phase_averaged_contour_error(tmp_path / "cap", result, samples=3)
    assert nine["min_cm"] <= thesis <= nine["max_cm"] and nine["samples"] == 3
    with pytest.raises(ValueError, match="samples must be an integer >= 1"):
        phase_averaged_contour_error(tmp_path / "cap", result, samples=0)


def test_table9_times_both_experiments_beside_the_thesis(tmp_path):
    assert main(["run", "table9", "--resolution", "320x240", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for name in ("exp1", "exp2"):
        entry = metrics["experiments"][name]
        assert entry["thesis_per_frame_s"] == THESIS_TABLE9[name]
        stages = entry["per_frame_s"]
        assert stages["decimate"] > 0 and stages["total"] >= stages["decimate"]
        assert entry["contour_and_error_s"] > 0
    md = (tmp_path / "report.md").read_text()
    assert "## exp1: running times (Tables 9 and 10)" in md
    assert "| reading of file (per frame) | 3.000 |" in md


def test_bad_seeds_and_grid_are_one_line_errors(tmp_path, capsys):
    assert main(["run", "exp2", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "--seeds must be >= 1, got 0" in capsys.readouterr().err
    assert main(["run", "table8", "--faces-grid", "1000,lots", "--out", str(tmp_path)]) == 2
    assert "--faces-grid must be a comma-separated list" in capsys.readouterr().err
    # checked before anything is captured
    assert main(["run", "table8", "--phase-samples", "-1", "--out", str(tmp_path / "t8")]) == 2
    assert "--phase-samples must be >= 0, got -1" in capsys.readouterr().err
    assert not (tmp_path / "t8").exists()


def test_experiments_use_the_thesis_rotation_method():
    for name in ("exp1", "exp2"):
        experiment = get_experiment(name)
        assert experiment.rotation_source == "planes"
        planes = THESIS_PLANES_PER_FRAME[name]
        assert len(experiment.initialisation) == len(planes)
        assert experiment.thesis_value("n_frames") == len(planes)
        assert [len(p) for p in experiment.thesis_planes] == planes
        assert experiment.thesis_value("planes_per_frame") == planes


def test_noisy_odometry_is_mapped_three_ways_beside_the_true_odometry(tmp_path):
    # depth without noise: the odometry noise changes only capture.json, so the true-odometry
    # row is the noise-free run, to the last digit
    assert main(["run", "exp2", "--resolution", "160x120", "--no-report",
                 "--out", str(tmp_path / "clean")]) == 0
    assert main(["run", "exp2", "--resolution", "160x120", "--odometry-noise", "0.05", "2",
                 "--pose", "planes", "--out", str(tmp_path / "noisy")]) == 0
    clean = json.loads((tmp_path / "clean" / "metrics.json").read_text())
    noisy = json.loads((tmp_path / "noisy" / "metrics.json").read_text())
    assert "pose_comparison" not in clean["extra"]
    rows = noisy["extra"]["pose_comparison"]
    assert sorted(rows) == ["odometry", "planes", "true_odometry"]
    assert rows["true_odometry"]["contour_error_cm"] == clean["contour_error_cm"]
    assert rows["planes"]["contour_error_cm"] == noisy["contour_error_cm"]
    assert rows["odometry"]["contour_error_cm"] > rows["true_odometry"]["contour_error_cm"]
    md = (tmp_path / "noisy" / "report.md").read_text()
    assert "odometry noise 5 cm and 2° per step" in md
    assert "| true odometry (the reference) |" in md
    # the odometry rows keep exp2's --rotation planes, and the report says so
    assert "they keep the run's `--rotation planes`" in md

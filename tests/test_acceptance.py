"""The walking skeleton's acceptance figures at full Kinect resolution (slow: ~20 s)."""

import json

import pytest

from eval.cli import main


@pytest.mark.slow
def test_exp2_full_resolution_noise_free(tmp_path):
    assert main(["run", "exp2", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["iou"] >= 0.9
    assert metrics["contour_error_cm"] <= 3.0

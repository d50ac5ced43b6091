"""The dropout's keep table (session 7, issue 18): ``GradualDropout(table_*)`` and its fit
(``eval.calibrate.fit_keep_table``, ``table_loss_factor``, ``table_counts``), and the per-frame
tilt's correlated draws (``FrameTilt(*_corr)``, ``eval.calibrate._tilt_update``), against
known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval.calibrate import (TABLE_INCIDENCE_EDGES_DEG, TABLE_RANGE_EDGES_M, _tilt_update,
                            fit_keep_table, table_counts, table_loss_factor)
from kinect_model.noise import (FrameTilt, GradualDropout, KinectNoise, noise_from_dict,
                                noise_from_toml, noise_to_toml, table_keep_probability)
from kinect_model.spec import KINECT_V1

SPEC = KINECT_V1
SHAPE = (SPEC.height, SPEC.width)

TWO_BY_TWO = {"table_incidence_deg": (70.0, 80.0), "table_range_m": (2.0, 4.0),
              "table_keep": ((0.9, 0.5), (0.3, 0.1))}


def _wall(depth_m=2.0):
    """A frontal wall: every pixel at ``depth_m``, normals facing the sensor (Kinect frame)."""
    depth = np.full(SHAPE, depth_m)
    normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), SHAPE + (3,))
    return depth, normals


def test_a_constant_table_is_the_base_dropout_rate():
    # a table of 0.7 everywhere loses 30 % anywhere: the same draws as the curves pushed out
    # of reach (50 % at 180 deg and 1 km) with a base rate of 0.3
    table = {"table_incidence_deg": (10.0, 50.0, 85.0), "table_range_m": (1.0, 5.0),
             "table_keep": ((0.7, 0.7),) * 3}
    with_table = GradualDropout(**table, edge_probability=0.0)
    base = GradualDropout(incidence50_deg=180.0, range50_m=1000.0, base_probability=0.3,
                          edge_probability=0.0)
    theta = np.radians(np.linspace(0.0, 89.0, 50))
    z = np.linspace(0.5, 7.5, 50)
    assert np.allclose(with_table.keep_probability(z, theta), 0.7, atol=1e-7)   # float32
    depth, normals = _wall()
    a = with_table.apply(depth, 5, spec=SPEC, normals=normals)
    b = base.apply(depth, 5, spec=SPEC, normals=normals)
    assert a.tobytes() == b.tobytes()
    assert abs((a == 0).mean() - 0.3) < 0.005          # 307200 draws: sd 0.0008


def test_a_one_cell_table_is_one_chance_everywhere():
    model = GradualDropout(table_incidence_deg=(60.0,), table_range_m=(3.0,),
                           table_keep=((0.25,),))
    theta = np.radians([0.0, 60.0, 75.0, 89.9])
    z = np.array([0.5, 3.0, 4.0, 8.0])
    assert np.allclose(model.keep_probability(z, theta), 0.25, atol=1e-7)
    # the logistic curves are not used with a table: the same chance with other curves
    other = GradualDropout(table_incidence_deg=(60.0,), table_range_m=(3.0,),
                           table_keep=((0.25,),), incidence50_deg=10.0, range50_m=0.1)
    assert np.array_equal(other.keep_probability(z, theta), model.keep_probability(z, theta))


@pytest.mark.parametrize("incidence, z, expected", [
    (70.0, 2.0, 0.9), (80.0, 4.0, 0.1), (70.0, 4.0, 0.5), (80.0, 2.0, 0.3),   # the centres
    (75.0, 3.0, 0.45),                      # midway: the mean of the four
    (75.0, 2.0, 0.6), (70.0, 3.0, 0.7),     # midway along one axis
    (72.5, 2.5, 0.9 * 0.5625 + 0.5 * 0.1875 + 0.3 * 0.1875 + 0.1 * 0.0625),
    (60.0, 1.0, 0.9), (89.0, 6.0, 0.1), (60.0, 6.0, 0.5),   # constant beyond the centres
])
def test_the_table_is_bilinear_between_its_centres(incidence, z, expected):
    model = GradualDropout(**TWO_BY_TWO)
    assert table_keep_probability(model, incidence, z) == pytest.approx(expected, abs=1e-6)
    # keep_probability takes radians, and the base rate multiplies
    with_base = GradualDropout(**TWO_BY_TWO, base_probability=0.1)
    assert with_base.keep_probability(z, math.radians(incidence)) == pytest.approx(
        0.9 * expected, abs=1e-6)


def test_a_table_drops_each_cell_at_its_rate_and_keeps_the_blobs():
    # a floor 0.8 m below a sensor tilted 20 deg down: each pixel's incidence and depth from
    # the geometry; the dropped share of the pixels near each table value is one minus it
    model = GradualDropout(**TWO_BY_TWO, edge_probability=0.0)
    clumped = GradualDropout(**TWO_BY_TWO, edge_probability=0.0, blob_px=6.0)
    tilt = math.radians(-20.0)
    up = np.array([0.0, math.cos(tilt), -math.sin(tilt)])
    den = SPEC.pixel_rays() @ up
    depth = np.where(den < -1e-9, -0.8 / np.where(den < -1e-9, den, -1.0), 0.0)
    depth[(depth < SPEC.min_range_m) | (depth > SPEC.max_range_m)] = 0.0
    normals = np.where((depth > 0)[..., None], up, 0.0)
    from kinect_model.noise import incidence_angle

    chance = model.keep_probability(depth, incidence_angle(normals, SPEC))
    valid = depth > 0
    lost = np.zeros(SHAPE)
    runs = 6
    for seed in range(runs):
        lost += model.apply(depth, seed, spec=SPEC, normals=normals) == 0
    lost /= runs
    for low, high in ((0.85, 0.95), (0.4, 0.55), (0.2, 0.4)):
        sel = valid & (chance >= low) & (chance < high)
        assert sel.sum() > 2000
        assert abs(lost[sel].mean() - (1.0 - chance[sel].mean())) < 0.01
    # the clumped draws keep each pixel's rate (same marginal) but lose in blobs
    a = clumped.apply(depth, 1, spec=SPEC, normals=normals)
    b = clumped.apply(depth, 1, spec=SPEC, normals=normals)
    assert a.tobytes() == b.tobytes()
    from scipy.ndimage import label

    lost_clumped = valid & (a == 0)
    lost_plain = valid & (model.apply(depth, 1, spec=SPEC, normals=normals) == 0)
    assert label(lost_clumped)[1] * 5 < label(lost_plain)[1]


def test_the_table_round_trips_through_a_preset_file_and_is_left_out_without_one(tmp_path):
    model = KinectNoise(dropout=GradualDropout(**TWO_BY_TWO, blob_px=12.0))
    path = tmp_path / "table.toml"
    path.write_text(noise_to_toml(model))
    assert "table_keep = [[0.9, 0.5], [0.3, 0.1]]" in path.read_text()
    back = noise_from_toml(path)
    assert back == model and back.dropout.table_keep == ((0.9, 0.5), (0.3, 0.1))
    assert noise_from_dict(model.to_dict()) == model
    plain = GradualDropout().to_dict()
    assert not {"table_incidence_deg", "table_range_m", "table_keep"} & set(plain)


@pytest.mark.parametrize("fields, message", [
    ({"table_incidence_deg": (70.0,), "table_range_m": (2.0,)}, "table_keep is missing"),
    ({**TWO_BY_TWO, "table_keep": ((0.9, 0.5),)}, "table_keep must have 2 rows"),
    ({**TWO_BY_TWO, "table_keep": ((0.9, 1.5), (0.3, 0.1))},
     r"table_keep\[0\]\[1\] must be a keep chance in \[0, 1\], got 1.5"),
    ({**TWO_BY_TWO, "table_range_m": (4.0, 2.0)}, "table_range_m must be a non-empty list"),
    ({**TWO_BY_TWO, "table_incidence_deg": "ab"}, "table_incidence_deg must be a list"),
])
def test_a_bad_table_names_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        GradualDropout(**fields)


# --------------------------------------------------------------------------------------------
# The fit


def _centres(edges):
    return np.array([0.5 * (a + b) for a, b in zip(edges, edges[1:])])


LOGISTIC = {"incidence50_deg": 76.0, "incidence_width_deg": 2.0, "range50_m": 6.0,
            "range_width_m": 0.5, "base_probability": 0.05}


def test_table_counts_bins_pixels_by_incidence_and_depth():
    inc = np.array([10.0, 10.0, 71.0, 71.0, 71.0, 89.9, 95.0])
    z = np.array([1.0, 1.2, 3.2, 3.4, 3.1, 7.9, 1.0])
    bad = np.array([True, False, True, True, False, False, True])
    counts = table_counts(inc, z, bad)
    n, invalid = np.array(counts["n"]), np.array(counts["invalid"])
    assert n.shape == (len(TABLE_INCIDENCE_EDGES_DEG) - 1, len(TABLE_RANGE_EDGES_M) - 1)
    assert n.sum() == 6                                   # 95 deg is outside
    assert (n[4, 1], invalid[4, 1]) == (2, 1)             # 10-12.5 deg, 1-1.5 m
    assert (n[28, 5], invalid[28, 5]) == (3, 2)           # 70-72.5 deg, 3-3.5 m
    assert (n[-1, -1], invalid[-1, -1]) == (1, 0)         # 87.5-90 deg, 7.5-8 m


def _at_centres(shares: dict, per_cell: int = 20):
    """Pixels at the centres of the given cells, ``shares[(i, j)]`` of them kept."""
    ci, cz = _centres(TABLE_INCIDENCE_EDGES_DEG), _centres(TABLE_RANGE_EDGES_M)
    inc, z, bad = [], [], []
    for (i, j), keep in shares.items():
        kept = int(round(keep * per_cell))
        inc += [ci[i]] * per_cell
        z += [cz[j]] * per_cell
        bad += [False] * kept + [True] * (per_cell - kept)
    return np.array(inc), np.array(z), np.array(bad)


ROWS, COLUMNS = len(TABLE_INCIDENCE_EDGES_DEG) - 1, len(TABLE_RANGE_EDGES_M) - 1
EVERY_CELL = [(i, j) for i in range(ROWS) for j in range(COLUMNS)]
#: Logistic curves out of reach with a base rate: a constant chance 1 - base everywhere.
FLAT = {"incidence50_deg": 180.0, "incidence_width_deg": 2.0, "range50_m": 1000.0,
        "range_width_m": 0.5}


def test_fit_keep_table_without_penalties_is_each_centres_kept_share_and_the_curves_else():
    # pixels at the centres of four cells: there the bilinear weight is the cell's alone, so
    # the fit is the cell's kept share; the cells without pixels take the curves' chance
    ci, cz = _centres(TABLE_INCIDENCE_EDGES_DEG), _centres(TABLE_RANGE_EDGES_M)
    truth = {(6, 3): 0.8, (6, 4): 0.6, (7, 4): 0.4, (7, 5): 0.25}
    samples = _at_centres(truth, per_cell=6000)
    counts = table_counts(*samples)
    fit = fit_keep_table(samples, counts, LOGISTIC, smoothness=0.0, prior=1e-9,
                         min_pixels=5000)
    table = np.array(fit["table_keep"])
    for (i, j), keep in truth.items():
        assert table[i, j] == pytest.approx(keep, abs=1e-4)
        assert fit["measured"][i][j]
    # (1 - base) L((i50 - inc) / w) L((r50 - z) / rw) at the centre
    i, j = 2, 7
    expected = ((1 - 0.05) / (1 + math.exp(-(76.0 - ci[i]) / 2.0))
                / (1 + math.exp(-(6.0 - cz[j]) / 0.5)))
    assert not fit["measured"][i][j]
    assert table[i, j] == pytest.approx(expected, abs=1e-4)
    assert tuple(fit["table_incidence_deg"]) == pytest.approx(tuple(ci))
    assert tuple(fit["table_range_m"]) == pytest.approx(tuple(cz))


def test_fit_keep_table_smooths_into_the_cells_without_pixels():
    # a constant 0.7 kept in every cell with pixels and curves of 0.7: 0.7 everywhere
    shares = {(i, j): 0.7 for i in range(4, 9) for j in range(3, 8)}
    samples = _at_centres(shares, per_cell=200)
    fit = fit_keep_table(samples, table_counts(*samples), {**FLAT, "base_probability": 0.3},
                         min_pixels=100)
    assert np.allclose(fit["table_keep"], 0.7, atol=1e-3)
    # measured cells 0.8 in one row: an empty cell at a smaller incidence takes the curves'
    # chance at its centre; the rows beyond the steepest measured one carry its value on
    ci, cz = _centres(TABLE_INCIDENCE_EDGES_DEG), _centres(TABLE_RANGE_EDGES_M)
    samples = _at_centres({(29, 2): 0.8, (29, 3): 0.8, (29, 4): 0.8}, per_cell=2000)
    table = np.array(fit_keep_table(samples, table_counts(*samples), LOGISTIC)["table_keep"])
    assert table[29, 3] == pytest.approx(0.8, abs=0.01)
    curves = ((1 - 0.05) / (1 + math.exp(-(76.0 - ci[5]) / 2.0))
              / (1 + math.exp(-(6.0 - cz[10]) / 0.5)))
    assert table[5, 10] == pytest.approx(curves, abs=0.01)
    # (the smoothness, not the curves: 0.95 L((76 - 78.75) / 2) = 0.19 there)
    assert table[31, 3] > 0.6


def test_the_loss_factor_is_the_simulated_over_the_tables_own_kept_share():
    # real pixels at the cells' centres; the table keeps 0.5 there; the simulation kept 0.4
    # (other losses took a fifth): 0.8, within a factor 2 of 1, 1 with too few pixels
    samples = _at_centres({cell: 0.6 for cell in EVERY_CELL})
    real = {"invalid_table": table_counts(*samples), "_dropout_samples": samples}
    ci, cz = _centres(TABLE_INCIDENCE_EDGES_DEG), _centres(TABLE_RANGE_EDGES_M)
    model = GradualDropout(table_incidence_deg=tuple(ci), table_range_m=tuple(cz),
                           table_keep=((0.5,) * COLUMNS,) * ROWS)
    sim = {"invalid_table": _counts_with({(0, 0): (1000, 600), (1, 1): (1000, 900),
                                          (2, 2): (1000, 0), (3, 3): (5, 0)})}
    factor = table_loss_factor(model, real, sim, min_pixels=10)
    assert factor[0, 0] == pytest.approx(0.8)
    assert factor[1, 1] == pytest.approx(0.5)              # 0.2: capped at 1 / 2
    assert factor[2, 2] == pytest.approx(2.0)              # 2.0: the cap itself
    assert factor[3, 3] == 1.0 and factor[5, 5] == 1.0     # too few pixels, none
    # the refit divides the targets by it: 0.6 / 0.8 = 0.75 (curves at 0.75, so exactly)
    table = fit_keep_table(samples, real["invalid_table"], {**FLAT, "base_probability": 0.25},
                           loss_factor=np.full((ROWS, COLUMNS), 0.8), min_pixels=10)
    assert np.allclose(table["table_keep"], 0.75, atol=1e-3)


def _counts_with(cells: dict) -> dict:
    n, invalid = np.zeros((ROWS, COLUMNS), int), np.zeros((ROWS, COLUMNS), int)
    for (i, j), (count, lost) in cells.items():
        n[i, j], invalid[i, j] = count, lost
    return {"n": n.tolist(), "invalid": invalid.tolist()}


# --------------------------------------------------------------------------------------------
# The per-frame tilt's correlations


def test_correlated_tilt_draws_have_their_correlation_and_zero_is_the_old_draw():
    model = FrameTilt(offset_sd_px=0.25, tilt_y_px=0.3, tilt_x_sd_px=0.13, tilt_y_sd_px=0.14,
                      offset_tilt_x_corr=-0.4, offset_tilt_y_corr=-0.74, tilt_x_tilt_y_corr=0.27)
    draws = np.array([model.draw(np.random.default_rng([3, k])) for k in range(6000)])
    corr = np.corrcoef(draws.T)
    assert corr[0, 1] == pytest.approx(-0.4, abs=0.04)
    assert corr[0, 2] == pytest.approx(-0.74, abs=0.03)
    assert corr[1, 2] == pytest.approx(0.27, abs=0.04)
    assert draws.std(axis=0) == pytest.approx([0.25, 0.13, 0.14], rel=0.05)
    assert draws[:, 2].mean() == pytest.approx(0.3, abs=0.01)
    # no correlation: the independent draws, written as before (no *_corr keys)
    plain = FrameTilt(offset_sd_px=0.25, tilt_x_sd_px=0.13, tilt_y_sd_px=0.14)
    n = np.random.default_rng(9).standard_normal(3)
    assert plain.draw(9) == (0.25 * n[0], 0.13 * n[1], 0.14 * n[2])
    assert not any(key.endswith("_corr") for key in plain.to_dict())
    assert noise_from_dict(model.to_dict()) == model
    with pytest.raises(ValueError, match="positive definite"):
        FrameTilt(offset_tilt_x_corr=0.9, offset_tilt_y_corr=0.9, tilt_x_tilt_y_corr=-0.9)


def test_tilt_update_moves_the_covariance_by_real_less_simulated():
    rng = np.random.default_rng(0)
    base = rng.standard_normal((200, 3))          # 200 frames
    base -= base.mean(axis=0)
    # whitened: exactly identity covariance (bias=True), so the frames' covariances are known
    base = base @ np.linalg.inv(np.linalg.cholesky(np.cov(base.T, bias=True))).T
    real_cov = np.array([[0.0625, -0.01, -0.026], [-0.01, 0.0169, 0.005],
                         [-0.026, 0.005, 0.0196]])
    sim_cov = np.diag([0.03, 0.008, 0.008])
    real_rows = base @ np.linalg.cholesky(real_cov).T
    sim_rows = base @ np.linalg.cholesky(sim_cov).T
    tilt = FrameTilt(offset_sd_px=0.2, tilt_x_sd_px=0.1, tilt_y_sd_px=0.1)

    def stats(rows):
        return {"disparity_plane_px": {
            "per_frame": rows.tolist(),
            **{key: {"sd": float(rows[:, i].std())}
               for i, key in enumerate(("offset", "tilt_x", "tilt_y"))}}}

    out = _tilt_update(tilt, stats(real_rows), stats(sim_rows))
    expected = np.diag([0.04, 0.01, 0.01]) + real_cov - sim_cov
    sd = np.sqrt(np.diag(expected))
    assert [out["offset_sd_px"], out["tilt_x_sd_px"], out["tilt_y_sd_px"]] == \
        pytest.approx(sd.tolist(), rel=1e-9)
    assert out["offset_tilt_y_corr"] == pytest.approx(expected[0, 2] / (sd[0] * sd[2]),
                                                      rel=1e-9)
    assert out["offset_tilt_x_corr"] == pytest.approx(expected[0, 1] / (sd[0] * sd[1]),
                                                      rel=1e-9)
    assert out["tilt_x_tilt_y_corr"] == pytest.approx(expected[1, 2] / (sd[1] * sd[2]),
                                                      rel=1e-9)
    # four frames: only the sds move (by the variances), the correlations stay
    few = _tilt_update(tilt, stats(real_rows[:4]), stats(sim_rows[:4]))
    assert few["offset_tilt_y_corr"] == 0.0 and few["offset_tilt_x_corr"] == 0.0


def test_calibrating_a_table_on_a_known_models_frames_gives_its_dropout_back():
    # four hand-held 160x120 frames of a floor through a known logistic dropout (no blobs,
    # a tenth of the edge readings lost): the table fitted to them keeps what the model
    # keeps, cell by cell, and the simulation through it loses what the frames lost
    from dataclasses import replace

    from eval.calibrate import calibrate_noise
    from tests.test_calibrate import TRUE, _frames

    # (axial noise and dropout only: a fixed pattern or tilt turns each frame's fitted plane,
    # and with it the incidence the statistics bin by, from the one the dropout saw)
    truth = replace(TRUE.dropout, edge_probability=0.1)
    frames = _frames(KinectNoise(shadow=None, lateral=None, quantisation=None, dropout=truth))
    noise, real, sim = calibrate_noise(frames, iterations=2, seed=1, blob_px=0.0,
                                       dropout="table")
    d = noise.dropout
    assert d.table_keep is not None and d.base_probability == 0.0
    counts = real["invalid_table"]
    n = np.array(counts["n"])
    table = np.array(d.table_keep)
    ci, cz = _centres(TABLE_INCIDENCE_EDGES_DEG), _centres(TABLE_RANGE_EDGES_M)
    measured = np.argwhere(n >= 2000)
    assert len(measured) >= 5
    for i, j in measured:
        # the model's own chance at the centre, edges aside (few on a bare floor)
        keep = truth.keep_probability(cz[j], math.radians(ci[i]))
        assert table[i, j] == pytest.approx(keep, abs=0.08)
    for r, m in zip(real["invalid_by_incidence"], sim["invalid_by_incidence"]):
        if r["invalid"] is not None and r["n"] >= 2000:
            assert m["invalid"] == pytest.approx(r["invalid"], abs=0.03)

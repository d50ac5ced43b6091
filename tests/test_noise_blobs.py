"""Clumped dropout (session 6, issue 18): ``GradualDropout(blob_px=...)`` and
``clumped_uniforms`` against known answers, and the statistics that see the blobs
(``eval.calibrate.grid_mesh_topology``, ``invalid_blobs_per_1000``)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from scipy.ndimage import label
from scipy.stats import multivariate_normal, norm

from eval.calibrate import _blob_update, grid_mesh_topology
from kinect_model.mesh import organized_mesh
from kinect_model.noise import (GradualDropout, KinectNoise, clumped_uniforms, noise_from_dict,
                                noise_from_name, normal_cdf)
from kinect_model.spec import KINECT_V1

SPEC = KINECT_V1
SHAPE = (SPEC.height, SPEC.width)
FACING = np.broadcast_to(np.array([0.0, 0.0, 1.0]), SHAPE + (3,))
EIGHT = np.ones((3, 3), dtype=bool)


def _floor(height_m=0.8, tilt_deg=-20.0):
    """Depth and normals of a level floor below a tilted sensor, with a box (depth edges)."""
    t = math.radians(tilt_deg)
    up = np.array([0.0, math.cos(t), -math.sin(t)])
    den = SPEC.pixel_rays() @ up
    depth = np.where(den < -1e-9, -height_m / np.where(den < -1e-9, den, -1.0), 0.0)
    depth[(depth < SPEC.min_range_m) | (depth > SPEC.max_range_m)] = 0.0
    normals = np.where((depth > 0)[..., None], up, 0.0)
    depth[200:260, 300:380] = 1.5
    return depth, normals


DROPOUT = {"incidence50_deg": 76.5, "incidence_width_deg": 2.0, "range50_m": 5.0,
           "range_width_m": 0.5, "base_probability": 0.04, "edge_probability": 0.1}
#: GradualDropout(**DROPOUT) on _floor() with seed 7, run through the commit before blobs
#: (kinect_model/noise.py of 5cdc1ec).
OLD_GRADUAL_SHA256 = "9329b1ef893db8395e0c7f1f027c977c2e414ee10a73fde8c1c860b27932a721"


def test_without_blobs_the_gradual_dropout_gives_the_bytes_it_gave_before():
    depth, normals = _floor()
    model = GradualDropout(**DROPOUT)
    out = model.apply(depth, 7, spec=SPEC, normals=normals)
    assert hashlib.sha256(out.tobytes()).hexdigest() == OLD_GRADUAL_SHA256
    # and writes what it wrote: no blob_px in capture.json or a preset
    assert "blob_px" not in model.to_dict()
    assert "blob_px" not in noise_from_name("kinect").to_dict()["dropout"]
    assert noise_from_dict(GradualDropout(**DROPOUT, blob_px=5.0).to_dict()).blob_px == 5.0


def test_clumped_dropout_same_seed_same_bytes():
    depth, normals = _floor()
    model = GradualDropout(**DROPOUT, blob_px=6.0)
    a = model.apply(depth, 3, spec=SPEC, normals=normals)
    b = model.apply(depth, 3, spec=SPEC, normals=normals)
    c = model.apply(depth, 4, spec=SPEC, normals=normals)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_normal_cdf_matches_scipy():
    x = np.linspace(-9.0, 9.0, 4001)
    assert np.abs(normal_cdf(x) - norm.cdf(x)).max() < 1e-7
    assert np.abs(normal_cdf(x.astype(np.float32)) - norm.cdf(x)).max() < 5e-7
    assert normal_cdf(x.astype(np.float32)).dtype == np.float32


def test_clumped_uniforms_are_uniform_and_correlated_as_the_copula_says():
    blob = 3.0
    u = np.stack([clumped_uniforms(np.random.default_rng(k), (120, 160), blob)
                  for k in range(60)])
    for q in (0.1, 0.3, 0.8):
        assert (u < q).mean() == pytest.approx(q, abs=0.01)
    # the same share along the image's edges as in its middle (nodes beyond the image; the
    # four 3-px strips pooled: a few hundred blobs, so about 0.01 of sampling sd)
    strips = np.concatenate([u[:, :, :3].ravel(), u[:, :, -3:].ravel(), u[:, :3].ravel(),
                             u[:, -3:].ravel()])
    assert (strips < 0.3).mean() == pytest.approx(0.3, abs=0.03)
    # two pixels d apart both below t: the bivariate normal's orthant with
    # rho = exp(-d^2 / (4 blob^2)), computed by scipy
    p, d = 0.3, 3
    t = norm.ppf(p)
    rho = math.exp(-d * d / (4 * blob * blob))
    both = multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf([t, t])
    assert both == pytest.approx(0.2065, abs=0.0005)           # far above p^2 = 0.09
    below = u < p
    assert (below[:, :, :-d] & below[:, :, d:]).mean() == pytest.approx(both, abs=0.01)
    assert (below[:, :-d, :] & below[:, d:, :]).mean() == pytest.approx(both, abs=0.01)


def test_clumped_dropout_keeps_the_marginal_rate_on_a_constant_map():
    # a frontal wall at 2 m: the angle and range drop nothing, so the chance is the base rate
    depth = np.full(SHAPE, 2.0)
    model = GradualDropout(base_probability=0.3, edge_probability=0.0, blob_px=6.0)
    lost = np.stack([model.apply(depth, k, spec=SPEC, normals=FACING) == 0 for k in range(12)])
    assert lost.mean() == pytest.approx(0.3, abs=0.015)
    # the same draws independently lose the same share, in many more pieces
    flat = GradualDropout(base_probability=0.3, edge_probability=0.0)
    scattered = np.stack([flat.apply(depth, k, spec=SPEC, normals=FACING) == 0
                          for k in range(12)])
    assert scattered.mean() == pytest.approx(0.3, abs=0.005)
    blobs = sum(label(f, structure=EIGHT)[1] for f in lost)
    pieces = sum(label(f, structure=EIGHT)[1] for f in scattered)
    # independent at 30 %: thousands of pieces a frame; in blobs of 6 px a few hundred
    assert pieces / lost[0].size / 12 > 0.03
    assert pieces > 30 * blobs


def test_the_kinect_preset_has_no_blobs_and_the_real_one_does():
    kinect = KinectNoise()
    assert not isinstance(kinect.dropout, GradualDropout)         # the published model
    real = noise_from_name("kinect-v1-real")
    assert real.dropout.blob_px > 0


def test_grid_mesh_topology_counts_what_the_mesh_holds():
    # a 5 x 4 grid of readings: 4 x 3 blocks, 24 triangles, outline 2 (4 + 3) = 14 edges
    depth = np.full((4, 5), 2.0)
    assert grid_mesh_topology(depth) == (24, 14, 1)
    # a 7 x 6 grid: 60 triangles, outline 22; one reading lost inside (its star off the
    # outline): its 6 triangles go, the hole adds 6 border edges
    depth = np.full((6, 7), 2.0)
    assert grid_mesh_topology(depth) == (60, 22, 1)
    depth[2, 3] = 0.0
    assert grid_mesh_topology(depth) == (54, 22 + 6, 1)
    # a column lost: two pieces
    depth = np.full((4, 5), 2.0)
    depth[:, 2] = 0.0
    assert grid_mesh_topology(depth)[2] == 2
    # against the mesh itself on a noisy image with holes and a jump
    rng = np.random.default_rng(0)
    depth = 2.0 + rng.normal(0.0, 0.01, SHAPE)
    depth[rng.random(SHAPE) < 0.05] = 0.0
    depth[100:150, 200:260] = 3.0
    faces, border, _ = grid_mesh_topology(depth)
    _, mesh_faces = organized_mesh(depth, SPEC)
    edges = np.sort(mesh_faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert faces == len(mesh_faces)
    assert border == int((counts == 1).sum())


def test_the_blob_update_moves_the_scale_by_the_count_ratio():
    real = {"invalid_blobs_per_1000": 0.2}
    assert _blob_update(8.0, real, {"invalid_blobs_per_1000": 0.3}) == pytest.approx(12.0)
    assert _blob_update(8.0, real, {"invalid_blobs_per_1000": 5.0}) == pytest.approx(16.0)
    assert _blob_update(8.0, real, {"invalid_blobs_per_1000": 0.01}) == pytest.approx(4.0)
    assert _blob_update(0.0, real, {"invalid_blobs_per_1000": 5.0}) == 0.0
    assert _blob_update(8.0, real, {"invalid_blobs_per_1000": None}) == 8.0


def test_calibrate_refuses_a_negative_blob_scale_in_one_line(tmp_path, capsys):
    from eval.cli import main

    code = main(["calibrate", str(tmp_path), "--out", str(tmp_path / "p.toml"),
                 "--blob-px", "-1"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--blob-px" in err, err

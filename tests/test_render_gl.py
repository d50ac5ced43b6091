"""The OpenGL depth backend (``--renderer gl``) against the ray cast, where a GL context exists.

Whether one can be made is probed once, in a child process (a missing or broken EGL may crash
or hang it without harm to this one); without it the GL tests are skipped with the reason. The
tests that need no context (the error path, the normals' formula) always run.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from kinect_model.noise import KinectNoise
from kinect_model.spec import KINECT_V1, KinectSpec
from scenes.builtin import get_scene
from scenes.model import BoxObstacle, Pose, Scene
from sim.render import DepthRenderer, RayCaster, make_renderer
from sim.render_gl import GLUnavailableError, normals_from_depth


def _probe_gl() -> str:
    """'' when this environment can make a GL context, else why not."""
    code = ("from sim.render_gl import gl_available\n"
            "ok, why = gl_available()\n"
            "print('OK' if ok else 'NO ' + why)")
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=60, env=os.environ.copy(), check=False)
    except subprocess.TimeoutExpired:
        return "the GL probe hung for 60 s"
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return f"the GL probe failed ({tail[:160]})"
    return "" if lines[-1] == "OK" else lines[-1][3:]


GL_REASON = _probe_gl()
needs_gl = pytest.mark.skipif(bool(GL_REASON), reason=f"no OpenGL context here: {GL_REASON}")

SQUARE = ((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0))
BOX_POSE = Pose(-1.0, 0.0, yaw_deg=0.0, height_m=1.0)   # looks along +x at the wall x = 2
Z_FRONT, Z_BACK = 1.4, 3.0


def _surface_band(geomid: np.ndarray) -> np.ndarray:
    """Pixels within one pixel (8-neighbourhood) of a change of the geom the ray cast hits or
    of a pixel without a reading: silhouettes and creases, where a pixel centre on a polygon's
    edge may land on either side in rasterisation and in ray casting."""
    seed = geomid < 0
    seed[:, :-1] |= geomid[:, :-1] != geomid[:, 1:]
    seed[:-1, :] |= geomid[:-1, :] != geomid[1:, :]
    padded = np.pad(seed, 1)
    band = np.zeros_like(seed)
    h, w = seed.shape
    for dv in range(3):
        for du in range(3):
            band |= padded[dv:dv + h, du:du + w]
    return band


def _reference(ray: DepthRenderer, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """The ray cast's depth and the band around its surfaces' boundaries."""
    depth, _, geomid = RayCaster(ray.model, ray.data, ray.spec).cast(pose)
    return depth, _surface_band(geomid)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


@pytest.fixture(scope="module")
def classroom():
    scene = get_scene("classroom")
    spec = KinectSpec(min_range_m=0.35, max_range_m=8.0)       # kinect-v1-fusion
    return scene, spec, DepthRenderer(scene, spec), make_renderer(scene, spec, backend="gl")


# --------------------------------------------------------------------------------------------
# Always: the error path and the normals' formula


def test_gl_refused_with_a_floorbench_error_when_opengl_is_off(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "disable")
    scene = Scene("empty", SQUARE)
    with pytest.raises(GLUnavailableError, match="renderer 'gl' needs OpenGL"):
        make_renderer(scene, KINECT_V1.with_resolution(80, 60), backend="gl")
    with pytest.raises(ValueError, match="backend must be one of"):
        make_renderer(scene, KINECT_V1, backend="vulkan")


def test_capture_cli_exits_2_with_one_line_without_opengl(monkeypatch, tmp_path, capsys):
    from eval.cli import main

    monkeypatch.setenv("MUJOCO_GL", "disable")
    code = main(["capture", "corner", "--out", str(tmp_path / "cap"), "--renderer", "gl",
                 "--resolution", "80x60"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "renderer 'gl' needs OpenGL" in err[0]
    assert not (tmp_path / "cap").exists()


def test_normals_from_depth_are_exact_on_a_tilted_plane():
    spec = KinectSpec.from_intrinsics(64, 48, 60.0, 52.0, 30.2, 25.7)   # non-square pixels
    normal = np.array([0.3, -0.5, 0.8])
    normal /= np.linalg.norm(normal)
    # plane n . p = -2 in front of the sensor (n . 0 = 0 > -2: n points towards the sensor);
    # the depth d of pixel ray r solves n . (d r) = -2
    rays = spec.pixel_rays()
    depth = (-2.0 / (rays @ normal)).astype(np.float32)
    depth[10:14, 20:30] = 0.0                             # a hole: its rims still work
    normals = normals_from_depth(depth, spec)
    valid = depth > 0
    np.testing.assert_allclose(normals[valid], np.broadcast_to(normal, normals[valid].shape),
                               atol=2e-4)
    assert np.all(normals[~valid] == 0)
    with pytest.raises(ValueError, match="depth must have shape"):
        normals_from_depth(depth[:-1], spec)


# --------------------------------------------------------------------------------------------
# With a GL context: the same sensor as the ray cast


@needs_gl
def test_depth_within_1mm_of_the_ray_cast_off_surface_boundaries(classroom):
    scene, spec, ray, gl = classroom
    band_fractions = []
    for pose in scene.trajectory(None).poses[:3]:
        (reference, band), depth = _reference(ray, pose), gl.render(pose)
        assert np.array_equal(reference, ray.render(pose))
        assert depth.dtype == np.float32 and depth.shape == (spec.height, spec.width)
        band_fractions.append(band[reference > 0].mean())
        off = ~band
        assert np.array_equal(reference[off] > 0, depth[off] > 0)
        both = off & (reference > 0)
        assert np.abs(depth[both] - reference[both]).max() <= 1e-3
        # even in the band almost every pixel agrees
        assert np.mean((reference > 0) != (depth > 0)) < 1e-3
    assert max(band_fractions) < 0.03                     # 0.6 to 2 % of the readings


@needs_gl
def test_off_centre_non_square_camera_and_cylinders():
    scene = get_scene("office")                            # a pillar, a bin: cylinders
    spec = KinectSpec.from_intrinsics(160, 120, 150.0, 120.0, 70.3, 66.8, min_range_m=0.35,
                                      max_range_m=8.0)
    ray, gl = DepthRenderer(scene, spec), make_renderer(scene, spec, backend="gl")
    for pose in scene.trajectory(None).poses[:3]:
        (reference, band), depth = _reference(ray, pose), gl.render(pose)
        off = ~band
        assert np.array_equal(reference[off] > 0, depth[off] > 0)
        both = off & (reference > 0)
        assert np.abs(depth[both] - reference[both]).max() <= 1e-3
        visible_ray = ray.projector_visibility(pose, reference)
        visible_gl = gl.projector_visibility(pose, depth)
        assert np.mean(visible_ray == visible_gl) >= 0.99


@needs_gl
def test_normals_agree_with_the_ray_cast_on_planes(classroom):
    scene, spec, ray, gl = classroom
    pose = scene.trajectory(None).poses[0]               # boxes, walls, floor: all planar
    reference, ref_normals = ray.render_with_normals(pose)
    depth, normals = gl.render_with_normals(pose)
    assert normals.dtype == np.float64 and normals.shape == (spec.height, spec.width, 3)
    assert np.all(normals[depth == 0] == 0)
    np.testing.assert_allclose(np.linalg.norm(normals[depth > 0], axis=-1), 1.0, atol=1e-6)
    both = (reference > 0) & (depth > 0)
    angle = _angle_deg(normals[both], ref_normals[both])
    assert np.median(angle) < 0.01
    assert np.mean(angle < 0.1) > 0.99                    # the rest: one-pixel creases
    off = both & ~_reference(ray, pose)[1]
    assert np.mean(_angle_deg(normals[off], ref_normals[off]) < 0.1) > 0.995


@needs_gl
def test_projector_visibility_agrees_with_the_ray_cast(classroom):
    scene, _, ray, gl = classroom
    for pose in scene.trajectory(None).poses[:3]:
        reference, depth = ray.render(pose), gl.render(pose)
        visible_ray = ray.projector_visibility(pose, reference)
        visible_gl = gl.projector_visibility(pose, depth)
        assert visible_gl.dtype == bool and not visible_gl[depth == 0].any()
        assert np.mean(visible_ray == visible_gl) >= 0.99
        assert (~visible_ray & (reference > 0)).any()    # there is a shadow to agree on


@needs_gl
def test_shadow_band_beside_a_box_matches_the_baseline_geometry():
    box = BoxObstacle("crate", center=(0.5, 0.0), size=(0.2, 0.6), height_m=1.6)
    gl = make_renderer(Scene("shadow-test", SQUARE, obstacles=(box,)), KINECT_V1, backend="gl")
    depth = gl.render(BOX_POSE)
    visible = gl.projector_visibility(BOX_POSE, depth)
    expected = KINECT_V1.fx * KINECT_V1.baseline_m * (1.0 / Z_FRONT - 1.0 / Z_BACK)
    box_cols = np.flatnonzero(np.abs(depth[240] - Z_FRONT) < 1e-3)
    left, right = box_cols.min(), box_cols.max()
    for v in range(200, 280, 10):
        shadow = np.flatnonzero((depth[v] > 0) & ~visible[v])
        assert shadow.size and np.all(np.diff(shadow) == 1)
        assert shadow.max() == left - 1
        assert abs(shadow.size - expected) <= 2
        np.testing.assert_allclose(depth[v, shadow], Z_BACK, atol=1e-3)
    assert np.all(visible[200:280, right + 1:][depth[200:280, right + 1:] > 0])
    # and the kinect noise leaves the band empty
    noisy = gl.render_noisy(BOX_POSE, KinectNoise(), 0)
    widths = np.sum(noisy[200:280, left - 30:left - 1] == 0, axis=1)
    assert abs(np.median(widths) - expected) <= 2


@needs_gl
def test_noisy_gl_depth_is_reproducible_and_close_to_the_ray_cast(classroom):
    scene, _, ray, gl = classroom
    pose = scene.trajectory(None).poses[1]
    first = gl.render_noisy(pose, KinectNoise(), 7)
    assert np.array_equal(first, gl.render_noisy(pose, KinectNoise(), 7))
    reference = ray.render_noisy(pose, KinectNoise(), 7)
    # the same draws: readings agree almost everywhere, and where both read, to the
    # quantisation step (the ideal depths differ by micrometres)
    assert np.mean((first > 0) == (reference > 0)) > 0.99
    both = (first > 0) & (reference > 0)
    assert np.median(np.abs(first[both] - reference[both])) == 0.0


@needs_gl
def test_bad_input_and_close():
    gl = make_renderer(Scene("empty", SQUARE), KINECT_V1.with_resolution(80, 60), backend="gl")
    # any tilt short of straight up or down is a hand-held pose (issue 18); beyond is refused
    with pytest.raises(ValueError, match=r"pose.tilt_deg must be within \+-89"):
        gl.render(Pose(0.0, 0.0, tilt_deg=95.0))
    with pytest.raises(ValueError, match="depth must have shape"):
        gl.projector_visibility(BOX_POSE, np.ones((60, 81)))
    depth = gl.render(BOX_POSE)
    assert np.array_equal(gl.projector_visibility(BOX_POSE, depth), depth > 0)
    assert not gl.projector_visibility(BOX_POSE, np.zeros_like(depth)).any()
    gl.close()
    with pytest.raises(RuntimeError, match="closed"):
        gl.render(BOX_POSE)
    assert math.isfinite(float(depth.max()))


@needs_gl
def test_capture_with_the_gl_renderer_records_it(tmp_path):
    import json

    from kinect_model.noise import NoNoise
    from kinect_model.ply import read_ply
    from sim.capture import write_capture

    scene = get_scene("corner")
    spec = KINECT_V1.with_resolution(160, 120)
    summary = write_capture(scene, tmp_path / "gl", spec=spec, noise=NoNoise(), renderer="gl")
    reference = write_capture(scene, tmp_path / "ray", spec=spec, noise=NoNoise())
    manifest = json.loads((tmp_path / "gl" / "capture.json").read_text())
    assert manifest["renderer"] == "gl"
    assert summary.n_frames == reference.n_frames
    # the same grid mesh up to a few triangles at depth edges
    for gl_faces, ray_faces in zip(summary.n_faces, reference.n_faces):
        assert abs(gl_faces - ray_faces) <= 0.01 * ray_faces
    vertices = read_ply(tmp_path / "gl" / manifest["frames"][0]["file"]).vertices
    assert len(vertices) == summary.n_vertices[0]

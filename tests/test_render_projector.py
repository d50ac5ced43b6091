"""The projector's second ray cast: the shadow band beside a box, against f b (1/z1 - 1/z2)."""

from __future__ import annotations

import numpy as np
import pytest

from kinect_model.noise import GaussianNoise, KinectNoise, NoNoise
from kinect_model.spec import KINECT_V1
from scenes.model import BoxObstacle, Pose, Scene
from sim.render import DepthRenderer

SQUARE = ((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0))
POSE = Pose(-1.0, 0.0, yaw_deg=0.0, height_m=1.0)      # looks along +x at the wall x = 2
Z_FRONT, Z_BACK = 1.4, 3.0                              # box face at x = 0.4, wall at x = 2
ROWS = slice(200, 280)                                  # rows that see the box's face


@pytest.fixture(scope="module")
def box_scene():
    box = BoxObstacle("crate", center=(0.5, 0.0), size=(0.2, 0.6), height_m=1.6)
    renderer = DepthRenderer(Scene("shadow-test", SQUARE, obstacles=(box,)), KINECT_V1)
    depth, normals = renderer.render_with_normals(POSE)
    return renderer, depth, normals


def _expected_width_px() -> float:
    return KINECT_V1.fx * KINECT_V1.baseline_m * (1.0 / Z_FRONT - 1.0 / Z_BACK)


def test_shadow_band_width_matches_the_baseline_geometry(box_scene):
    renderer, depth, _ = box_scene
    visible = renderer.projector_visibility(POSE, depth)
    np.testing.assert_allclose(depth[ROWS, 320], Z_FRONT, atol=1e-3)
    box_cols = np.flatnonzero(np.abs(depth[240] - Z_FRONT) < 1e-3)
    left, right = box_cols.min(), box_cols.max()
    for v in range(ROWS.start, ROWS.stop, 10):
        shadow = np.flatnonzero((depth[v] > 0) & ~visible[v])
        # one run, on the wall just left of the box (the projector is to the camera's right)
        assert shadow.size and np.all(np.diff(shadow) == 1)
        assert shadow.max() == left - 1
        assert abs(shadow.size - _expected_width_px()) <= 2
        np.testing.assert_allclose(depth[v, shadow], Z_BACK, atol=1e-3)
    assert np.all(visible[ROWS, right + 1:][depth[ROWS, right + 1:] > 0])


def test_kinect_noise_leaves_the_band_empty(box_scene):
    renderer, depth, _ = box_scene
    noisy = renderer.render_noisy(POSE, KinectNoise(), 0)
    box_cols = np.flatnonzero(np.abs(depth[240] - Z_FRONT) < 1e-3)
    window = noisy[ROWS, box_cols.min() - 30:box_cols.min() - 1]
    widths = np.sum(window == 0, axis=1)
    assert abs(np.median(widths) - _expected_width_px()) <= 2


def test_visibility_without_occluders_and_bad_input():
    renderer = DepthRenderer(Scene("empty", SQUARE), KINECT_V1)
    depth = renderer.render(POSE)
    visible = renderer.projector_visibility(POSE, depth)
    assert np.array_equal(visible, depth > 0)
    with pytest.raises(ValueError, match=r"depth must have shape \(480, 640\)"):
        renderer.projector_visibility(POSE, depth[:10])


def test_render_noisy_renders_only_what_the_model_needs(box_scene):
    renderer, depth, _ = box_scene
    np.testing.assert_array_equal(renderer.render_noisy(POSE, NoNoise()), depth)
    a = renderer.render_noisy(POSE, GaussianNoise(0.01), 5)
    b = renderer.render_noisy(POSE, GaussianNoise(0.01), 5)
    assert a.tobytes() == b.tobytes()
    k1 = renderer.render_noisy(POSE, KinectNoise(), 9)
    k2 = renderer.render_noisy(POSE, KinectNoise(), 9)
    assert k1.tobytes() == k2.tobytes() and k1.dtype == np.float32


# ---------------------------------------------------- readings lit without a projector ray

def _full_cast_visibility(renderer, pose, depth, monkeypatch):
    """The projector's visibility with a ray for every reading (the clear test switched off)."""
    from sim.render import RayCaster

    with monkeypatch.context() as patch:
        patch.setattr(RayCaster, "_clear_of_geoms", lambda self, *args: None)
        return renderer.projector_visibility(pose, depth)


def test_readings_lit_without_a_ray_are_the_cast_s_answer(monkeypatch):
    from scenes.model import CylinderObstacle, PolygonObstacle
    from sim.render import HandheldPose

    obstacles = (
        BoxObstacle("crate", center=(0.5, 0.0), size=(0.2, 0.6), height_m=1.6, yaw_deg=30.0),
        CylinderObstacle("bin", center=(0.8, 1.0), radius_m=0.25, height_m=0.9),
        PolygonObstacle("l_desk", vertices=((0.9, -1.6), (1.8, -1.6), (1.8, -0.6), (1.5, -0.6),
                                            (1.5, -1.3), (0.9, -1.3)), height_m=0.75),
    )
    renderer = DepthRenderer(Scene("clear-test", SQUARE, obstacles=obstacles), KINECT_V1)
    c, s = np.sqrt(3.0) / 2.0, 0.5                  # looking along +x, 60 and 30 degrees down
    down_60 = np.array([[0.0, c, -s], [-1.0, 0.0, 0.0], [0.0, s, c]])
    down_30 = np.array([[0.0, s, -c], [-1.0, 0.0, 0.0], [0.0, c, s]])
    poses = [POSE, Pose(-1.5, -0.5, yaw_deg=20.0, height_m=0.5, tilt_deg=-20.0),
             HandheldPose([-1.2, 0.3, 2.0], down_60),
             HandheldPose([-0.45, 0.05, 1.0], down_30)]        # the crate 0.85 m ahead
    cleared = []
    for pose in poses:
        depth = renderer.render(pose)
        visible = renderer.projector_visibility(pose, depth)
        assert np.array_equal(visible, _full_cast_visibility(renderer, pose, depth, monkeypatch))
        rotation = pose.camera_to_world()
        clear = renderer._caster._clear_of_geoms(
            pose, rotation, pose.position + rotation[:, 0] * KINECT_V1.baseline_m, depth)
        assert clear is None or not np.any(clear & (depth > 0) & ~visible)
        assert np.any(depth > 0)
        cleared.append(0.0 if clear is None else float(clear[depth > 0].mean()))
    # the test is not vacuous: many readings need no ray, and the first pose has shadows
    assert min(cleared) > 0.3
    assert np.any((renderer.render(POSE) > 0) & ~renderer.projector_visibility(
        POSE, renderer.render(POSE)))


def test_a_changed_depth_image_is_tested_as_given(box_scene, monkeypatch):
    # the clear test reads the depth it is given, not the last cast's: a wall reading moved in
    # front of the box's face is shadowed by nothing, one moved behind the wall is behind it
    renderer, depth, _ = box_scene
    changed = depth.copy()
    changed[240, 100:120] = 2.5                       # on the wall's side of the box, nearer
    changed[240, 500:520] *= 1.3                      # beyond the wall
    visible = renderer.projector_visibility(POSE, changed)
    assert np.array_equal(visible, _full_cast_visibility(renderer, POSE, changed, monkeypatch))

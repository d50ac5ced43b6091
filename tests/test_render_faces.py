"""The depth camera's exact faces give mj_multiRay's readings bit for bit (issue 18).

:class:`sim.envs.raycast.FaceCaster` serves :class:`sim.render.DepthRenderer` for scenes made of
boxes, planes and cylinders (the rays near a mesh cast by ``mj_multiRay``); it must give the same
float32 depth, the same normals and the same hit geoms as :class:`sim.render.RayCaster`
(``mujoco.mj_multiRay``), so captures keep their bytes. A sensor inside a box, and a frame mostly
under a mesh, are cast by ``mj_multiRay`` alone.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import shapely
from scipy.spatial.transform import Rotation

from kinect_model.spec import KINECT_V1
from scenes.builtin import get_scene
from scenes.ground_truth import free_floor
from scenes.io import scene_from_dict
from scenes.model import Pose
from sim.render import DepthRenderer, HandheldPose


def _random_poses(scene, n, seed):
    """Poses over the scene's free floor: half on the motor (yaw, tilt), half hand-held (any
    tilt and a roll), 0.2-2 m high."""
    floor = free_floor(scene)
    x0, y0, x1, y1 = floor.bounds
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
        if not shapely.contains_xy(floor, x, y):
            continue
        if len(poses) % 2:
            poses.append(Pose(x, y, float(rng.uniform(-180, 180)), float(rng.uniform(0.2, 2.0)),
                              float(rng.uniform(-27, 27))))
        else:
            turn = rng.uniform([-180, -40, -60], [180, 40, 10])
            rotation = Rotation.from_euler("zyx", turn, degrees=True).as_matrix()
            poses.append(HandheldPose([x, y, rng.uniform(0.2, 2.0)], rotation))
    return poses


def _assert_same_readings(renderer, poses, *, fallbacks_allowed=0):
    """The faces' readings (or, where they decline a frame, the renderer's) are
    mj_multiRay's; returns how many readings were compared."""
    readings = fallbacks = 0
    for pose in poses:
        want = renderer._caster.cast(pose, with_normals=True)     # mj_multiRay
        got = renderer._faces.cast(pose, with_normals=True)
        if got is None:
            fallbacks += 1
            got = (*renderer.render_with_normals(pose), want[2])
        for name, a, b in zip(("depth", "normals", "geomid"), got, want):
            assert a.dtype == b.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        np.testing.assert_array_equal(renderer.render(pose), want[0])     # without normals
        readings += int(np.count_nonzero(want[0]))
    assert fallbacks <= fallbacks_allowed
    return readings


@pytest.mark.parametrize("scene_name", ["classroom", "corridor", "two_rooms", "procedural:3",
                                        "apartment:2"])
def test_faces_give_mj_multirays_readings_from_random_poses(scene_name):
    spec = KINECT_V1.with_resolution(160, 120)
    renderer = DepthRenderer(get_scene(scene_name), spec, workers=1)
    assert renderer._faces is not None
    readings = _assert_same_readings(renderer, _random_poses(renderer.scene, 6, seed=3))
    assert readings > 6 * 160 * 120 * 0.3


def test_faces_give_mj_multirays_readings_on_the_capture_frames():
    # full size: the corridor's walk has wall pieces in one plane (its rays cast by
    # mj_multiRay) and a cylinder; the classroom is the sensor bench's scene
    for name, frames in (("corridor", (3, 5, 8)), ("classroom", (0, 2))):
        scene = get_scene(name)
        renderer = DepthRenderer(scene, KINECT_V1, workers=1)
        poses = scene.trajectory(None).poses
        _assert_same_readings(renderer, [poses[k] for k in frames])


def test_a_frontal_wall_has_its_distance_everywhere_and_faces_the_camera():
    # 4 x 4 m room; 2 m from the wall x = 4, level, facing +x: the wall fills the image
    scene = get_scene("corner")
    renderer = DepthRenderer(scene, KINECT_V1, workers=1)
    depth, normals = renderer.render_with_normals(Pose(2.0, 2.0, 0.0, 1.25, 0.0))
    np.testing.assert_allclose(depth, 2.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(normals, np.broadcast_to([0.0, 0.0, 1.0], normals.shape),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("scene_name", ["office", "l_room"])
def test_the_rays_near_a_mesh_are_mj_multirays(scene_name):
    # an L-desk / a triangular prism (polygon obstacles: meshes); the rays of their boxes'
    # rectangles are cast by mj_multiRay, the rest by faces
    spec = KINECT_V1.with_resolution(160, 120)
    scene = get_scene(scene_name)
    renderer = DepthRenderer(scene, spec, workers=1)
    assert int(mujoco.mjtGeom.mjGEOM_MESH) in set(renderer.model.geom_type.tolist())
    assert renderer._faces is not None
    poses = list(scene.trajectory(None).poses) + _random_poses(scene, 6, seed=5)
    # a frame with more than half the image under the mesh's box is cast by mj_multiRay alone
    _assert_same_readings(renderer, poses, fallbacks_allowed=len(poses) // 2)


def test_a_frame_mostly_under_a_mesh_is_cast_by_mj_multiray():
    # an outline opening: the floor is a slab mesh under the whole image
    data = {"name": "open-room", "outline": [[0, 0], [4, 0], [4, 4], [0, 4]],
            "outline_openings": [{"edge": 1, "offset_m": 1.5, "width_m": 1.0,
                                  "height_m": 2.0}],
            "wall_height_m": 2.5, "wall_thickness_m": 0.1, "obstacles": [],
            "trajectories": [{"name": "t", "poses": [
                {"x": 1.0, "y": 2.0, "yaw_deg": 0.0, "height_m": 1.0, "tilt_deg": -20.0}]}]}
    scene = scene_from_dict(data)
    spec = KINECT_V1.with_resolution(80, 60)
    renderer = DepthRenderer(scene, spec, workers=1)
    pose = scene.trajectory(None).poses[0]
    assert renderer._faces is not None and renderer._faces.cast(pose) is None
    np.testing.assert_array_equal(renderer.render(pose), renderer._caster.cast(pose)[0])


def test_a_sensor_inside_a_box_is_cast_by_mj_multiray():
    data = {"name": "box-room", "outline": [[0, 0], [4, 0], [4, 4], [0, 4]],
            "wall_height_m": 2.5, "wall_thickness_m": 0.1,
            "obstacles": [{"type": "box", "name": "crate", "center": [2.0, 2.0],
                           "size": [1.0, 1.0], "height_m": 1.0}],
            "trajectories": [{"name": "t", "poses": [
                {"x": 1.0, "y": 1.0, "yaw_deg": 0.0, "height_m": 0.5, "tilt_deg": 0.0}]}]}
    scene = scene_from_dict(data)
    spec = KINECT_V1.with_resolution(80, 60)
    renderer = DepthRenderer(scene, spec, workers=1)
    inside = HandheldPose([2.0, 2.0, 0.5], np.eye(3))
    assert renderer._faces.cast(inside) is None
    depth, normals = renderer.render_with_normals(inside)
    want_depth, want_normals, _ = renderer._caster.cast(inside, with_normals=True)
    np.testing.assert_array_equal(depth, want_depth)
    np.testing.assert_array_equal(normals, want_normals)


@pytest.mark.parametrize("scene_name", ["classroom", "two_rooms", "office"])
def test_the_projectors_clear_test_gives_the_cast_of_every_ray(scene_name, monkeypatch):
    # readings proven lit (outside every geom's shadow window, or behind a separating face)
    # are not cast; the answer must be that of casting every reading's projector ray
    from sim.render import RayCaster

    spec = KINECT_V1.with_resolution(160, 120)
    scene = get_scene(scene_name)
    renderer = DepthRenderer(scene, spec, workers=1)
    poses = list(scene.trajectory(None).poses[:4]) + _random_poses(scene, 6, seed=11)
    frames = [(pose, renderer.render(pose)) for pose in poses]
    got = [renderer.projector_visibility(pose, depth) for pose, depth in frames]
    proven = readings = 0
    for pose, depth in frames:
        rotation = pose.camera_to_world()
        projector = pose.position + rotation[:, 0] * spec.baseline_m
        clear = renderer._caster._clear_of_geoms(pose, rotation, projector, depth)
        if clear is not None:
            proven += int(np.count_nonzero(clear & (depth > 0)))
        readings += int(np.count_nonzero(depth > 0))
    monkeypatch.setattr(RayCaster, "_clear_of_geoms", lambda *args, **kwargs: None)
    want = [renderer.projector_visibility(pose, depth) for pose, depth in frames]
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    assert sum(int(np.count_nonzero(~b & (d > 0))) for b, (_, d) in zip(want, frames)) > 0
    assert proven > 0.7 * readings           # most readings need no ray

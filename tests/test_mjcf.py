"""The MuJoCo model of a scene (sim/mjcf.py): every solid type, placed where the plan says."""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from shapely.geometry import Polygon

from scenes.builtin import get_scene, list_scenes
from scenes.model import (
    BoxObstacle,
    CylinderObstacle,
    InteriorWall,
    PolygonObstacle,
    Scene,
    WallOpening,
)
from sim.mjcf import prism_mesh, scene_to_mjcf

SQUARE = ((-4.0, -4.0), (4.0, -4.0), (4.0, 4.0), (-4.0, 4.0))
C_SHAPE = ((2, -1), (4, -1), (4, 1), (2, 1), (2, 0.5), (3, 0.5), (3, -0.5), (2, -0.5))


def _model(scene: Scene) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _ray(model, data, start, direction) -> tuple[str | None, float]:
    geomid = np.zeros(1, dtype=np.int32)
    direction = np.asarray(direction, dtype=float)
    dist = mujoco.mj_ray(model, data, np.asarray(start, dtype=float),
                         direction / np.linalg.norm(direction), None, 1, -1, geomid)
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0])) \
        if geomid[0] >= 0 else None
    return name, dist


@pytest.mark.parametrize("name", list_scenes() + ["procedural:2"])
def test_every_scene_compiles_with_one_geom_per_solid(name):
    scene = get_scene(name)
    model, _ = _model(scene)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)]
    assert names[0] == "floor"
    assert sum(n.startswith("wall_") for n in names) == len(scene.outline)
    assert sum(n.startswith("obstacle_") for n in names) == len(scene.obstacles)
    pieces = sum(sum(1 for _ in w.openings) for w in scene.walls)
    assert sum(n.startswith("inner_") for n in names) >= len(scene.walls) + pieces - 1
    assert model.nbody == 1                                  # everything static


def test_geom_types_follow_the_obstacle_types():
    scene = Scene("t", SQUARE, 2.5, obstacles=(
        BoxObstacle("b", (1.0, 1.0), (0.4, 0.4), 0.5),
        CylinderObstacle("c", (-1.0, 1.0), 0.3, 1.0),
        PolygonObstacle("p", C_SHAPE, 0.5)))
    root = ET.fromstring(scene_to_mjcf(scene))
    types = {g.get("name"): g.get("type") for g in root.iter("geom")}
    assert types["obstacle_0"] == "box" and types["obstacle_1"] == "cylinder"
    assert types["obstacle_2"] == "mesh"
    assert [m.get("name") for m in root.iter("mesh")] == ["obstacle_2_mesh"]


def test_rays_meet_cylinders_and_non_convex_meshes_where_the_plan_puts_them():
    scene = Scene("t", SQUARE, 2.5, obstacles=(CylinderObstacle("c", (-2.0, 0.0), 0.3, 1.0),
                                               PolygonObstacle("p", C_SHAPE, 0.5)))
    model, data = _model(scene)
    # the cylinder's side faces a ray along -x at x = -2 + 0.3
    assert _ray(model, data, (0.0, 0.0, 0.5), (-1, 0, 0)) == ("obstacle_0", pytest.approx(1.7))
    # into the C's notch along +x at y = 0: its back wall is at x = 3 (not the hull at x = 2)
    name, dist = _ray(model, data, (0.0, 0.0, 0.25), (1, 0, 0))
    assert name == "obstacle_1" and dist == pytest.approx(3.0, abs=1e-6)
    # above the C the ray goes on to the outline wall at x = 4
    assert _ray(model, data, (0.0, 0.0, 0.75), (1, 0, 0)) == ("wall_1", pytest.approx(4.0))
    # straight down into the notch: the floor
    assert _ray(model, data, (2.5, 0.0, 2.0), (0, 0, -1)) == ("floor", pytest.approx(2.0))
    assert _ray(model, data, (3.5, 0.0, 2.0), (0, 0, -1))[1] == pytest.approx(1.5, abs=1e-6)


def test_interior_wall_has_a_door_gap_and_a_lintel():
    wall = InteriorWall("w", (0.0, -4.0), (0.0, 4.0), 0.1, 2.5, (WallOpening(3.5, 1.0, 2.0),))
    model, data = _model(Scene("t", SQUARE, 2.5, walls=(wall,)))
    # through the door (|y| < 0.5) below 2 m: on to the far outline wall; above: the lintel
    assert _ray(model, data, (-2.0, 0.0, 1.0), (1, 0, 0)) == ("wall_1", pytest.approx(6.0))
    assert _ray(model, data, (-2.0, 0.0, 2.2), (1, 0, 0)) == ("inner_0_1", pytest.approx(1.95))
    assert _ray(model, data, (-2.0, 1.0, 1.0), (1, 0, 0)) == ("inner_0_2", pytest.approx(1.95))
    assert _ray(model, data, (-2.0, -1.0, 1.0), (1, 0, 0)) == ("inner_0_0", pytest.approx(1.95))


@pytest.mark.parametrize("vertices", [C_SHAPE, ((0, 0), (1, 0), (0, 1)),
                                      ((0, 0), (0, 1), (1, 1), (1, 0))])   # clockwise too
def test_prism_mesh_is_closed_and_faces_outwards(vertices):
    footprint = Polygon(vertices)
    points, faces = prism_mesh(footprint, 0.8)
    assert points.shape == (2 * len(vertices), 3)
    # closed and outward: the divergence theorem gives the volume with the right sign
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    assert volume == pytest.approx(footprint.area * 0.8)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)                              # every edge shared by two faces


def test_mjcf_refuses_bad_obstacles():
    with pytest.raises(ValueError, match=r"scene\.obstacles\[0\] \('c'\) must have a positive "
                                         r"radius_m, got 0"):
        scene_to_mjcf(Scene("t", SQUARE, 2.5, obstacles=(CylinderObstacle("c", (0, 0), 0, 1),)))
    with pytest.raises(TypeError, match=r"scene\.obstacles\[0\] must be a BoxObstacle"):
        scene_to_mjcf(Scene("t", SQUARE, 2.5, obstacles=("box",)))


@pytest.mark.parametrize("name, digest", [
    ("corner-v1", "9939452e89a28abdef4850c60e0b9c72e6a0785a30ed931374782d8ddf2deb0d"),
    ("classroom-v1", "3a58c1642b414b45dfa482aa20de49bdd4d5af499e67350b554560b35c8926bb"),
])
def test_thesis_scene_models_are_unchanged(name, digest):
    # the wall boxes moved to scenes.geometry; the MJCF of the walking skeleton's scenes must
    # be what it was, byte for byte
    xml = scene_to_mjcf(get_scene(name))
    assert hashlib.sha256(xml.encode()).hexdigest() == digest

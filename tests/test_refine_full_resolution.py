"""The decimated floor carried back to the full-resolution mesh (issue 19,
``mapping.region_growing.refine_to_full_resolution``)."""

from __future__ import annotations

import numpy as np
import pytest

from mapping.params import RULE_PARAMS, PipelineParams, RegionGrowingParams
from mapping.region_growing import refine_to_full_resolution

#: The floor lies this far below the sensor (camera frame: y up, points in front at z < 0).
HEIGHT_M = 1.0
#: Floor plane ``[A, B, C, D]``, normal towards the sensor: ``y + 1 = 0``.
FLOOR = np.array([0.0, 1.0, 0.0, HEIGHT_M])


def grid_mesh(xs: np.ndarray, ds: np.ndarray, surface) -> tuple[np.ndarray, np.ndarray]:
    """A grid of vertices ``surface(x, d)`` (d: distance ahead), two triangles per cell."""
    x, d = np.meshgrid(xs, ds, indexing="xy")
    vertices = surface(x.ravel(), d.ravel())
    cols = len(xs)
    r, c = np.meshgrid(np.arange(len(ds) - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, cc, dd = a + 1, a + cols, a + cols + 1
    faces = np.concatenate([np.column_stack([a, cc, b]), np.column_stack([b, cc, dd])])
    return vertices, faces.astype(np.int64)


def floor_with_wall(x, d, wall_at=2.0):
    """The floor up to ``wall_at`` metres ahead, then a wall rising at that distance (the
    grid's distance beyond it goes up the wall)."""
    ahead = np.minimum(d, wall_at)
    up = np.maximum(d - wall_at, 0.0)
    return np.column_stack([x, -HEIGHT_M + up, -ahead])


def floor_with_sill(x, d, sill=(1.50, 1.60), sill_height=0.02):
    """A flat floor with a 2 cm sill across it between ``sill`` metres ahead."""
    y = np.where((d >= sill[0]) & (d <= sill[1]), -HEIGHT_M + sill_height, -HEIGHT_M)
    return np.column_stack([x, y, -d])


def coarse_floor(d_from: float, d_to: float, step: float = 0.1):
    """A 'decimated' floor: 10 cm triangles of the flat floor from ``d_from`` to ``d_to``."""
    xs = np.arange(-0.5, 0.5 + 1e-9, step)
    ds = np.arange(d_from, d_to + 1e-9, step)
    vertices, faces = grid_mesh(xs, ds, lambda x, d: np.column_stack(
        [x, np.full_like(x, -HEIGHT_M), -d]))
    return vertices, faces, np.arange(len(faces))


def distance_ahead(vertices, faces, added):
    return -vertices[faces[added]].mean(axis=1)[:, 2]


def test_refined_floor_reaches_the_wall_the_decimated_floor_stops_short_of():
    xs = np.arange(-0.5, 0.5 + 1e-9, 0.01)
    ds = np.arange(1.0, 2.3 + 1e-9, 0.01)
    vertices, faces = grid_mesh(xs, ds, floor_with_wall)
    coarse_v, coarse_f, region = coarse_floor(1.0, 1.9)   # stops 10 cm short of the wall
    added = refine_to_full_resolution(vertices, faces, coarse_v, coarse_f, region, FLOOR,
                                      RegionGrowingParams(refine_raised_margin_m=0.0))
    # with the default 2.5 cm margin the corners stop 2.5 cm short of the wall's foot
    margin = refine_to_full_resolution(vertices, faces, coarse_v, coarse_f, region, FLOOR,
                                       RegionGrowingParams())
    assert RegionGrowingParams().refine_raised_margin_m == 0.025
    assert (-vertices[faces[margin]][:, :, 2]).max() == pytest.approx(1.97)   # 1 cm grid
    centroids = vertices[faces[added]].mean(axis=1)
    ahead = -centroids[:, 2]
    # the floor now reaches the wall's foot at 2.0 m within 2 cm, along the whole width
    assert ahead.max() > 1.98
    near_wall = ahead > 1.97
    assert np.ptp(centroids[near_wall, 0]) > 0.95
    # and does not climb it: no added face's centroid more than 1 cm above the floor
    assert (centroids[:, 1] + HEIGHT_M).max() < 0.01
    # nothing of the floor the coarse one covers is added again
    assert ahead.min() >= 1.9 - 0.011


def test_two_centimetre_sill_stays_out_of_the_refined_floor():
    xs = np.arange(-0.5, 0.5 + 1e-9, 0.01)
    ds = np.arange(1.0, 1.8 + 1e-9, 0.01)
    vertices, faces = grid_mesh(xs, ds, floor_with_sill)
    coarse_v, coarse_f, region = coarse_floor(1.0, 1.45)  # stops 5 cm before the sill
    added = refine_to_full_resolution(vertices, faces, coarse_v, coarse_f, region, FLOOR,
                                      RegionGrowingParams())
    centroids = vertices[faces[added]].mean(axis=1)
    height = centroids[:, 1] + HEIGHT_M
    ahead = -centroids[:, 2]
    # the floor up to the sill is added (1.45 m -> its foot at 1.50 m, the crease guard
    # leaving the last centimetre or two) ...
    assert ahead.max() < 1.50
    assert np.count_nonzero(ahead > 1.46) > 100
    # ... and nothing of the sill's top or sides
    assert height.max() < 0.005


def test_no_grown_floor_adds_nothing_and_options_are_checked():
    vertices, faces, _ = coarse_floor(1.0, 1.5)
    assert len(refine_to_full_resolution(vertices, faces, vertices, faces,
                                         np.zeros(0, dtype=np.int64), FLOOR)) == 0
    with pytest.raises(ValueError, match="refine_full_resolution"):
        RegionGrowingParams(refine_full_resolution=1)
    with pytest.raises(ValueError, match="refine_cell_m"):
        RegionGrowingParams(refine_cell_m=0.0)


def test_floorbench_rules_refine_and_thesis_rules_keep_the_refinement_off():
    assert RegionGrowingParams().refine_full_resolution is True
    floorbench = PipelineParams.from_dict(RULE_PARAMS["floorbench"])
    assert floorbench.region_growing.refine_full_resolution is True
    thesis = PipelineParams.from_dict(RULE_PARAMS["thesis"])
    assert thesis.region_growing.refine_full_resolution is False


def floor_with_pushed_wall_foot(x, d, wall_at=2.0, pushed=0.015, foot=0.01):
    """``floor_with_wall``, but the wall's lowest ``foot`` metres lie ``pushed`` behind its face
    (depth noise at a wall's foot, issue 19): floor-high points a noise's width behind it."""
    ahead = np.minimum(d, wall_at)
    up = np.maximum(d - wall_at, 0.0)
    ahead = np.where((up > 0) & (up <= foot), wall_at + pushed, ahead)
    return np.column_stack([x, -HEIGHT_M + up, -ahead])


def test_raised_margin_keeps_the_refined_floor_off_a_wall_foot_pushed_behind_the_wall():
    xs = np.arange(-0.5, 0.5 + 1e-9, 0.01)
    ds = np.arange(1.0, 2.3 + 1e-9, 0.01)
    vertices, faces = grid_mesh(xs, ds, floor_with_pushed_wall_foot)
    coarse_v, coarse_f, region = coarse_floor(1.0, 1.9)
    # the band at 2 m: 3 mm + 4 mm/m^2 * 4 m^2 = 1.9 cm; the pushed foot (0-1 cm up) is in it
    plain = refine_to_full_resolution(vertices, faces, coarse_v, coarse_f, region, FLOOR,
                                      RegionGrowingParams(refine_raised_margin_m=0.0))
    assert (-vertices[faces[plain]][:, :, 2]).max() == pytest.approx(2.015)   # behind the wall
    margin = RegionGrowingParams(refine_raised_margin_m=0.015)
    kept = refine_to_full_resolution(vertices, faces, coarse_v, coarse_f, region, FLOOR, margin)
    ahead = -vertices[faces[kept]][:, :, 2]
    # the wall above the band stands at 2.00 m (1 cm grid): every corner 1.5 cm short of it
    # (the nearest wall vertex is straight ahead: the grids' columns line up)
    assert ahead.max() <= 2.0 - 0.015 + 1e-9
    assert ahead.max() >= 1.98 - 1e-9                     # and the floor still reaches 1.98 m
    assert set(kept) <= set(plain)
    with pytest.raises(ValueError, match="refine_raised_margin_m"):
        RegionGrowingParams(refine_raised_margin_m=-0.01)

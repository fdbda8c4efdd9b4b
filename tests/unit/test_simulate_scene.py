"""Surveyed-point layout and tie candidates (iso/simulate/scene.py); visibility (iso/simulate/visibility.py)."""

import numpy as np
import pytest

from iso.geometry.camera import Camera
from iso.geometry.rotations import R_C2B_NADIR, rot_from_rph_deg, T_NED_ENU
from iso.simulate.scene import SURVEY_INSET, SURVEY_JITTER, BlockArea, survey_layout, tie_candidates_xy
from iso.simulate.visibility import _GridIndex, boundary_pixels, footprint_bounds_xy, measured_pairs

AREA = BlockArea(np.array([100.0, -50.0]), np.array([0.0, 1.0]), np.array([1.0, 0.0]), 2000.0, 900.0)


def _block_coords(xy):
    d = xy - AREA.centre_xy
    return np.column_stack([d @ AREA.along / AREA.half_along_m, d @ AREA.across / AREA.half_across_m])


def test_gcps_go_to_corners_centre_and_edges_first():
    gcp, chk = survey_layout(9, 6, AREA, np.random.default_rng(0))
    st = _block_coords(gcp)
    tol = SURVEY_JITTER + 1e-9
    planned = SURVEY_INSET * np.array([[-1, -1], [1, 1], [-1, 1], [1, -1], [0, 0], [0, -1], [0, 1], [-1, 0], [1, 0]])
    np.testing.assert_allclose(st, planned, atol=tol)
    assert np.all(np.abs(_block_coords(chk)) <= 1.0)


def test_check_points_fill_the_gaps_between_gcps():
    gcp, chk = survey_layout(5, 4, AREA, np.random.default_rng(1))
    scale = np.array([AREA.half_along_m, AREA.half_across_m])
    st_g, st_c = _block_coords(gcp) * scale, _block_coords(chk) * scale
    nearest_gcp = np.min(np.linalg.norm(st_c[:, None] - st_g[None], axis=2), axis=1)
    # With GCPs at corners and centre, the largest gaps are the edge middles: about half a side away.
    assert np.all(nearest_gcp > 0.5 * AREA.half_across_m)


def test_production_layout_without_gcps_starts_with_the_corners():
    gcp, chk = survey_layout(0, 5, AREA, np.random.default_rng(2))
    assert gcp.shape == (0, 2)
    np.testing.assert_allclose(np.abs(_block_coords(chk)[:4]), SURVEY_INSET, atol=SURVEY_JITTER + 1e-9)


def test_many_points_spread_over_the_block():
    gcp, chk = survey_layout(12, 12, AREA, np.random.default_rng(3))
    st = _block_coords(np.vstack([gcp, chk]))
    for quadrant in ([1, 1], [1, -1], [-1, 1], [-1, -1]):
        assert np.sum(np.all(st * quadrant > 0, axis=1)) >= 3
    d = np.linalg.norm((st[:, None] - st[None]) * [AREA.half_along_m, AREA.half_across_m], axis=2)
    assert np.min(d[np.triu_indices(len(st), 1)]) > 100.0  # no two points on top of each other


def test_tie_candidates_are_uniform_in_the_box():
    xy = tie_candidates_xy((0.0, 10.0, 100.0, 30.0), 40_000, np.random.default_rng(4))
    assert xy[:, 0].min() >= 0 and xy[:, 0].max() <= 100 and xy[:, 1].min() >= 10 and xy[:, 1].max() <= 30
    counts = np.histogram2d(xy[:, 0], xy[:, 1], bins=4)[0]
    np.testing.assert_allclose(counts, 2500, rtol=0.1)


# ------------------------------------------------------------------------------------------------- visibility
CAMERA = Camera("t", 1000, 800, 1000.0, 499.5, 399.5, k1=-0.05, k2=0.01)


def _nadir_cameras(n=6):
    """Level cameras 1000 m up along the y axis, heading north, nominal mount."""
    R_b2l = T_NED_ENU @ rot_from_rph_deg(np.zeros(n), np.zeros(n), np.zeros(n))
    C = np.column_stack([np.zeros(n), np.arange(n) * 300.0, np.full(n, 1000.0)])
    return R_b2l @ R_C2B_NADIR, C


def test_grid_index_query_matches_brute_force():
    rng = np.random.default_rng(5)
    xy = rng.uniform(-500, 500, (5000, 2))
    index = _GridIndex(xy, 37.0)
    for box in ([-100, -100, 50, 20], [-600, -600, -450, -450], [400, 400, 900, 900], [10, 10, 10.5, 10.5]):
        got = np.sort(index.query(np.array(box, float)))
        inside = np.flatnonzero((xy[:, 0] >= box[0]) & (xy[:, 0] <= box[2])
                                & (xy[:, 1] >= box[1]) & (xy[:, 1] <= box[3]))
        assert set(inside) <= set(got)  # whole cells: a superset, never missing a point
    assert len(index.query(np.array([2000.0, 2000.0, 2100.0, 2100.0]))) == 0


def test_measured_pairs_are_exactly_the_visible_ones():
    R, C = _nadir_cameras()
    rng = np.random.default_rng(6)
    X = np.column_stack([rng.uniform(-800, 800, 4000), rng.uniform(-800, 2300, 4000), rng.uniform(-50, 50, 4000)])
    X[:5, 2] = 1200.0  # above the cameras: behind them
    bounds = footprint_bounds_xy(CAMERA, R, C, -50.0, 50.0)
    img, pts, uv = measured_pairs(CAMERA, R, C, X, bounds, margin_px=10.0)
    # Brute force over every pair.
    expected = []
    for i in range(len(C)):
        uv_all, front = CAMERA.project(R[i], C[i], X)
        ok = front & CAMERA.contains(uv_all, 10.0)
        expected += [(i, j) for j in np.flatnonzero(ok)]
    assert list(zip(img.tolist(), pts.tolist())) == expected
    np.testing.assert_allclose(uv, np.vstack([CAMERA.project(R[i], C[i], X[j])[0] for i, j in expected]), atol=1e-9)
    assert not np.isin(np.arange(5), pts).any()
    assert np.all(np.diff(img) >= 0)


def test_footprint_bounds_hold_the_image_border_on_the_ground():
    R, C = _nadir_cameras(2)
    R = R @ rot_from_rph_deg(3.0, -2.0, 10.0)  # tilted cameras
    bounds = footprint_bounds_xy(CAMERA, R, C, 0.0, 0.0)
    rays = np.stack([CAMERA.ray_l_from_pixel(R[i], boundary_pixels(CAMERA, 20)) for i in range(2)])
    t = -C[:, None, 2] / rays[..., 2]
    ground = C[:, None, :2] + t[..., None] * rays[..., :2]
    assert np.all(ground >= bounds[:, None, :2]) and np.all(ground <= bounds[:, None, 2:])


def test_an_image_looking_at_the_horizon_is_refused():
    from iso.errors import NumericalError

    R, C = _nadir_cameras(1)
    with pytest.raises(NumericalError):
        footprint_bounds_xy(CAMERA, R @ rot_from_rph_deg(85.0, 0.0, 0.0), C, 0.0, 0.0)

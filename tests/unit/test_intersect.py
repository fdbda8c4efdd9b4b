"""Forward intersection (covariance honest against simulated truth), terrain intersection with a DEM and a mesh."""

import numpy as np
import pytest

from iso.geometry.camera import Camera
from iso.georef.dem import DemGrid, dem_normal_l, intersect_dem, read_dem
from iso.errors import InputError, NumericalError
from iso.geometry.frames import LocalFrame
from iso.georef.intersect import Rays, intersect_mesh, intersect_rays, nees, rays_from_pixels, terrain_point_cov
from iso.geometry.rotations import exp_so3, rot_from_opk_deg

#: A terrain intersection must reproduce the analytic surface point to this, metres (the issue's 1 mm).
TERRAIN_ATOL_M = 1e-3
#: Noise-free rays must meet at the true point to this, metres (rounding over 1 km ranges).
EXACT_ATOL_M = 1e-6
#: Monte Carlo trials of the NEES test, and how many standard errors the mean NEES may be from 3.
NEES_TRIALS = 600
NEES_SIGMAS = 3.5
#: 95% quantile of chi2(3).
CHI2_3_95 = 7.8147

CAMERA = Camera("t", 4000, 3000, 3500.0, 1999.5, 1499.5, k1=-0.05, k2=0.01, p1=1e-4)
SIGMA_ROT_RAD = np.radians(0.01)
SIGMA_CENTRE_M = 0.05
COV_SHARED = np.diag([np.radians(0.005)] * 3 + [0.01] * 3) ** 2


def _random_cov(rng, n):
    A = rng.normal(size=(n, 6, 6)) * np.array([SIGMA_ROT_RAD] * 3 + [SIGMA_CENTRE_M] * 3)[None, :, None]
    return A @ np.swapaxes(A, -1, -2) / 6.0


def _scene(rng, k):
    """A ground point and k cameras 1000 m above it, all seeing it."""
    while True:
        X = np.array([rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(-20, 20)])
        C = np.column_stack([rng.uniform(-300, 300, k), rng.uniform(-300, 300, k), 1000 + rng.normal(0, 10, k)])
        R = rot_from_opk_deg(*rng.normal(0, 2, (2, k)), rng.uniform(-180, 180, k))
        uv, front = CAMERA.project(R, C, np.broadcast_to(X, (k, 3)))
        if np.all(front) and np.all(CAMERA.contains(uv)):
            return X, R, C, uv


def _trial(rng, use_cov=True, shared=True):
    k = int(rng.integers(2, 6))
    X, R, C, uv = _scene(rng, k)
    cov_pose = _random_cov(rng, k)
    G = np.zeros((k, 6, 6))
    G[:, :3, :3] = np.eye(3)
    G[:, 3:, 3:] = np.eye(3)
    z = rng.multivariate_normal(np.zeros(6), COV_SHARED) if shared else np.zeros(6)
    e = np.stack([rng.multivariate_normal(np.zeros(6), c) for c in cov_pose]) + G @ z
    # The truth is the estimate perturbed by e (R = R^ Exp(e), C = C^ + dC), so the estimate is:
    R_est = R @ exp_so3(-e[:, :3])
    C_est = C - e[:, 3:]
    uv_meas = uv + rng.normal(0.0, 0.5, uv.shape)
    joint = None
    if use_cov and shared:
        Gs = G.reshape(6 * k, 6)
        joint = Gs @ COV_SHARED @ Gs.T
        for i in range(k):
            joint[6 * i:6 * i + 6, 6 * i:6 * i + 6] += cov_pose[i]
    rays = rays_from_pixels(CAMERA, R_est, C_est, uv_meas, 0.5, cov_pose if use_cov else None, joint)
    res = intersect_rays(rays)
    return nees(res.xyz_l - X, res.cov_l)


def test_nees_in_chi2_band():
    rng = np.random.default_rng(20240601)
    values = np.array([_trial(rng) for _ in range(NEES_TRIALS)])
    band = NEES_SIGMAS * np.sqrt(6.0 / NEES_TRIALS)  # chi2(3): mean 3, variance 6
    assert abs(values.mean() - 3.0) < band, values.mean()
    frac = np.mean(values < CHI2_3_95)
    assert abs(frac - 0.95) < NEES_SIGMAS * np.sqrt(0.95 * 0.05 / NEES_TRIALS), frac


def test_nees_fails_without_eo_covariance():
    """The same data with the EO taken as exact: the covariance is too small and the test above would fail."""
    rng = np.random.default_rng(7)
    values = np.array([_trial(rng, use_cov=False) for _ in range(200)])
    assert values.mean() > 3.0 + NEES_SIGMAS * np.sqrt(6.0 / 200)


def test_noise_free_rays_meet_at_the_point():
    rng = np.random.default_rng(3)
    X, R, C, uv = _scene(rng, 4)
    res = intersect_rays(rays_from_pixels(CAMERA, R, C, uv, 0.5))
    np.testing.assert_allclose(res.xyz_l, X, atol=EXACT_ATOL_M)
    assert res.dof == 5 and res.chi2 < 1e-6
    np.testing.assert_allclose(res.ranges_m, np.linalg.norm(C - X, axis=1), atol=EXACT_ATOL_M)


def test_two_rays_precision_matches_geometry():
    """Two vertical-ish rays 1000 m long, 0.5 px at f = 3500 px: the horizontal sigma is about 1000 * 0.5 / 3500
    / sqrt(2) (two rays) and the vertical one grows with height / base."""
    C = np.array([[-300.0, 0, 1000], [300.0, 0, 1000]])
    X = np.zeros(3)
    R = np.stack([rot_from_opk_deg(0, 0, 0)] * 2)
    uv, _ = CAMERA.project(R, C, np.broadcast_to(X, (2, 3)))
    res = intersect_rays(rays_from_pixels(CAMERA, R, C, uv, 0.5))
    s_y = np.sqrt(res.cov_l[1, 1])
    expected = np.linalg.norm(C[0]) * 0.5 / CAMERA.focal_px / np.sqrt(2.0)
    assert abs(s_y - expected) < 0.05 * expected
    assert np.sqrt(res.cov_l[2, 2]) > 2.0 * np.sqrt(res.cov_l[0, 0])  # base/height = 0.6: height is weaker


def test_bad_ray_sets():
    one = Rays(np.zeros((1, 3)), [[0, 0, -1.0]], np.eye(6)[None] * 1e-6)
    with pytest.raises(InputError):
        intersect_rays(one)
    cov2 = np.broadcast_to(np.eye(6) * 1e-6, (2, 6, 6))
    parallel = Rays([[0, 0, 0], [1e-9, 0, 0]], [[0, 0, -1.0], [0, 0, -1.0]], cov2)
    with pytest.raises(NumericalError):
        intersect_rays(parallel)
    front = Rays([[0, 0, 0], [10, 0, 0]], [[1.0, 0, 1.0], [-1.0, 0, 1.0]], cov2)
    assert intersect_rays(front).xyz_l[2] > 0  # they meet in front of both: fine
    with pytest.raises(NumericalError):
        intersect_rays(Rays([[0, 0, 0], [10, 0, 0]], [[-1.0, 0, -1.0], [1.0, 0, -1.0]], cov2))


# ---------------------------------------------------------------------------------------------------- terrain
def _rays(rng, n):
    O = np.column_stack([rng.uniform(-200, 200, n), rng.uniform(-200, 200, n), rng.uniform(800, 1200, n)])
    D = np.column_stack([rng.normal(0, 0.3, n), rng.normal(0, 0.3, n), -np.ones(n)])
    return O, D / np.linalg.norm(D, axis=1, keepdims=True)


def _grid(fun, step=10.0, half=1000.0):
    x = np.arange(-half, half + step / 2, step)
    y = np.arange(-half, half + step / 2, step)
    return DemGrid(x[0], y[0], step, step, fun(x[None, :], y[:, None]))


def _plane_hit(O, D, a, b, c):
    """Ray with z = a + b x + c y: s = (a + b Ox + c Oy - Oz) / (Dz - b Dx - c Dy)."""
    s = (a + b * O[:, 0] + c * O[:, 1] - O[:, 2]) / (D[:, 2] - b * D[:, 0] - c * D[:, 1])
    return O + s[:, None] * D


@pytest.mark.parametrize("a, b, c", [(100.0, 0.0, 0.0), (50.0, 0.3, -0.2)])
def test_dem_plane(a, b, c):
    rng = np.random.default_rng(11)
    O, D = _rays(rng, 20)
    dem = _grid(lambda x, y: a + b * x + c * y)
    exact = _plane_hit(O, D, a, b, c)
    for o, d, X in zip(O, D, exact):
        hit, s, nu = intersect_dem(dem, o, d)
        assert np.linalg.norm(hit - X) < TERRAIN_ATOL_M
        np.testing.assert_allclose(nu, np.array([-b, -c, 1.0]) / np.sqrt(1 + b * b + c * c), atol=1e-9)


def test_dem_hyperbolic_paraboloid():
    """z = h + k x y is bilinear, so the grid represents it exactly; the ray meets it at a root of a quadratic."""
    h, k = 20.0, 2e-4
    dem = _grid(lambda x, y: h + k * x * y)
    rng = np.random.default_rng(12)
    O, D = _rays(rng, 20)
    for o, d in zip(O, D):
        # (oz + s dz) = h + k (ox + s dx)(oy + s dy)  ->  A s^2 + B s + C = 0
        A = k * d[0] * d[1]
        B = k * (o[0] * d[1] + o[1] * d[0]) - d[2]
        Cq = h + k * o[0] * o[1] - o[2]
        roots = np.roots([A, B, Cq])
        s = min(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0)
        hit, s_hit, _ = intersect_dem(dem, o, d)
        assert np.linalg.norm(hit - (o + s * d)) < TERRAIN_ATOL_M


def test_dem_in_a_crs_gives_the_ellipsoidal_height():
    frame = LocalFrame(26.25, 105.93, 1300.0)
    centre = frame.crs_from_local("EPSG:32648", [0.0, 0.0, 0.0])
    step = 50.0
    x = centre[0] + np.arange(-40, 41) * step
    y = centre[1] + np.arange(-40, 41) * step
    H = 1250.0 + 0.05 * (x[None, :] - centre[0]) + 0.0 * y[:, None]
    dem = DemGrid(x[0], y[0], step, step, H, crs="EPSG:32648")
    rng = np.random.default_rng(13)
    O, D = _rays(rng, 5)
    for o, d in zip(O, D):
        hit, s, nu = intersect_dem(dem, o, d, frame=frame)
        assert np.linalg.norm(np.cross(hit - o, d)) < TERRAIN_ATOL_M  # on the ray
        p = frame.crs_from_local("EPSG:32648", hit)
        assert abs(p[2] - dem.height_at(p[0], p[1])) < TERRAIN_ATOL_M  # on the surface, in the CRS


def test_dem_misses_and_no_data():
    dem = _grid(lambda x, y: 0.0 * x + 0.0 * y, half=100.0)
    assert intersect_dem(dem, [0, 0, 100.0], [1.0, 0, 0.0]) is None  # horizontal ray above the grid
    assert intersect_dem(dem, [0, 0, 100.0], [0, 0, 1.0], max_range_m=1000) is None  # looking up
    with pytest.raises(InputError):
        intersect_dem(DemGrid(0, 0, 1, 1, np.zeros((3, 3)), crs="EPSG:32648"), [0, 0, 1.0], [0, 0, -1.0])


def test_read_dem(tmp_path):
    path = tmp_path / "dem.asc"
    path.write_text("ncols 3\nnrows 2\nxllcorner 100\nyllcorner 200\ncellsize 10\nNODATA_value -9999\n"
                    "1 2 3\n4 5 -9999\n", encoding="utf-8")
    dem = read_dem(path)
    assert dem.heights.shape == (2, 3)
    assert dem.height_at(105.0, 215.0) == pytest.approx(1.0)  # north-west node centre
    assert dem.height_at(105.0, 205.0) == pytest.approx(4.0)
    assert np.isnan(dem.height_at(125.0, 205.0))
    path.write_text("ncols 3\nnrows 2\nxllcorner 100\nyllcorner 200\ncellsize 10\n1 2 3\n4 5\n", encoding="utf-8")
    with pytest.raises(InputError, match="expected 3 x 2"):
        read_dem(path)


def test_terrain_point_cov_matches_numerical_derivative():
    """The covariance uses J = d(hit)/d(O, d) for a plane: compare with central differences of the exact hit."""
    a, b, c = 50.0, 0.3, -0.2
    o = np.array([10.0, -20.0, 1000.0])
    d = np.array([0.1, 0.2, -1.0])
    d /= np.linalg.norm(d)
    nu = np.array([-b, -c, 1.0]) / np.sqrt(1 + b * b + c * c)
    X0 = _plane_hit(o[None], d[None], a, b, c)[0]
    s = np.linalg.norm(X0 - o)
    J = np.empty((3, 6))
    h = 1e-6
    for j in range(6):
        dp = np.zeros(6)
        dp[j] = h
        Xp = _plane_hit((o + dp[:3])[None], (d + dp[3:])[None], a, b, c)[0]
        Xm = _plane_hit((o - dp[:3])[None], (d - dp[3:])[None], a, b, c)[0]
        J[:, j] = (Xp - Xm) / (2 * h)
    cov_ray = np.diag([0.05, 0.05, 0.1, 1e-5, 1e-5, 1e-5]) ** 2
    np.testing.assert_allclose(terrain_point_cov(cov_ray, d, s, nu), J @ cov_ray @ J.T, rtol=1e-5, atol=1e-12)


def _pyramid_mesh():
    """A square pyramid, base 2000 m at z = 0, apex (0, 0, 400): four planar faces."""
    V = np.array([[-1000.0, -1000, 0], [1000, -1000, 0], [1000, 1000, 0], [-1000, 1000, 0], [0, 0, 400]])
    T = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    return V, T


def _pyramid_exact(O, D):
    out = []
    for o, d in zip(O, D):
        best = None
        for b, c in ((0.0, 0.4), (-0.4, 0.0), (0.0, -0.4), (0.4, 0.0)):  # z = 400 + b x + c y per face
            X = _plane_hit(o[None], d[None], 400.0, b, c)[0]
            inside = max(abs(X[0]), abs(X[1])) <= 1000.0
            if inside and abs(X[2] - (400 - 0.4 * max(abs(X[0]), abs(X[1])))) < 1e-6:
                s = (X - o) @ d
                best = X if best is None or s < (best - o) @ d else best
        out.append(np.full(3, np.nan) if best is None else best)
    return np.array(out)


def test_mesh_plane_and_pyramid():
    rng = np.random.default_rng(14)
    O, D = _rays(rng, 30)
    O[:, :2] += 2000.0  # far from the mesh centre's origin too: float32 inside open3d
    V = np.array([[0.0, 0, 0], [4000, 0, 0], [4000, 4000, 0], [0, 4000, 0]])
    V[:, 2] = 30.0 + 0.1 * V[:, 0] - 0.05 * V[:, 1]
    xyz, s, nu, hit = intersect_mesh(V, [[0, 1, 2], [0, 2, 3]], O, D)
    assert hit.all()
    assert np.abs(xyz - _plane_hit(O, D, 30.0, 0.1, -0.05)).max() < TERRAIN_ATOL_M
    np.testing.assert_allclose(nu, np.broadcast_to(np.array([-0.1, 0.05, 1.0]) / np.sqrt(1.0125), nu.shape),
                               atol=1e-9)
    V, T = _pyramid_mesh()
    O, D = _rays(np.random.default_rng(15), 60)
    xyz, s, nu, hit = intersect_mesh(V, T, O, D)
    exact = _pyramid_exact(O, D)
    np.testing.assert_array_equal(hit, np.isfinite(exact[:, 0]))
    assert hit.sum() > 50
    assert np.abs(xyz[hit] - exact[hit]).max() < TERRAIN_ATOL_M
    # A ray that misses
    xyz, s, nu, hit = intersect_mesh(V, T, [[5000.0, 0, 100]], [[0, 0, -1.0]])
    assert not hit[0] and np.isnan(xyz).all()


def test_dem_normal_in_local_frame_is_vertical_on_flat_ground():
    dem = _grid(lambda x, y: 5.0 + 0 * x * y)
    np.testing.assert_allclose(dem_normal_l(dem, [1.0, 2.0, 5.0]), [0, 0, 1.0], atol=1e-12)

"""Measuring ground points from oriented images: multi-ray forward intersection, and one ray with the terrain.

**Rays.** A ray is an origin O (the perspective centre) and a unit direction d in the local frame, with the
covariance of (dO, dd) (6x6) from the pixel sigma and the EO covariance (:func:`rays_from_pixels`), and, when the
rays share errors (a calibration's boresight and lever arm, an INS bias), their whole joint covariance.

**Forward intersection** (:func:`intersect_rays`). With U_i (3x2) an orthonormal basis normal to d_i, the
residual of ray i is its perpendicular offset ``r_i = U_i^T (X - O_i)`` (2 numbers, metres). To first order a
perturbation of the ray moves it by ``U_i^T (dO_i + s_i dd_i)`` (s_i the range to X), so r_i has covariance
``S_i = U_i^T (C_OO + s_i (C_Od + C_dO) + s_i^2 C_dd) U_i``. X minimises ``sum r_i^T S_i^-1 r_i``: a linear least
squares for fixed ranges, iterated as the ranges (and so the weights) follow X. Its covariance is
``N^-1 = (sum U_i S_i^-1 U_i^T)^-1`` when the rays are independent; with shared errors it is ``K Sigma K^T``,
Sigma the joint covariance of all (dO_i, dd_i) and ``K = N^-1 [A_i, s_i A_i]_i``, ``A_i = U_i S_i^-1 U_i^T``: the
estimator's sensitivity to each ray's error (weights from the independent part only).
This is the linearised collinearity adjustment of the point with the EO as weighted observations, written in
object space.

**Terrain** (:func:`intersect_dem`, :func:`intersect_mesh`). One ray and a surface: a regular height grid
(bilinear, in the local frame or in a CRS with ellipsoidal heights), or a triangle mesh through open3d's
``RaycastingScene`` (float32 inside open3d, so the hit is recomputed in float64 on the triangle it found). The
covariance of such a point (:func:`terrain_point_cov`) follows from the surface normal nu at the hit:
``dX = (I - d nu^T / (nu . d)) (dO + s dd) + d (nu_z dh) / (nu . d)`` with dh the surface's height error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.errors import InputError, NumericalError
from iso.geometry.rotations import skew

#: Iterations of the range/weight update of the forward intersection, and its convergence (m).
_MAX_ITERATIONS = 20
_STEP_TOL_M = 1e-9
#: Largest condition number of the intersection's normal matrix (rays nearly parallel beyond it).
MAX_CONDITION = 1e12


@dataclass(frozen=True)
class Rays:
    """n rays: ``origin_l`` (n, 3), unit ``direction_l`` (n, 3), ``cov`` (n, 6, 6) of (dO m, dd rad): the part
    independent between rays, which sets the weights. ``cov_joint`` (6n, 6n): the whole covariance of the stacked
    (dO_1, dd_1, dO_2, ...), independent part included, when the rays share errors (None: they do not)."""

    origin_l: np.ndarray
    direction_l: np.ndarray
    cov: np.ndarray
    cov_joint: np.ndarray | None = None

    def __post_init__(self):
        O = np.atleast_2d(np.asarray(self.origin_l, dtype=float))
        d = np.atleast_2d(np.asarray(self.direction_l, dtype=float))
        n = len(O)
        C = np.asarray(self.cov, dtype=float).reshape(n, 6, 6)
        if O.shape != (n, 3) or d.shape != (n, 3):
            raise InputError(f"rays need origins and directions of shape (n, 3), got {O.shape} and {d.shape}")
        norm = np.linalg.norm(d, axis=1)
        if not (np.all(np.isfinite(O)) and np.all(np.isfinite(d)) and np.all(norm > 0)):
            raise InputError("ray origins and directions must be finite and directions non-zero")
        object.__setattr__(self, "origin_l", O)
        object.__setattr__(self, "direction_l", d / norm[:, None])
        object.__setattr__(self, "cov", C)
        if self.cov_joint is not None:
            J = np.asarray(self.cov_joint, dtype=float)
            if J.shape != (6 * n, 6 * n):
                raise InputError(f"Rays.cov_joint must be ({6 * n}, {6 * n}), got {J.shape}")
            object.__setattr__(self, "cov_joint", J)

    def __len__(self) -> int:
        return len(self.origin_l)


@dataclass(frozen=True)
class Intersection:
    """A measured point: ``xyz_l`` (3,), ``cov_l`` (3, 3) m^2 (all of it), ``cov_independent_l`` (3, 3) (the part
    from errors independent between rays), ``ranges_m`` (n,), ``residuals_m`` (n, 2) perpendicular offsets,
    ``chi2`` (whitened sum of squares, ``dof = 2n - 3`` degrees of freedom), ``iterations``."""

    xyz_l: np.ndarray
    cov_l: np.ndarray
    cov_independent_l: np.ndarray
    ranges_m: np.ndarray
    residuals_m: np.ndarray
    chi2: float
    dof: int
    iterations: int

    @property
    def n_rays(self) -> int:
        return len(self.ranges_m)


# ----------------------------------------------------------------------------------------------------- rays
def rays_from_pixels(camera, R_c2l, C_l, uv_px, sigma_px, cov_pose=None, cov_pose_joint=None) -> Rays:
    """Rays of n image measurements: ``R_c2l`` (n, 3, 3) and ``C_l`` (n, 3) the EO of the image of each measurement,
    ``uv_px`` (n, 2) measured (distorted) pixels, ``sigma_px`` (n,) or a number; ``camera`` one
    :class:`iso.geometry.camera.Camera` or a sequence of n (the camera of each measurement). ``cov_pose`` (n, 6, 6):
    the EO
    covariance independent between images (rotation: right perturbation in photo camera axes; centre: local),
    None = exact EO; ``cov_pose_joint`` (6n, 6n): the whole stacked EO covariance when the images share errors
    (:meth:`iso.georef.EO.joint_cov`).

    Direction ``d = R m`` with m the unit camera-frame direction of the pixel (:meth:`Camera.ray_l_from_pixel`);
    a rotation error e moves it by ``-R [m]x e``, a pixel error by ``R dm/duv duv`` (through the undistortion).
    """
    from iso.geometry.camera import PixelUndistortion

    R = np.reshape(np.asarray(R_c2l, dtype=float), (-1, 3, 3))
    n = len(R)
    uv = np.reshape(np.asarray(uv_px, dtype=float), (n, 2))
    C = np.reshape(np.asarray(C_l, dtype=float), (n, 3))
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=float), (n,))
    cams = [camera] * n if hasattr(camera, "ray_l_from_pixel") else list(camera)
    if len(cams) != n:
        raise InputError(f"give one camera or one per measurement ({n}), got {len(cams)}")
    d_l = np.stack([cams[i].ray_l_from_pixel(R[i], uv[i]) for i in range(n)]) if n else np.zeros((0, 3))
    m = np.einsum("nji,nj->ni", R, d_l)  # unit direction in photo camera axes
    # d(m)/d(uv): d_c = (xn, -yn, -1), (xn, yn) = ideal normalised coordinates; m = d_c / |d_c|.
    J_ideal = np.stack([PixelUndistortion(c).jacobian(uv[i]) / c.focal_px for i, c in enumerate(cams)]) \
        if n else np.zeros((0, 2, 2))
    norm = np.linalg.norm(m / -m[:, 2:3], axis=1)
    P = (np.eye(3) - m[:, :, None] * m[:, None, :]) / norm[:, None, None]
    S = np.array([[1.0, 0.0], [0.0, -1.0], [0.0, 0.0]])
    J_uv = R @ P @ S @ J_ideal  # (n, 3, 2)
    cov_px = np.zeros((n, 6, 6))
    cov_px[:, 3:, 3:] = sig[:, None, None] ** 2 * (J_uv @ np.swapaxes(J_uv, -1, -2))
    # (dO, dd) from the EO tangent (e, dC): dO = dC, dd = -R [m]x e.
    J_pose = np.zeros((n, 6, 6))
    J_pose[:, :3, 3:] = np.eye(3)
    J_pose[:, 3:, :3] = -R @ skew(m)
    cov = cov_px.copy()
    if cov_pose is not None:
        cp = np.reshape(np.asarray(cov_pose, dtype=float), (n, 6, 6))
        cov += J_pose @ cp @ np.swapaxes(J_pose, -1, -2)
    joint = None
    if cov_pose_joint is not None:
        Jbd = _block_diag(J_pose)
        joint = Jbd @ np.asarray(cov_pose_joint, dtype=float) @ Jbd.T + _block_diag(cov_px)
    return Rays(C, d_l, cov, joint)


def _block_diag(blocks: np.ndarray) -> np.ndarray:
    n, r, c = blocks.shape
    out = np.zeros((n * r, n * c))
    for i in range(n):
        out[i * r:(i + 1) * r, i * c:(i + 1) * c] = blocks[i]
    return out


def _normal_basis(d: np.ndarray) -> np.ndarray:
    """(n, 3, 2): two orthonormal vectors normal to each unit d."""
    helper = np.where(np.abs(d[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u1 = np.cross(d, helper)
    u1 /= np.linalg.norm(u1, axis=1, keepdims=True)
    u2 = np.cross(d, u1)
    return np.stack([u1, u2], -1)


# ----------------------------------------------------------------------------------------- forward intersection
def intersect_rays(rays: Rays) -> Intersection:
    """Weighted least-squares intersection of two or more rays, with its covariance (module docstring).

    InputError with fewer than two rays; NumericalError if the rays are (nearly) parallel or the point lies
    behind one of them.
    """
    n = len(rays)
    if n < 2:
        raise InputError(f"a forward intersection needs at least two rays, got {n}")
    O, d, C = rays.origin_l, rays.direction_l, rays.cov
    U = _normal_basis(d)
    Ut = np.swapaxes(U, -1, -2)
    # Start: equal weights, the point nearest to all lines.
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    X = _solve(P.sum(0), np.einsum("nij,nj->i", P, O))
    iterations = 0
    for iterations in range(1, _MAX_ITERATIONS + 1):
        s = np.einsum("ni,ni->n", d, X - O)
        W, A = _weights(U, Ut, C, s)
        N = A.sum(0)
        X_new = _solve(N, np.einsum("nij,nj->i", A, O))
        step = np.linalg.norm(X_new - X)
        X = X_new
        if step < _STEP_TOL_M:
            break
    s = np.einsum("ni,ni->n", d, X - O)
    if np.any(s <= 0.0):
        raise NumericalError(f"the intersected point lies behind {int(np.sum(s <= 0))} of the {n} rays")
    W, A = _weights(U, Ut, C, s)
    N = A.sum(0)
    cov_ind = np.linalg.inv(N)
    cov_ind = 0.5 * (cov_ind + cov_ind.T)
    r = np.einsum("nji,nj->ni", U, X - O)
    chi2 = float(np.einsum("ni,nij,nj->", r, W, r))
    cov = cov_ind
    if rays.cov_joint is not None:
        # dX = N^-1 sum_i A_i (dO_i + s_i dd_i): the estimator's sensitivity to every ray error, (3, 6n).
        K = (cov_ind @ np.concatenate([A, s[:, None, None] * A], axis=2).transpose(1, 0, 2)
             .reshape(3, 6 * n))
        cov = K @ rays.cov_joint @ K.T
        cov = 0.5 * (cov + cov.T)
    return Intersection(X, cov, cov_ind, s, r, chi2, 2 * n - 3, iterations)


def _weights(U, Ut, C, s):
    """Per ray: W (n, 2, 2) the inverse covariance of the perpendicular offset, and A = U W U^T (n, 3, 3)."""
    Q = C[:, :3, :3] + s[:, None, None] * (C[:, :3, 3:] + C[:, 3:, :3]) + s[:, None, None] ** 2 * C[:, 3:, 3:]
    S = Ut @ Q @ U
    if np.any(np.linalg.det(S) <= 0.0):
        raise NumericalError("a ray has no positive-definite covariance normal to it (give a pixel sigma > 0)")
    W = np.linalg.inv(S)
    return W, U @ W @ Ut


def _solve(N: np.ndarray, b: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(N)) or np.linalg.cond(N) > MAX_CONDITION:
        raise NumericalError("the rays are (nearly) parallel: the intersection is not determined")
    return np.linalg.solve(N, b)


def nees(error: np.ndarray, cov: np.ndarray) -> float:
    """Normalised estimation error squared ``e^T cov^-1 e`` (chi-square with dim(e) degrees of freedom if honest)."""
    e = np.asarray(error, dtype=float)
    return float(e @ np.linalg.solve(np.asarray(cov, dtype=float), e))


# ---------------------------------------------------------------------------------------------------- terrain
def terrain_point_cov(ray_cov: np.ndarray, direction_l, range_m: float, normal_l, sigma_height_m: float = 0.0
                      ) -> np.ndarray:
    """(3, 3) m^2 covariance of a single-ray terrain point (module docstring): the ray's whole (dO, dd) covariance
    ``ray_cov`` (6, 6), its unit direction, the range, the surface's unit normal at the hit, the surface height
    sigma."""
    d = np.asarray(direction_l, dtype=float)
    nu = np.asarray(normal_l, dtype=float)
    nd = float(nu @ d)
    if abs(nd) < 1e-9:
        raise NumericalError("the ray grazes the surface: the terrain point is not determined")
    Pi = np.eye(3) - np.outer(d, nu) / nd
    J = Pi @ np.hstack([np.eye(3), range_m * np.eye(3)])  # (3, 6) from (dO, dd)
    cov = J @ np.asarray(ray_cov, dtype=float) @ J.T
    cov += np.outer(d, d) * (nu[2] * sigma_height_m / nd) ** 2
    return 0.5 * (cov + cov.T)


def intersect_mesh(vertices_l, triangles, origins_l, directions_l):
    """Rays (n, 3) against a triangle mesh (vertices (m, 3) in the local frame, triangles (k, 3) indices).

    Returns ``(xyz_l (n, 3), range_m (n,), normal_l (n, 3), hit (n,) bool)``; rows without a hit are NaN.
    open3d finds the triangle (float32, coordinates shifted to the mesh centre); the point is then recomputed
    exactly (float64) on that triangle's plane.
    """
    import open3d as o3d

    V = np.asarray(vertices_l, dtype=float)
    T = np.asarray(triangles, dtype=np.int64)
    O = np.atleast_2d(np.asarray(origins_l, dtype=float))
    D = np.atleast_2d(np.asarray(directions_l, dtype=float))
    if V.ndim != 2 or V.shape[1] != 3 or T.ndim != 2 or T.shape[1] != 3 or len(T) == 0:
        raise InputError(f"a mesh needs vertices (m, 3) and triangles (k, 3), got {V.shape} and {T.shape}")
    if T.min() < 0 or T.max() >= len(V):
        raise InputError("mesh triangle indices out of range")
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    shift = V.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((V - shift).astype(np.float32)), o3d.core.Tensor(T.astype(np.uint32)))
    rays = np.hstack([O - shift, D]).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    hit = np.isfinite(ans["t_hit"].numpy()) & (prim != scene.INVALID_ID)
    xyz = np.full(O.shape, np.nan)
    rng = np.full(len(O), np.nan)
    normal = np.full(O.shape, np.nan)
    if np.any(hit):
        tri = V[T[prim[hit]]]  # (h, 3, 3)
        nu = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nu /= np.linalg.norm(nu, axis=1, keepdims=True)
        nu *= np.where(nu[:, 2:3] < 0, -1.0, 1.0)  # upward normals
        t = np.einsum("ni,ni->n", nu, tri[:, 0] - O[hit]) / np.einsum("ni,ni->n", nu, D[hit])
        rng[hit] = t
        xyz[hit] = O[hit] + t[:, None] * D[hit]
        normal[hit] = nu
    return xyz, rng, normal, hit


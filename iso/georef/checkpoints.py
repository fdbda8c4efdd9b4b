"""Check points: measure them from the oriented images, compare with the survey, summarise the accuracy.

**Measurement** (:func:`measure_points`). Every check point seen by two or more images with an EO is measured by
the weighted multi-ray forward intersection (:func:`iso.georef.intersect.intersect_rays`), its covariance carrying the
pixel sigma, the EO covariance and the correlation the images share (calibration, INS bias:
:meth:`iso.georef.EO.joint_cov`). A point seen by one image only is intersected with the terrain (a DEM or a mesh,
when one is given). A point that cannot be measured is listed in ``skipped`` with the reason; never dropped silently.

**Errors** (:func:`check_point_errors`): ``d = measured - surveyed``, in the output CRS's own local axes at the
surveyed point (grid east, grid north, up for a projected CRS; the axes of eo.csv), metres.

**Statistics** (:func:`accuracy_stats`), over the n measured check points:

* ``rmse_m`` = sqrt(mean(d^2)) per axis (east, north, up); ``rmse_horizontal_m`` = sqrt(mean(dE^2 + dN^2));
  ``rmse_3d_m``; ``mean_m`` (the bias) and ``std_m`` (sample standard deviation, n - 1) per axis; ``max_abs_m``.
* ``ce90_m``: circular error at 90% -- the 90th percentile of the horizontal radial errors sqrt(dE^2 + dN^2)
  (empirical, numpy's linear interpolation between order statistics); ``le90_m``: linear error at 90% -- the 90th
  percentile of |dU|. With few points these are coarse (10 points: between the 9th and the 10th largest).
* ``ce90_normal_m`` = 2.1460 sqrt((RMSE_E^2 + RMSE_N^2) / 2) and ``le90_normal_m`` = 1.6449 RMSE_U: the same
  quantities for normally distributed, unbiased errors (the NSSDA / ASPRS convention; the circular formula
  assumes RMSE_E ~ RMSE_N, within a factor 0.6 of each other).
* ``nees_mean``: the mean of ``d^T (cov_measured + cov_survey)^-1 d``, about 3 when the reported covariances are
  honest (and the errors unbiased).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.errors import InputError, IsoError

#: Factors from the RMSE to the 90% circular and linear errors of normal, unbiased errors (NSSDA).
CE90_PER_RMSE_CIRCULAR = 2.1460
LE90_PER_RMSE = 1.6449


@dataclass(frozen=True)
class MeasuredPoints:
    """Points measured from the images: ``ids`` (n,), ``xyz_l`` (n, 3), ``cov_l`` (n, 3, 3), ``n_rays`` (n,),
    ``how`` (n,) 'multi-ray' or 'terrain', ``chi2`` (n,) of the intersection (NaN for terrain points), and
    ``skipped``: (point id, reason) for every requested point not measured."""

    ids: np.ndarray
    xyz_l: np.ndarray
    cov_l: np.ndarray
    n_rays: np.ndarray
    how: np.ndarray
    chi2: np.ndarray
    skipped: tuple[tuple[str, str], ...] = ()

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True)
class CheckPointErrors:
    """Errors of one method on the check points: ``d_m`` (n, 3) east, north, up in the output CRS axes at each
    point; ``sigma_m`` (n, 3) the measurement sigma along those axes; ``stats`` (:func:`accuracy_stats`)."""

    method: str
    ids: np.ndarray
    d_m: np.ndarray
    sigma_m: np.ndarray
    nees: np.ndarray
    n_rays: np.ndarray
    how: np.ndarray
    skipped: tuple[tuple[str, str], ...]
    stats: dict

    def rows(self) -> list[dict]:
        """Rows of check_points.csv (:func:`iso.project.results.write_check_points_csv`)."""
        out = []
        for k, pid in enumerate(self.ids):
            e, n, u = self.d_m[k]
            se, sn, su = self.sigma_m[k]
            out.append({"point": pid, "method": self.method, "d_east_m": e, "d_north_m": n, "d_up_m": u,
                        "sigma_east_m": se, "sigma_north_m": sn, "sigma_up_m": su, "n_rays": int(self.n_rays[k]),
                        "how": self.how[k]})
        return out


def _terrain_hit(terrain, frame, O, d):
    """(xyz_l, range, normal) of one ray with a DemGrid or TerrainMesh, or None."""
    from iso.georef.dem import DemGrid, intersect_dem
    from iso.georef.intersect import intersect_mesh

    if isinstance(terrain, DemGrid):
        return intersect_dem(terrain, O, d, frame=frame)
    xyz, rng, nu, hit = intersect_mesh(terrain.vertices_l, terrain.triangles, O[None], d[None])
    return (xyz[0], float(rng[0]), nu[0]) if hit[0] else None


def measure_points(block, eo, point_ids=None, *, terrain=None, role: str = "check") -> MeasuredPoints:
    """Measure surveyed points of ``block`` from the images of ``eo`` (:class:`iso.georef.EO`, same image order).

    ``point_ids``: which points (default: every point of ``role``); ``terrain``: a :class:`iso.georef.dem.DemGrid` or
    :class:`iso.georef.dem.TerrainMesh` for points seen by one image only (None: such points are skipped).
    """
    from iso.georef.intersect import intersect_rays, rays_from_pixels, terrain_point_cov

    if len(eo) != len(block.images) or np.any(eo.image_ids != block.images.ids):
        raise InputError("the EO does not belong to this project's images (different ids or order)")
    pts = block.points
    wanted = pts.ids[pts.mask(role)] if point_ids is None else np.asarray(point_ids, dtype=object)
    obs = block.observations
    cameras = block.config.cameras
    cam_of_image = block.images.camera
    ids, xyz, cov, n_rays, how, chi2, skipped = [], [], [], [], [], [], []
    by_point: dict[str, list[int]] = {}
    for k, p in enumerate(obs.point_id.tolist()):
        by_point.setdefault(p, []).append(k)
    for pid in wanted.tolist():
        rows = np.array(by_point.get(pid, []), dtype=np.int64)
        if rows.size:
            rows = rows[eo.valid[obs.image_index[rows]]]
        if rows.size == 0:
            skipped.append((pid, "not observed in any image with an EO"))
            continue
        img = obs.image_index[rows]
        cams = [cameras[c] for c in cam_of_image[img]]
        try:
            rays = rays_from_pixels(cams, eo.R_c2l[img], eo.C_l[img], obs.uv_px[rows], obs.sigma_px[rows],
                                    eo.cov_pose[img], eo.joint_cov(img))
            if len(rows) >= 2:
                res = intersect_rays(rays)
                X, C, c2, kind = res.xyz_l, res.cov_l, res.chi2, "multi-ray"
            else:
                if terrain is None:
                    skipped.append((pid, "seen by one image only, and no terrain model was given"))
                    continue
                hit = _terrain_hit(terrain, block.frame, rays.origin_l[0], rays.direction_l[0])
                if hit is None:
                    skipped.append((pid, "seen by one image only; its ray misses the terrain model"))
                    continue
                X, s, nu = hit
                ray_cov = rays.cov_joint[:6, :6]
                C = terrain_point_cov(ray_cov, rays.direction_l[0], s, nu, terrain.sigma_height_m)
                c2, kind = np.nan, "terrain"
        except IsoError as exc:
            skipped.append((pid, f"not measurable: {exc}"))
            continue
        ids.append(pid)
        xyz.append(X)
        cov.append(C)
        n_rays.append(len(rows))
        how.append(kind)
        chi2.append(c2)
    return MeasuredPoints(np.array(ids, dtype=object), np.reshape(xyz, (-1, 3)), np.reshape(cov, (-1, 3, 3)),
                          np.array(n_rays, dtype=np.int64), np.array(how, dtype=object), np.array(chi2, dtype=float),
                          tuple(skipped))


def _survey_cov_l(block, idx) -> np.ndarray:
    """(n, 3, 3) survey covariance of points ``idx`` in local axes (sigma east, north, up at the point)."""
    pts = block.points
    lat, lon, _ = block.frame.geodetic_from_local(pts.xyz_l[idx])
    R = np.reshape(block.frame.R_enu2l(lat, lon), (len(idx), 3, 3))
    return R @ (pts.sigma_m[idx][:, :, None] ** 2 * np.eye(3)) @ np.swapaxes(R, -1, -2)


def check_point_errors(block, measured: MeasuredPoints, method: str, *, crs: str | None = None) -> CheckPointErrors:
    """Measured minus surveyed coordinates, in the local axes of ``crs`` (the output CRS) at each surveyed point."""
    crs = crs or block.config.report_crs
    pts = block.points
    index = {p: k for k, p in enumerate(pts.ids.tolist())}
    idx = np.array([index[p] for p in measured.ids.tolist()], dtype=np.int64)
    n = len(idx)
    if n:
        surveyed = pts.xyz_l[idx]
        R_g2l = np.reshape(block.frame.R_crs2l(crs, block.frame.crs_from_local(crs, surveyed)), (n, 3, 3))
        R_l2g = np.swapaxes(R_g2l, -1, -2)
        d = np.einsum("nij,nj->ni", R_l2g, measured.xyz_l - surveyed)
        cov_g = R_l2g @ measured.cov_l @ R_g2l
        total = measured.cov_l + _survey_cov_l(block, idx)
        e_l = measured.xyz_l - surveyed
        nees = np.einsum("ni,ni->n", e_l, np.linalg.solve(total, e_l[:, :, None])[:, :, 0])
        sigma = np.sqrt(np.clip(np.diagonal(cov_g, axis1=1, axis2=2), 0.0, None))
    else:
        d, sigma, nees = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    stats = accuracy_stats(d)
    stats["nees_mean"] = float(np.mean(nees)) if n else None
    stats["n_multi_ray"] = int(np.sum(measured.how == "multi-ray"))
    stats["n_terrain"] = int(np.sum(measured.how == "terrain"))
    stats["n_skipped"] = len(measured.skipped)
    return CheckPointErrors(method, measured.ids, d, sigma, nees, measured.n_rays, measured.how, measured.skipped,
                            stats)


def accuracy_stats(d_m) -> dict:
    """RMSE, mean, CE90/LE90 of errors ``d_m`` (n, 3) east, north, up (definitions in the module docstring).
    With no points every value is None and ``n`` is 0."""
    d = np.reshape(np.asarray(d_m, dtype=float), (-1, 3))
    n = len(d)
    keys = ("rmse_m", "rmse_horizontal_m", "rmse_3d_m", "mean_m", "std_m", "max_abs_m", "ce90_m", "le90_m",
            "ce90_normal_m", "le90_normal_m")
    if n == 0:
        return {"n": 0, **{k: None for k in keys}}
    rmse = np.sqrt(np.mean(d**2, axis=0))
    radial = np.hypot(d[:, 0], d[:, 1])
    return {
        "n": n,
        "rmse_m": rmse.tolist(),
        "rmse_horizontal_m": float(np.sqrt(np.mean(radial**2))),
        "rmse_3d_m": float(np.sqrt(np.mean(np.sum(d**2, axis=1)))),
        "mean_m": d.mean(axis=0).tolist(),
        "std_m": (d.std(axis=0, ddof=1) if n > 1 else np.full(3, np.nan)).tolist(),
        "max_abs_m": np.abs(d).max(axis=0).tolist(),
        "ce90_m": float(np.percentile(radial, 90)),
        "le90_m": float(np.percentile(np.abs(d[:, 2]), 90)),
        "ce90_normal_m": float(CE90_PER_RMSE_CIRCULAR * np.sqrt((rmse[0] ** 2 + rmse[1] ** 2) / 2.0)),
        "le90_normal_m": float(LE90_PER_RMSE * rmse[2]),
    }

"""The adjusted EO in the output CRS, as eo.csv holds it (FORMAT.md "Results").

Per image: the perspective centre in the output CRS (east/lon, north/lat, ellipsoidal height), and the Western
omega-phi-kappa of the camera in the CRS's own local axes at the centre (grid E, N, Up for a projected CRS, ENU for
a geographic one): ``R_c^g = R_crs2l(P)^T R_c^l`` (:meth:`iso.frames.LocalFrame.R_crs2l`, which carries the
meridian convergence and the Earth-curvature rotation). σ (if the pose covariances were computed): the centre's
covariance rotated into those axes (m), and the angles' σ through the Jacobian of omega-phi-kappa with respect to
a right perturbation in camera axes (central differences).
"""

from __future__ import annotations

import numpy as np

from iso.rotations import exp_so3, opk_deg_from_rot, wrap_deg

_JAC_STEP_RAD = 1e-6


def _opk(R: np.ndarray) -> np.ndarray:
    return np.column_stack(opk_deg_from_rot(R))


def opk_jacobian_deg(R_c2g: np.ndarray) -> np.ndarray:
    """(N, 3, 3) d(omega, phi, kappa in deg) / d(right rotation vector in camera axes, rad) at each ``R_c2g``."""
    J = np.empty((len(R_c2g), 3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = _JAC_STEP_RAD
        J[:, :, j] = wrap_deg(_opk(R_c2g @ exp_so3(d)) - _opk(R_c2g @ exp_so3(-d))) / (2 * _JAC_STEP_RAD)
    return J


def eo_in_crs(block, result, crs: str | None = None) -> dict:
    """-> {'image_ids', 'xyz_crs' (N, 3), 'opk_deg' (N, 3), 'sigma_xyz_m' (N, 3) or None, 'sigma_opk_deg' or None}
    for ``crs`` (default: the project's output CRS)."""
    crs = crs or block.config.report_crs
    frame = block.frame
    xyz = frame.crs_from_local(crs, result.C_l)
    R_g2l = frame.R_crs2l(crs, xyz)
    R_c2g = np.swapaxes(R_g2l, -1, -2) @ result.R_c2l
    out = {"image_ids": result.image_ids, "xyz_crs": xyz, "opk_deg": _opk(R_c2g), "sigma_xyz_m": None,
           "sigma_opk_deg": None}
    if result.pose_cov is not None:
        cov_rot = result.pose_cov[:, :3, :3]
        cov_pos = result.pose_cov[:, 3:, 3:]
        R_l2g = np.swapaxes(R_g2l, -1, -2)
        cov_g = R_l2g @ cov_pos @ np.swapaxes(R_l2g, -1, -2)
        J = opk_jacobian_deg(R_c2g)
        cov_opk = J @ cov_rot @ np.swapaxes(J, -1, -2)
        out["sigma_xyz_m"] = np.sqrt(np.einsum("nii->ni", cov_g))
        out["sigma_opk_deg"] = np.sqrt(np.einsum("nii->ni", cov_opk))
    return out


#: sigma0 is called inconsistent with the declared sigmas when chi2 lies this many of its standard deviations,
#: sqrt(2 dof), from dof (a chi2 test far beyond any ordinary draw: the stochastic model does not fit).
SIGMA0_TEST_SIGMAS = 5.0


def sigma0_diagnosis(result) -> str | None:
    """A sentence for a person when sigma0 says the declared sigmas do not fit the residuals, else None. Names the
    factor type whose normalised residuals are furthest from 1 and what it means for the covariances."""
    dof, chi2 = result.dof, result.chi2
    if dof <= 0 or abs(chi2 - dof) <= SIGMA0_TEST_SIGMAS * np.sqrt(2.0 * dof):
        return None
    # the factor type that carries most of the misfit: its number of residual components times (rms^2 - 1)
    kinds = [(k, st.rms_normalized, st.n * len(st.rms) * (st.rms_normalized ** 2 - 1.0))
             for k, st in result.residuals.items() if st.n and st.unit != "whitened"]
    s0 = result.sigma0
    if result.a_posteriori:
        return (f"sigma0 {s0:.2f}: the residuals do not fit the declared sigmas; the covariances shown are scaled "
                "by sigma0^2 (a posteriori), which is right if every declared sigma is off by that one factor.")
    if s0 > 1.0:
        kind, rms, _ = max(kinds, key=lambda t: t[2]) if kinds else ("?", float("nan"), 0.0)
        return (f"sigma0 {s0:.2f}: the residuals are {s0:.1f}x larger than the declared sigmas allow (mostly "
                f"{kind}, normalised rms {rms:.2f}); the covariances assume the declared sigmas and are optimistic "
                "by about that factor. Check the declared sigmas and the largest residuals (blunders: --robust).")
    kind, rms, _ = min(kinds, key=lambda t: t[2]) if kinds else ("?", float("nan"), 0.0)
    return (f"sigma0 {s0:.2f}: the residuals are smaller than the declared sigmas (mostly {kind}, normalised rms "
            f"{rms:.2f}); the covariances are pessimistic by about 1/sigma0 = {1.0 / s0:.1f}x (a common factor: "
            "--a-posteriori).")


def summary_text(block, result) -> str:
    """A few lines a person reads: what was adjusted, the boresight with σ, lever arm, sigma0, residuals, time."""
    lines = [f"ISO adjustment of {block.config.name!r}: {result.n_images} images, {result.n_observations} image "
             f"measurements, bias model {result.bias.model if result.bias is not None else 'none'}, "
             f"{'converged' if result.converged else 'NOT converged'} in {len(result.trace.iterations)} iterations",
             f"  sigma0 {result.sigma0:.4f} (chi2 {result.chi2:.1f}, dof {result.dof}); covariances "
             + ("a posteriori (scaled by sigma0^2)" if result.a_posteriori else "from the declared sigmas")]
    diagnosis = sigma0_diagnosis(result)
    if diagnosis:
        lines.append(f"  note: {diagnosis}")
    for m in result.mounts:
        b, s = m.boresight_deg, m.sigma_boresight_deg
        state = "estimated" if m.boresight_estimated else "fixed"
        lines.append(f"  camera {m.camera!r}: boresight ({state}) ax {b[0]:+.5f} ay {b[1]:+.5f} az {b[2]:+.5f} deg, "
                     f"sigma {s[0]:.5f} {s[1]:.5f} {s[2]:.5f} deg = {' '.join(f'{v:.1f}' for v in s * 3600)} arcsec")
        la, sl = m.lever_arm_m, m.sigma_lever_arm_m
        state = "estimated" if m.lever_arm_estimated else "fixed"
        lines.append(f"    lever arm ({state}) {la[0]:+.4f} {la[1]:+.4f} {la[2]:+.4f} m, sigma "
                     f"{sl[0]:.4f} {sl[1]:.4f} {sl[2]:.4f} m")
    for kind, st in result.residuals.items():
        if st.n and st.unit != "whitened":
            rms = " ".join(f"{v:.4g}" for v in st.rms)
            lines.append(f"  residuals {kind:15s} n {st.n:7d}  rms {rms} {st.unit}  normalised rms "
                         f"{st.rms_normalized:.3f}")
    ex = result.excluded
    if ex.get("check_observations"):
        lines.append(f"  {ex['check_observations']} check-point measurements not used (check points never enter)")
    for key, what in (("tie_points_single_view", "tie points seen in one image"),
                      ("tie_points_dropped", "tie points that could not be triangulated"),
                      ("gcps_unobserved", "GCPs observed in no image")):
        if ex.get(key):
            lines.append(f"  left out: {len(ex[key])} {what}")
    t = result.timing_s
    lines.append("  time " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    return "\n".join(lines)


def write_results(out_dir, block, result) -> list:
    """Write eo.csv, calibration.json (one per camera if several: calibration_<camera>.json) and summary.txt into
    ``out_dir`` (created if needed). Returns the paths written."""
    from pathlib import Path

    from iso.project.results import write_calibration, write_eo_csv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    eo = eo_in_crs(block, result)
    paths = [write_eo_csv(out / "eo.csv", eo["image_ids"], eo["xyz_crs"], eo["opk_deg"], eo["sigma_xyz_m"],
                          eo["sigma_opk_deg"])]
    if len(result.mounts) == 1:
        paths.append(write_calibration(out / "calibration.json", result.to_calibration()))
    else:
        for m in result.mounts:
            paths.append(write_calibration(out / f"calibration_{m.camera}.json", result.to_calibration(m.camera)))
    summary = out / "summary.txt"
    summary.write_text(summary_text(block, result) + "\n", encoding="utf-8")
    paths.append(summary)
    return paths

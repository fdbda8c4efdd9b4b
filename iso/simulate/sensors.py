"""Error models of the sensors, on arrays: GNSS, INS attitude, image measurements, survey; and flight wander.

Each model takes its own ``numpy.random.Generator`` and always draws the same numbers for the same shapes,
whatever its sigmas (``standard_normal(shape) * sigma``): a sigma of 0 switches that part off without changing
any other realisation. Vectors are per exposure (N, 3) or per strip (S, 3); strips are given as ``strip_index``
(N,) into 0..S-1.

* GNSS (east, north, up at the antenna, m): ``white + block + offset[strip] + rate[strip] * (t - t_mid[strip])``,
  a constant offset for the whole flight (``gnss.offset_m``, not drawn), a constant offset and a linear drift per
  strip (the classical strip-wise GNSS shift-and-drift model), with ``t_mid`` the middle of the strip's exposure
  times.
* INS attitude (deg; x roll, y pitch, z heading): bias ``g = walk(t) + offset[strip]``, where the walk starts at
  ``N(0, bias_sigma)`` and gains ``N(0, q^2 dt)`` between exposures (through the turns too), and the offset is
  constant along a strip and redrawn after each turn; white noise ``n`` on top. Applied
  (:func:`reported_attitude`) in the form ``ins.error_form`` says: "body", a rotation vector in body axes,
  ``R~_b^l = R_b^l Exp(g + n)``; "euler", added to the roll, pitch and heading of the body relative to NED at the
  reported position, ``(r, p, h)~ = (r, p, h) + g + n``, as an INS outputs its angles.
* Image: Gaussian noise on col and row; blunders move a given fraction of them by a random vector.
* Survey: Gaussian errors (east, north, up) of the surveyed coordinates.
* Wander: a stationary first-order Gauss-Markov process (exponential correlation), exact for uneven steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iso.simulate.settings import GnssSettings, InsSettings


def _strip_middle_s(time_s: np.ndarray, strip_index: np.ndarray, n_strips: int) -> np.ndarray:
    t_min = np.full(n_strips, np.inf)
    t_max = np.full(n_strips, -np.inf)
    np.minimum.at(t_min, strip_index, time_s)
    np.maximum.at(t_max, strip_index, time_s)
    return np.where(np.isfinite(t_min), 0.5 * (t_min + t_max), 0.0)


@dataclass(frozen=True)
class GnssErrors:
    """What the GNSS added to the true antenna position (m, east/north/up):
    ``total = white + block_offset + strip part``."""

    white_m: np.ndarray            # (N, 3)
    strip_offset_m: np.ndarray     # (S, 3)
    drift_m_per_s: np.ndarray      # (S, 3)
    strip_middle_s: np.ndarray     # (S,)
    total_m: np.ndarray            # (N, 3)
    block_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,), the whole flight's


def gnss_errors(time_s, strip_index, n_strips: int, gnss: GnssSettings, rng: np.random.Generator) -> GnssErrors:
    """GNSS position errors of N exposures (see the module docstring)."""
    time_s, strip_index = np.asarray(time_s, dtype=float), np.asarray(strip_index)
    white = rng.standard_normal((len(time_s), 3)) * np.asarray(gnss.sigma_m)
    offset = rng.standard_normal((n_strips, 3)) * np.asarray(gnss.strip_offset_sigma_m)
    rate = rng.standard_normal((n_strips, 3)) * np.asarray(gnss.drift_sigma_m_per_s)
    middle = _strip_middle_s(time_s, strip_index, n_strips)
    block = np.asarray(gnss.offset_m, dtype=float)
    total = white + offset[strip_index] + rate[strip_index] * (time_s - middle[strip_index])[:, None]
    if np.any(block != 0):  # (+ 0 would change nothing, but leaves the sums of existing flights bit for bit alone)
        total = total + block
    return GnssErrors(white, offset, rate, middle, total, block)


@dataclass(frozen=True)
class AttitudeErrors:
    """What the INS added to the true body attitude (deg), ``bias = walk + strip_offset[strip]``, in ``form``:
    "body", rotation vectors in body axes, ``R~_b^l = R_b^l Exp(radians(bias_deg + noise_deg))``; "euler", added
    to (roll, pitch, heading) (:func:`reported_attitude`)."""

    walk_start_deg: np.ndarray     # (3,)
    walk_deg: np.ndarray           # (N, 3)
    strip_offset_deg: np.ndarray   # (S, 3)
    bias_deg: np.ndarray           # (N, 3)
    noise_deg: np.ndarray          # (N, 3)
    form: str = "body"

    @property
    def total_rad(self) -> np.ndarray:
        return np.radians(self.bias_deg + self.noise_deg)

    @property
    def total_deg(self) -> np.ndarray:
        return self.bias_deg + self.noise_deg


def attitude_errors(time_s, strip_index, n_strips: int, ins: InsSettings, rng_bias: np.random.Generator,
                    rng_noise: np.random.Generator) -> AttitudeErrors:
    """INS attitude bias and white noise of N exposures, in time order (see the module docstring)."""
    time_s, strip_index = np.asarray(time_s, dtype=float), np.asarray(strip_index)
    dt = np.diff(time_s, prepend=time_s[:1])
    start = rng_bias.standard_normal(3) * np.asarray(ins.bias_sigma_deg)
    steps = rng_bias.standard_normal((len(time_s), 3)) * np.asarray(ins.bias_walk_deg_per_sqrt_s)
    walk = start + np.cumsum(steps * np.sqrt(dt)[:, None], axis=0)
    offset = rng_bias.standard_normal((n_strips, 3)) * np.asarray(ins.strip_offset_sigma_deg)
    noise = rng_noise.standard_normal((len(time_s), 3)) * np.asarray(ins.sigma_deg)
    return AttitudeErrors(start, walk, offset, walk + offset[strip_index], noise, ins.error_form)


def reported_attitude(R_b2l: np.ndarray, R_n2l: np.ndarray | None, errors: AttitudeErrors) -> np.ndarray:
    """The body attitude the INS reports, ``R~_b^l`` (N, 3, 3), from the true ``R_b2l`` (N, 3, 3) and its errors.

    "body": ``R_b^l Exp(g + n)`` (``R_n2l`` unused). "euler": the roll, pitch and heading of
    ``R_b^n = R_n^l^T R_b^l`` plus ``g + n`` (x roll, y pitch, z heading), back through ``R_n^l`` (N, 3, 3): NED
    at the reported position, the frame the project's reader takes them in, so the written angles differ from
    the true ones (in that frame) by exactly the drawn errors. To first order at level flight, both forms are the
    same rotation.
    """
    from iso.geometry.rotations import exp_so3, rot_from_rph_deg, rph_deg_from_rot

    if errors.form == "body":
        return R_b2l @ exp_so3(errors.total_rad)
    if errors.form != "euler":
        raise ValueError(f"unknown INS error form {errors.form!r}")  # pragma: no cover (settings check it)
    roll, pitch, heading = rph_deg_from_rot(np.swapaxes(R_n2l, -1, -2) @ R_b2l)
    e = errors.total_deg
    return R_n2l @ rot_from_rph_deg(roll + e[:, 0], pitch + e[:, 1], heading + e[:, 2])


def gauss_markov(time_s, sigma, correlation_s: float, rng: np.random.Generator) -> np.ndarray:
    """A stationary first-order Gauss-Markov process sampled at ``time_s`` (N,), per axis of ``sigma`` (K,).

    ``x_k = a_k x_(k-1) + sqrt(1 - a_k^2) sigma e_k`` with ``a_k = exp(-dt_k / correlation_s)``; x_0 ~ N(0, sigma).
    """
    time_s, sigma = np.asarray(time_s, dtype=float), np.asarray(sigma, dtype=float)
    e = rng.standard_normal((len(time_s), len(sigma)))
    a = np.exp(-np.diff(time_s, prepend=time_s[:1]) / correlation_s)
    b = np.sqrt(1.0 - a**2)
    x = np.empty_like(e)
    if len(x):
        x[0] = e[0]
    for k in range(1, len(x)):  # one step per exposure (not per observation)
        x[k] = a[k] * x[k - 1] + b[k] * e[k]
    return x * sigma


def image_noise_px(n: int, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian measurement noise (n, 2), pixels."""
    return rng.standard_normal((n, 2)) * sigma_px


def blunders(uv_px: np.ndarray, fraction: float, min_px: float, max_px: float, width_px: int, height_px: int,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Move ``round(fraction * n)`` of the measurements by ``min_px..max_px`` in a random direction, kept in the
    image (clipped to its edges). Returns (new uv (n, 2), mask of the moved ones (n,))."""
    uv = np.array(uv_px, dtype=float)
    mask = np.zeros(len(uv), dtype=bool)
    count = int(round(fraction * len(uv)))
    if count == 0:
        return uv, mask
    idx = rng.choice(len(uv), size=count, replace=False)
    angle = rng.uniform(0.0, 2.0 * np.pi, count)
    size = rng.uniform(min_px, max_px, count)
    moved = uv[idx] + size[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    uv[idx] = np.clip(moved, -0.5, np.array([width_px, height_px]) - 0.5)
    mask[idx] = True
    return uv, mask


def survey_errors_m(n: int, sigma_m, rng: np.random.Generator) -> np.ndarray:
    """Survey errors (n, 3) east, north, up, m."""
    return rng.standard_normal((n, 3)) * np.asarray(sigma_m, dtype=float)

"""Sensor error models (iso/simulate/sensors.py): statistics, structure, and switching each part off."""

import numpy as np
import pytest

from iso.simulate.sensors import (attitude_errors, blunders, gauss_markov, gnss_errors, image_noise_px,
                                  survey_errors_m)
from iso.simulate.settings import GnssSettings, InsSettings

#: Relative tolerance of a sample standard deviation from n draws: 5 / sqrt(2 n) (five sigmas).
def _std_rtol(n):
    return 5.0 / np.sqrt(2.0 * n)


N_STRIPS = 40
PER_STRIP = 250


def _flight():
    """Exposure times of 40 strips of 250 exposures, 2 s apart, with 60 s turns."""
    t = (np.arange(PER_STRIP) * 2.0)[None, :] + (np.arange(N_STRIPS) * (PER_STRIP * 2.0 + 60.0))[:, None]
    return t.ravel() + 1000.0, np.repeat(np.arange(N_STRIPS), PER_STRIP)


def test_gnss_white_noise_strip_offset_and_drift():
    t, strip = _flight()
    g = GnssSettings(sigma_m=(0.05, 0.05, 0.1), strip_offset_sigma_m=(0.2, 0.2, 0.3),
                     drift_sigma_m_per_s=(0.001, 0.002, 0.003))
    e = gnss_errors(t, strip, N_STRIPS, g, np.random.default_rng(0))
    np.testing.assert_allclose(e.white_m.std(axis=0), g.sigma_m, rtol=_std_rtol(len(t)))
    # What is left is exactly offset + rate * (t - middle of the strip): constant plus linear per strip.
    strip_part = e.total_m - e.white_m
    for k in (0, 7, 39):
        rows = strip == k
        tk = t[rows]
        assert e.strip_middle_s[k] == pytest.approx((tk.min() + tk.max()) / 2)
        expected = e.strip_offset_m[k] + np.outer(tk - e.strip_middle_s[k], e.drift_m_per_s[k])
        np.testing.assert_allclose(strip_part[rows], expected, atol=1e-12)
    # The offsets and rates are drawn per strip with their σ (loose: 40 strips).
    assert 0.1 < e.strip_offset_m[:, 0].std() < 0.35
    assert 0.0015 < e.drift_m_per_s[:, 2].std() < 0.0045


def test_gnss_parts_switch_off_alone():
    t, strip = _flight()
    full = GnssSettings(sigma_m=(0.05, 0.05, 0.1), strip_offset_sigma_m=(0.2, 0.2, 0.3),
                        drift_sigma_m_per_s=(0.001, 0.001, 0.001))
    a = gnss_errors(t, strip, N_STRIPS, full, np.random.default_rng(3))
    b = gnss_errors(t, strip, N_STRIPS, GnssSettings(sigma_m=(0, 0, 0), strip_offset_sigma_m=full.strip_offset_sigma_m,
                                                     drift_sigma_m_per_s=full.drift_sigma_m_per_s),
                    np.random.default_rng(3))
    assert np.all(b.white_m == 0)
    np.testing.assert_array_equal(b.strip_offset_m, a.strip_offset_m)
    np.testing.assert_array_equal(b.drift_m_per_s, a.drift_m_per_s)
    np.testing.assert_allclose(b.total_m, a.total_m - a.white_m, atol=1e-15)


def test_attitude_random_walk_grows_with_time_and_strip_offsets_change_after_turns():
    t, strip = _flight()
    ins = InsSettings(sigma_deg=(0.005, 0.005, 0.008), bias_sigma_deg=(0.01, 0.01, 0.01),
                      bias_walk_deg_per_sqrt_s=(0.001, 0.002, 0.003), strip_offset_sigma_deg=(0.02, 0.02, 0.02))
    e = attitude_errors(t, strip, N_STRIPS, ins, np.random.default_rng(1), np.random.default_rng(2))
    np.testing.assert_array_equal(e.walk_deg[0], e.walk_start_deg)
    steps = np.diff(e.walk_deg, axis=0) / np.sqrt(np.diff(t))[:, None]  # N(0, q^2) per unit sqrt(s)
    np.testing.assert_allclose(steps.std(axis=0), ins.bias_walk_deg_per_sqrt_s, rtol=_std_rtol(len(steps)))
    np.testing.assert_allclose(e.noise_deg.std(axis=0), ins.sigma_deg, rtol=_std_rtol(len(t)))
    # Bias = walk + the strip's offset, constant along a strip and redrawn after each turn.
    offset = e.bias_deg - e.walk_deg
    for k in range(N_STRIPS):
        np.testing.assert_allclose(offset[strip == k], np.broadcast_to(e.strip_offset_deg[k], (PER_STRIP, 3)),
                                   atol=1e-15)
    assert np.all(np.abs(np.diff(e.strip_offset_deg, axis=0)) > 0)
    np.testing.assert_allclose(e.total_rad, np.radians(e.bias_deg + e.noise_deg))


def test_attitude_parts_switch_off_alone():
    t, strip = _flight()
    full = InsSettings(sigma_deg=(0.005, 0.005, 0.008), bias_sigma_deg=(0.01, 0.01, 0.01),
                       bias_walk_deg_per_sqrt_s=(0.001, 0.001, 0.001), strip_offset_sigma_deg=(0.02, 0.02, 0.02))
    base = attitude_errors(t, strip, N_STRIPS, full, np.random.default_rng(5), np.random.default_rng(6))
    no_walk = attitude_errors(t, strip, N_STRIPS, InsSettings(
        sigma_deg=full.sigma_deg, bias_sigma_deg=full.bias_sigma_deg,
        strip_offset_sigma_deg=full.strip_offset_sigma_deg),
        np.random.default_rng(5), np.random.default_rng(6))
    np.testing.assert_array_equal(no_walk.walk_deg, np.broadcast_to(base.walk_start_deg, base.walk_deg.shape))
    np.testing.assert_array_equal(no_walk.strip_offset_deg, base.strip_offset_deg)
    np.testing.assert_array_equal(no_walk.noise_deg, base.noise_deg)
    no_noise = attitude_errors(t, strip, N_STRIPS, InsSettings(
        sigma_deg=(0, 0, 0), bias_sigma_deg=full.bias_sigma_deg, bias_walk_deg_per_sqrt_s=full.bias_walk_deg_per_sqrt_s,
        strip_offset_sigma_deg=full.strip_offset_sigma_deg), np.random.default_rng(5), np.random.default_rng(6))
    assert np.all(no_noise.noise_deg == 0)
    np.testing.assert_array_equal(no_noise.bias_deg, base.bias_deg)


def test_gauss_markov_is_stationary_with_exponential_correlation():
    t = np.arange(200_000) * 1.0
    sigma, tau = np.array([2.0, 0.5]), 10.0
    x = gauss_markov(t, sigma, tau, np.random.default_rng(7))
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.05)  # correlated samples: looser than white
    r1 = np.mean(x[1:, 0] * x[:-1, 0]) / x[:, 0].var()
    assert r1 == pytest.approx(np.exp(-1.0 / tau), abs=0.01)
    # After a long gap (a turn) the process forgets: correlation exp(-100) ~ 0 is not testable per pair, but a gap
    # of zero length keeps the value.
    y = gauss_markov(np.array([0.0, 0.0, 5.0]), np.array([1.0]), tau, np.random.default_rng(8))
    assert y[1, 0] == y[0, 0]


def test_image_noise_and_survey_errors_have_their_sigma():
    n = 100_000
    np.testing.assert_allclose(image_noise_px(n, 0.5, np.random.default_rng(1)).std(axis=0), 0.5, rtol=_std_rtol(n))
    np.testing.assert_allclose(survey_errors_m(n, (0.02, 0.02, 0.03), np.random.default_rng(2)).std(axis=0),
                               (0.02, 0.02, 0.03), rtol=_std_rtol(n))
    assert np.all(image_noise_px(10, 0.0, np.random.default_rng(1)) == 0)


def test_blunders_move_the_given_fraction_and_stay_in_the_image():
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(100, 900, 2000), rng.uniform(100, 600, 2000)])
    moved, mask = blunders(uv, 0.05, 5.0, 50.0, 1000, 700, np.random.default_rng(4))
    assert mask.sum() == 100
    np.testing.assert_array_equal(moved[~mask], uv[~mask])
    size = np.linalg.norm(moved[mask] - uv[mask], axis=1)
    assert np.all((size >= 5.0 - 1e-9) & (size <= 50.0 + 1e-9))
    edge = np.column_stack([np.full(50, 0.0), np.full(50, 699.0)])  # at the corner: clipped into the image
    moved, mask = blunders(edge, 1.0, 40.0, 50.0, 1000, 700, np.random.default_rng(5))
    assert mask.all() and np.all(moved >= -0.5) and np.all(moved[:, 0] <= 999.5) and np.all(moved[:, 1] <= 699.5)
    same, none = blunders(uv, 0.0, 5.0, 50.0, 1000, 700, np.random.default_rng(4))
    assert not none.any() and np.array_equal(same, uv)


def test_block_gnss_offset_is_added_to_every_position():
    t, strip = _flight()
    g = GnssSettings(sigma_m=(0.05, 0.05, 0.1), strip_offset_sigma_m=(0.2, 0.2, 0.3), offset_m=(1.0, -2.0, 12.5))
    a = gnss_errors(t, strip, N_STRIPS, g, np.random.default_rng(0))
    b = gnss_errors(t, strip, N_STRIPS, GnssSettings(sigma_m=g.sigma_m, strip_offset_sigma_m=g.strip_offset_sigma_m),
                    np.random.default_rng(0))
    np.testing.assert_array_equal(a.block_offset_m, [1.0, -2.0, 12.5])
    np.testing.assert_allclose(a.total_m - b.total_m, np.broadcast_to([1.0, -2.0, 12.5], a.total_m.shape), atol=1e-12)
    np.testing.assert_array_equal(a.white_m, b.white_m)  # no other realisation changes
    np.testing.assert_array_equal(b.block_offset_m, np.zeros(3))


def _attitudes(n=2000, seed=4, level=False):
    """True body attitudes in NED (R_n^l = T at the origin): random heading, a few degrees of roll and pitch."""
    from iso.geometry.rotations import T_NED_ENU, rot_from_rph_deg

    rng = np.random.default_rng(seed)
    roll, pitch = (np.zeros(n), np.zeros(n)) if level else (rng.normal(0, 3, n), rng.normal(0, 3, n))
    heading = rng.uniform(-180, 180, n)
    R_n2l = np.tile(T_NED_ENU, (n, 1, 1))
    return R_n2l @ rot_from_rph_deg(roll, pitch, heading), R_n2l


def _errors(n, form, sigma=(0.005, 0.005, 0.008), bias=(0.01, 0.02, 0.03)):
    t = 1000.0 + 2.0 * np.arange(n)
    ins = InsSettings(sigma_deg=sigma, bias_sigma_deg=bias, bias_walk_deg_per_sqrt_s=(0.001, 0.001, 0.001),
                      error_form=form)
    return attitude_errors(t, np.zeros(n, int), 1, ins, np.random.default_rng(1), np.random.default_rng(2))


def test_euler_errors_are_added_to_the_reported_angles_exactly():
    from iso.geometry.rotations import rph_deg_from_rot, wrap_deg
    from iso.simulate.sensors import reported_attitude

    R_b2l, R_n2l = _attitudes()
    e = _errors(len(R_b2l), "euler")
    assert e.form == "euler"
    reported = reported_attitude(R_b2l, R_n2l, e)
    true = np.column_stack(rph_deg_from_rot(np.swapaxes(R_n2l, 1, 2) @ R_b2l))
    rep = np.column_stack(rph_deg_from_rot(np.swapaxes(R_n2l, 1, 2) @ reported))
    np.testing.assert_allclose(wrap_deg(rep - true), e.bias_deg + e.noise_deg, atol=1e-9)


def test_body_errors_are_a_rotation_vector_in_body_axes():
    from iso.geometry.rotations import exp_so3, geodesic_angle_deg
    from iso.simulate.sensors import reported_attitude

    R_b2l, _ = _attitudes()
    e = _errors(len(R_b2l), "body")
    reported = reported_attitude(R_b2l, None, e)
    assert geodesic_angle_deg(reported, R_b2l @ exp_so3(np.radians(e.bias_deg + e.noise_deg))).max() < 1e-12


def test_euler_and_body_forms_agree_to_first_order_at_level_flight():
    """Level: R_b^n (r + dr, p + dp, h + dh) = Rz(h) Rz(dh) Ry(dp) Rx(dr) = R_b^n Exp((dr, dp, dh)) + O(d^2). With
    errors of 0.03 deg (5e-4 rad) the two differ by ~d^2 ~ 1e-7 rad; with roll and pitch of a few degrees by
    ~d * angle, a few percent of d (the difference a body-axis estimator meets in euler-form data)."""
    from iso.geometry.rotations import geodesic_angle_deg
    from iso.simulate.sensors import reported_attitude

    n = len(_attitudes(level=True)[0])
    body, euler = _errors(n, "body"), _errors(n, "euler")
    np.testing.assert_array_equal(body.bias_deg, euler.bias_deg)  # the same draws, applied two ways
    size = np.linalg.norm(np.radians(body.bias_deg + body.noise_deg), axis=1)
    R_b2l, R_n2l = _attitudes(level=True)
    gap = np.radians(geodesic_angle_deg(reported_attitude(R_b2l, R_n2l, body), reported_attitude(R_b2l, R_n2l, euler)))
    assert np.all(gap <= size**2 + 1e-15) and gap.max() < 0.01 * size.max()
    # Tilted by a few degrees, the forms differ at first order in (tilt x error), not only at second.
    R_b2l, R_n2l = _attitudes(level=False)
    gap = np.radians(geodesic_angle_deg(reported_attitude(R_b2l, R_n2l, body), reported_attitude(R_b2l, R_n2l, euler)))
    assert np.median(gap / size) > 0.01

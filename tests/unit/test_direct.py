"""The direct method's boresight and lever arm (iso/direct/calibration.py).

Two levels of simulation, both seeded:
* pairs: INS and resection rotations drawn directly from the noise model the estimators assume (pixel part, shared
  GCP part, INS Euler-angle noise) -- fast, so the covariance honesty is tested over hundreds of seeds;
* flights: tests/unit/direct_synthetic.py images and GCPs through the resection, the whole two-step method.
"""

import numpy as np
import pytest

from iso.direct import (
    P_PAPER, RotationPairs, boresight_rigorous, boresight_small_angle, calibrate_direct, ins_bias_nuisance,
    paper_equations,
)
from iso.errors import InputError
from iso.geometry.rotations import (
    R_C2B_NADIR, T_NED_ENU, attitude_cov_body, boresight_from_paper_deg, exp_so3, log_so3, rot_from_pok_deg,
    rot_from_rph_deg,
)
from tests.unit.direct_synthetic import make_flight

#: Seeds of the pairs-level Monte Carlo (fast), and of the whole-flight one.
N_PAIR_SEEDS = 200
N_FLIGHT_SEEDS = 50
#: Noise-free: the rigorous solution is exact to rounding, degrees.
EXACT_DEG = 1e-9
#: Small angle vs rigorous on a 0.5 deg boresight (the issue's requirement), degrees.
SMALL_ANGLE_AGREEMENT_DEG = 1e-3
#: A 3 deg boresight: the small-angle solution must be visibly off (second order ~ theta^2 / 2), degrees.
SMALL_ANGLE_DEGRADED_DEG = 0.01
SIGMA_INS_DEG = np.array([0.005, 0.005, 0.008])
SIGMA_GCP_M = np.array([0.02, 0.02, 0.03])
BIAS_SIGMA_DEG = 0.02
BIAS_WALK_DEG_PER_SQRT_S = 0.001


def chi2_mean_band(dim: int, n: int) -> tuple[float, float]:
    """Two-sided 95 % band of the mean of n chi2(dim) draws."""
    half = 1.96 * np.sqrt(2.0 * dim / n)
    return dim - half, dim + half


def nees(est, truth_deg) -> float:
    d = est.boresight_deg - np.asarray(truth_deg)
    return float(d @ np.linalg.solve(est.cov_deg2, d))


# --------------------------------------------------------------------------------------------------- pairs
def simulate_pairs(rng, *, n=30, n_gcp=12, boresight_deg=(0.3, -0.3, 0.25), sigma_px_part_deg=0.01,
                   gain_rad_per_m=2e-3, noise=True, bias="none"):
    """INS and resection rotations with the estimators' noise model; returns (pairs, truth_deg, M).

    ``bias``: an INS attitude bias of the declared kind ('strip': 5 strips; 'random-walk': 5 s between exposures)
    with spread BIAS_SIGMA_DEG and walk BIAS_WALK_DEG_PER_SQRT_S, declared to the estimators as such."""
    M = R_C2B_NADIR
    rph = np.column_stack([rng.normal(0, 2, n), rng.normal(0, 2, n),
                           rng.choice([0.0, 90.0, 180.0, -90.0], n) + rng.normal(0, 3, n)])
    R_b2l = T_NED_ENU @ rot_from_rph_deg(*rph.T)
    B = boresight_from_paper_deg(*boresight_deg)
    s = np.radians(sigma_px_part_deg)
    L = rng.normal(size=(n, 3, 3)) * s
    D = L @ np.swapaxes(L, -1, -2) + 0.1 * s**2 * np.eye(3)
    q = 3 * n_gcp
    G = np.zeros((n, 3, q))
    common = rng.normal(size=(n_gcp, 3, 3)) * gain_rad_per_m  # a GCP tilts the images that see it alike
    for i in range(n):
        for j in rng.choice(n_gcp, size=5, replace=False):
            G[i, :, 3 * j:3 * j + 3] = common[j] * (1.0 + 0.3 * rng.normal(size=(3, 3)))
    cov_gcp = np.diag(np.tile(SIGMA_GCP_M**2, n_gcp))
    f = 1.0 if noise else 0.0
    dX = rng.normal(size=q) * np.sqrt(np.diag(cov_gcp)) * f
    e = np.einsum("nij,nj->ni", np.linalg.cholesky(D), rng.normal(size=(n, 3))) * f + G @ dX
    R_c2l = R_b2l @ M @ B @ exp_so3(e)
    time_s, strip = 5.0 * np.arange(n), np.arange(n) * 5 // n
    b = np.zeros((n, 3))
    if bias == "strip":
        b = (rng.normal(size=(5, 3)) * BIAS_SIGMA_DEG)[strip]
    elif bias == "random-walk":
        steps = rng.normal(size=(n, 3)) * BIAS_WALK_DEG_PER_SQRT_S * np.sqrt(5.0)
        steps[0] = rng.normal(size=3) * BIAS_SIGMA_DEG
        b = np.cumsum(steps, axis=0)
    R_b2l_ins = R_b2l @ exp_so3(np.radians(rng.normal(size=(n, 3)) * SIGMA_INS_DEG + b) * f)
    bias_gain, cov_bias = ins_bias_nuisance(bias, BIAS_SIGMA_DEG, BIAS_WALK_DEG_PER_SQRT_S, time_s, strip, 0.0)
    pairs = RotationPairs(
        image_ids=np.arange(n), R_b2l=R_b2l_ins, R_c2l=R_c2l,
        cov_ins_body=attitude_cov_body("rph-ned", np.tile(SIGMA_INS_DEG, (n, 1)), M),
        cov_res_photo=D + G @ cov_gcp @ np.swapaxes(G, -1, -2), gain_gcp=G, cov_gcp=cov_gcp,
        ins_bias_gain=bias_gain, cov_ins_bias=cov_bias)
    return pairs, np.asarray(boresight_deg, dtype=float), M


def test_a_declared_ins_bias_enters_the_covariance():
    """Strip offsets or a random walk, declared: NEES in the band; the same data with the bias left out of the
    model: far above it (a constant body-axes bias looks exactly like a boresight)."""
    n_seeds = N_PAIR_SEEDS // 2
    lo, hi = chi2_mean_band(3, n_seeds)
    for model in ("strip", "random-walk"):
        with_bias, without = [], []
        for seed in range(n_seeds):
            pairs, truth, M = simulate_pairs(np.random.default_rng(3000 + seed), bias=model)
            with_bias.append(nees(boresight_rigorous(pairs, M), truth))
            blind = RotationPairs(pairs.image_ids, pairs.R_b2l, pairs.R_c2l, pairs.cov_ins_body,
                                  pairs.cov_res_photo, pairs.gain_gcp, pairs.cov_gcp)
            without.append(nees(boresight_rigorous(blind, M), truth))
        print(f"{model}: mean NEES {np.mean(with_bias):.3f} declared, {np.mean(without):.3f} ignored")
        assert lo < np.mean(with_bias) < hi
        assert np.mean(without) > 1.5 * hi


def _uncoupled(pairs: RotationPairs) -> RotationPairs:
    """The same pairs with the shared GCP errors treated as if independent between images (the wrong model)."""
    return RotationPairs(pairs.image_ids, pairs.R_b2l, pairs.R_c2l, pairs.cov_ins_body, pairs.cov_res_photo)


def test_boresight_covariances_are_honest_over_many_seeds():
    """Mean NEES over 200 seeds in the chi2(3) band for all three estimators; the same data with the GCP coupling
    ignored give a NEES far above the band (what this test would catch)."""
    lo, hi = chi2_mean_band(3, N_PAIR_SEEDS)
    values = {"small-angle": [], "small-angle weighted": [], "rigorous": [], "rigorous uncoupled": []}
    for seed in range(N_PAIR_SEEDS):
        pairs, truth, M = simulate_pairs(np.random.default_rng(seed), gain_rad_per_m=6e-3)
        values["small-angle"].append(nees(boresight_small_angle(pairs, M), truth))
        values["small-angle weighted"].append(nees(boresight_small_angle(pairs, M, weighted=True), truth))
        values["rigorous"].append(nees(boresight_rigorous(pairs, M), truth))
        values["rigorous uncoupled"].append(nees(boresight_rigorous(_uncoupled(pairs), M), truth))
    means = {k: float(np.mean(v)) for k, v in values.items()}
    print(f"mean NEES over {N_PAIR_SEEDS} seeds (band {lo:.2f}..{hi:.2f}): {means}")
    for key in ("small-angle", "small-angle weighted", "rigorous"):
        assert lo < means[key] < hi, (key, means[key])
    assert means["rigorous uncoupled"] > 2 * hi


def test_unit_weights_without_covariances_use_the_a_posteriori_sigma():
    """The paper's setting (no input covariances): isotropic iid noise, sigma0^2 (A^T A)^-1 is honest."""
    n, sigma = 12, np.radians(0.02)
    vals_s, vals_r = [], []
    for seed in range(N_PAIR_SEEDS):
        rng = np.random.default_rng(1000 + seed)
        R_b2l = rot_from_pok_deg(*rng.normal(0, 2, (3, n)))
        truth = np.array([-0.2464, -0.5959, 0.4927])
        R_c2l = R_b2l @ boresight_from_paper_deg(*truth) @ exp_so3(rng.normal(0, sigma, (n, 3)))
        pairs = RotationPairs(np.arange(n), R_b2l, R_c2l)
        small, rig = boresight_small_angle(pairs, np.eye(3)), boresight_rigorous(pairs, np.eye(3))
        assert not rig.weighted and small.dof == rig.dof == 3 * n - 3
        vals_s.append(nees(small, truth))
        vals_r.append(nees(rig, truth))
    # with sigma0 estimated from 3n - 3 = 33 residuals the NEES mean is 3 * 33 / 31, slightly above 3
    lo, hi = chi2_mean_band(3, N_PAIR_SEEDS)
    assert lo < np.mean(vals_r) < hi + 0.2 and lo < np.mean(vals_s) < hi + 0.2


def test_paper_equations_hold_to_second_order_and_reduce_to_three():
    rng = np.random.default_rng(5)
    a_deg = np.array([0.3, -0.4, 0.2])
    a = np.radians(a_deg)
    R_pred = rot_from_pok_deg(*rng.normal(0, 3, 3))
    R_c2l = R_pred @ boresight_from_paper_deg(*a_deg)
    A, L = paper_equations(R_pred, R_c2l)
    assert A.shape == (9, 3) and L.shape == (9,)
    np.testing.assert_allclose(A.T @ A, 2 * np.eye(3), atol=1e-14)
    assert np.abs(A @ a - L).max() < np.sum(a**2)  # eq. (1) is first order: the rest is O(a^2)
    assert np.abs(A @ a - L).max() > 1e-3 * np.sum(a**2)  # ... and not zero
    # the nine unit-weight equations of several images give P mean(vee(asym(B_i)))
    R_b2l = rot_from_pok_deg(*rng.normal(0, 3, (3, 6)))
    pairs = RotationPairs(np.arange(6), R_b2l, R_b2l @ boresight_from_paper_deg(*a_deg)
                          @ exp_so3(rng.normal(0, 1e-3, (6, 3))))
    est = boresight_small_angle(pairs, np.eye(3))
    Bi = np.swapaxes(R_b2l, -1, -2) @ pairs.R_c2l
    y = 0.5 * np.stack([Bi[:, 2, 1] - Bi[:, 1, 2], Bi[:, 0, 2] - Bi[:, 2, 0], Bi[:, 1, 0] - Bi[:, 0, 1]], -1)
    np.testing.assert_allclose(np.radians(est.boresight_deg), P_PAPER @ y.mean(0), atol=1e-15)


def test_small_angle_and_rigorous_agree_at_half_a_degree_and_part_at_three():
    """Noise-free pairs (headings 0, +/-90, 180): rigorous exact; small angle within 1e-3 deg at 0.5 deg, visibly
    wrong at 3 deg."""
    out = {}
    for label, size_deg, bs in (("0.5 deg", 0.5, (0.3, -0.3, 0.25)), ("3 deg", 3.0, (1.8, -1.8, 1.5))):
        pairs, truth, M = simulate_pairs(np.random.default_rng(2), boresight_deg=bs, noise=False)
        assert abs(np.degrees(np.linalg.norm(log_so3(boresight_from_paper_deg(*bs)))) - size_deg) < 0.1
        small, rig = boresight_small_angle(pairs, M), boresight_rigorous(pairs, M)
        out[label] = (np.abs(small.boresight_deg - truth).max(), np.abs(rig.boresight_deg - truth).max())
        print(f"{label} boresight: |small-angle - truth| = {out[label][0]:.2e} deg, "
              f"|rigorous - truth| = {out[label][1]:.2e} deg")
        assert out[label][1] < EXACT_DEG
    assert out["0.5 deg"][0] < SMALL_ANGLE_AGREEMENT_DEG
    assert out["3 deg"][0] > SMALL_ANGLE_DEGRADED_DEG


def test_rigorous_converges_in_a_few_iterations_and_weights_matter_little_here():
    pairs, truth, M = simulate_pairs(np.random.default_rng(3))
    rig = boresight_rigorous(pairs, M)
    assert rig.converged and rig.iterations <= 6
    unit = boresight_rigorous(pairs, M, weighted=False)
    assert not unit.weighted and unit.converged
    # both are estimates of the same truth: they differ by noise, a few sigma at most
    assert np.all(np.abs(unit.boresight_deg - rig.boresight_deg) < 4 * unit.sigma_deg)


def test_rotation_pairs_are_validated():
    R = np.tile(np.eye(3), (2, 1, 1))
    with pytest.raises(InputError, match="shape"):
        RotationPairs(np.arange(3), R, R)
    with pytest.raises(InputError, match="both"):
        RotationPairs(np.arange(2), R, R, cov_ins_body=R)
    with pytest.raises(InputError, match="covariances"):
        boresight_small_angle(RotationPairs(np.arange(2), R, R), np.eye(3), weighted=True)
    with pytest.raises(InputError, match="two image pairs"):
        RotationPairs(np.arange(1), R[:1], R[:1])
    with pytest.raises(InputError, match="reflection"):
        RotationPairs(np.arange(2), R, R @ np.diag([1.0, 1.0, -1.0]))


# -------------------------------------------------------------------------------------------------- flights
def _flight_nees(seeds, **kw):
    out = {"small-angle": [], "rigorous": [], "lever arm": []}
    for seed in seeds:
        flight = make_flight(np.random.default_rng(seed), **kw)
        cal = calibrate_direct(flight.to_block())
        out["small-angle"].append(nees(cal.small_angle, flight.boresight_deg))
        out["rigorous"].append(nees(cal.rigorous, flight.boresight_deg))
        d = cal.lever_arm_m - flight.lever_arm_m
        out["lever arm"].append(d @ np.linalg.solve(cal.lever_arm_cov_m2, d))
    return {k: float(np.mean(v)) for k, v in out.items()}


@pytest.mark.parametrize("kw", [dict(), dict(height_m=400.0, hilly=False, gcp_spacing_m=90.0)],
                         ids=["uav-150m-hilly", "400m-flat"])
def test_flight_boresight_within_three_sigma(kw):
    flight = make_flight(np.random.default_rng(21), **kw)
    cal = calibrate_direct(flight.to_block())
    assert not cal.resections.skipped and cal.lever_arm_source == "combined"
    for est in (cal.small_angle, cal.rigorous):
        err = est.boresight_deg - flight.boresight_deg
        print(f"{est.method}: error {err} deg, sigma {est.sigma_deg} deg")
        assert np.all(np.abs(err) < 3 * est.sigma_deg)
        assert np.all(est.sigma_deg < 0.02)
    assert np.all(np.abs(cal.lever_arm_m - flight.lever_arm_m) < 3 * np.sqrt(np.diag(cal.lever_arm_cov_m2)))


def test_flight_nees_fifty_seeds():
    """The whole two-step method on 50 flights (about 10 s): mean NEES of both boresights and of the lever arm in
    the 95 % band of a chi2(3) mean, 3 +/- 1.96 sqrt(6 / 50)."""
    lo, hi = chi2_mean_band(3, N_FLIGHT_SEEDS)
    means = _flight_nees(range(N_FLIGHT_SEEDS))
    print(f"mean NEES over {N_FLIGHT_SEEDS} flights (band {lo:.2f}..{hi:.2f}): {means}")
    for key, value in means.items():
        assert lo < value < hi, (key, value)


def test_the_papers_ten_pairs_agree_with_its_whole_flight_boresight():
    """Table 1 (IMU) and Table 2 (resection) of Zhao & Qi: both estimators, unit weights, a-posteriori sigma; the
    paper's whole-flight value (-0.2464, -0.5959, 0.4927) lies within 2 sigma of the ten-pair estimate."""
    import csv
    from pathlib import Path

    data = Path(__file__).resolve().parents[2] / "data" / "paper"
    rows1 = list(csv.DictReader(open(data / "table1.csv", encoding="utf-8")))
    rows2 = list(csv.DictReader(open(data / "table2.csv", encoding="utf-8")))
    assert [r["image"] for r in rows1] == [r["image"] for r in rows2] and len(rows1) == 10
    R1 = rot_from_pok_deg(*np.array([[float(r[f"{a}_deg"]) for a in ("phi", "omega", "kappa")] for r in rows1]).T)
    R2 = rot_from_pok_deg(*np.array([[float(r[f"resection_{a}_deg"]) for a in ("phi", "omega", "kappa")]
                                     for r in rows2]).T)
    pairs = RotationPairs(np.arange(10), R1, R2)
    small, rig = boresight_small_angle(pairs, np.eye(3)), boresight_rigorous(pairs, np.eye(3))
    paper = np.array([-0.2464, -0.5959, 0.4927])
    print(f"ten pairs: small angle {small.boresight_deg} +/- {small.sigma_deg}, rigorous {rig.boresight_deg}")
    assert np.abs(small.boresight_deg - rig.boresight_deg).max() < 0.005  # ~0.8 deg: second order ~ 0.003 deg
    assert np.all(np.abs(small.boresight_deg - paper) < 2 * small.sigma_deg)


def test_a_resection_far_from_the_ins_attitude_is_reported_and_left_out():
    """An image whose INS attitude is 40 deg off (an INS blunder, or equally a wrong PnP solution) implies a
    boresight far beyond the a priori 3 deg: it is skipped with the reason, and the boresight stays right."""
    import dataclasses

    from iso.geometry.rotations import exp_so3

    flight = make_flight(np.random.default_rng(21))
    block = flight.to_block()
    R = np.array(block.images.R_b2l)
    R[2] = R[2] @ exp_so3(np.radians([40.0, 0.0, 0.0]))
    bad = dataclasses.replace(block, images=dataclasses.replace(block.images, R_b2l=R))
    cal = calibrate_direct(bad)
    reasons = {s.image_id: s.reason for s in cal.resections.skipped}
    assert list(reasons) == [block.images.ids[2]]
    assert "from the a priori one" in reasons[block.images.ids[2]]
    err = cal.rigorous.boresight_deg - flight.boresight_deg
    assert np.all(np.abs(err) < 3 * cal.rigorous.sigma_deg)

"""Baarda's test of every measurement (iso.adjust.reliability): the chi-square functions against tables and Monte
Carlo, the redundancy numbers, test statistics, MDB and boresight effect against a dense computation
``Q = I - A (A^T A)^-1 A^T`` of a tiny flight, the test's size on clean flights (rejections consistent with alpha,
mean T of rank k about k), a planted blunder found, the MDB's power, and the data-snooping rule on planted blunders.

The flights are tests/unit/adjust_synthetic.py's (independent of iso.simulate), whose stochastic model matches the
adjustment's exactly; each adjustment takes well under a second.
"""

import math

import gtsam
import numpy as np
import pytest

from iso.adjust.graph import build_graph
from iso.adjust.init import initial_state
from iso.adjust.keys import boresight_key
from iso.adjust.layout import make_layout
from iso.adjust.marginals import shared_keys
from iso.adjust.options import AdjustOptions
from iso.adjust.pipeline import adjust_block, adjust_checked
from iso.adjust.reliability import (ALPHA, BETA, MAX_REMOVED_FRACTION, MIN_REDUNDANCY, TESTED, chi2_quantile,
                                    chi2_sf, measurement_tests, noncentral_chi2_sf, noncentrality, significance,
                                    snoop)
from iso.adjust.solve import solve
from iso.adjust.values import state_from_values, values_from_state
from iso.errors import InputError
from iso.geometry.rotations import F_CV_PHOTO, angle_jacobian_deg

from tests.unit.adjust_synthetic import make_iso_flight

QUIET = AdjustOptions(quiet=True)
TESTS = QUIET.with_(measurement_tests=True)

# ----------------------------------------------------------------------------------------------- tolerances
#: Chi-square quantiles of the printed tables (6 significant digits): (dof, p) -> x with P(chi2_dof <= x) = p.
CHI2_TABLE = {(1, 0.95): 3.841459, (2, 0.95): 5.991465, (3, 0.95): 7.814728, (4, 0.95): 9.487729,
              (5, 0.95): 11.070498, (6, 0.95): 12.591587, (1, 0.999): 10.827566, (2, 0.999): 13.815511,
              (3, 0.999): 16.266236, (4, 0.999): 18.466827, (5, 0.999): 20.515006, (1, 0.5): 0.454936,
              (2, 0.5): 1.386294, (3, 0.5): 2.365974}
#: The tables' rounding, in x and in probability.
TABLE_ATOL_X = 1e-5
TABLE_ATOL_P = 1e-6
#: Baarda's lambda0 for one component, alpha 0.001, power 0.8 (Baarda 1968; 17.075 to the tables' 3 decimals).
LAMBDA0_1D = 17.075
LAMBDA0_ATOL = 5e-3
#: Two closed forms of one probability agree to rounding.
CLOSED_FORM_ATOL = 1e-12
#: Monte Carlo estimates within this many binomial standard errors of the probability (the test fails by chance
#: with about 1e-6 per comparison).
MC_Z = 5.0
#: Draws of each Monte Carlo check of the non-central chi-square.
MC_DRAWS = 200_000
#: The dense and the Bayes-tree computations of one linear model agree to rounding (redundancy numbers are
#: between 0 and 1; statistics relative to max(1, T)).
DENSE_ATOL = 1e-9
#: The adjustment's tests (Jacobian and residuals at the optimum, covariance from the factorisation one step before
#: it) against the consistent ones at the linearisation point: the residuals differ by that last step, which the
#: solver keeps below about 0.045 sigma (iso.adjust.solve; twice that here), the redundancy numbers to first order.
LAST_STEP_SIGMA = 0.1
LAST_STEP_REDUNDANCY = 1e-3
#: Clean flights: counts of rejections (and of p-values below a level) are checked against binomial bounds that a
#: correct test exceeds with probability below this, per side.
BINOMIAL_TAIL = 1e-6
#: Mean T of the measurements of rank k within this many of its standard errors (iid sqrt(2k / n)) of k; the
#: statistics of one flight are weakly correlated through the shared parameters, hence more than 4.
MEAN_T_Z = 5.0
#: Clean flights for the size of the test (each about 0.3 s).
CLEAN_SEEDS = range(100, 116)
#: Good measurements a snooped ~1000-measurement flight may lose besides the planted blunders (alpha 0.001: about
#: one false alarm per flight is expected, three is rare).
MAX_FALSE_ALARMS = 3
#: The planted blunder (px) and the declared image sigma of the flights (px): 40 sigma.
BLUNDER_PX = 20.0


def _binomial_bounds(n: int, p: float, tail: float = BINOMIAL_TAIL) -> tuple[int, int]:
    """(lo, hi): a Binomial(n, p) count is below lo, or above hi, with probability at most ``tail`` each."""
    logpmf = [math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1) + k * math.log(p)
              + (n - k) * math.log1p(-p) for k in range(n + 1)]
    pmf = np.exp(np.array(logpmf))
    cdf = np.cumsum(pmf)
    lo = int(np.searchsorted(cdf, tail))  # P(X < lo) <= tail
    sf = np.cumsum(pmf[::-1])[::-1]  # sf[k] = P(X >= k)
    hi = int(np.flatnonzero(sf > tail)[-1])  # P(X > hi) <= tail
    return lo, hi


def _phi(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def _small_flight(seed: int, **kw):
    args = dict(n_strips=3, images_per_strip=6, cross_strips=1, obs_per_image=40)
    args.update(kw)
    return make_iso_flight(np.random.default_rng(seed), **args)


# ------------------------------------------------------------------------------------------- chi-square
@pytest.mark.parametrize("dof,p", sorted(CHI2_TABLE))
def test_chi2_against_the_tables(dof, p):
    x = CHI2_TABLE[dof, p]
    assert abs(float(chi2_sf(x, dof)) - (1.0 - p)) < TABLE_ATOL_P
    assert abs(chi2_quantile(p, dof) - x) < TABLE_ATOL_X


def test_chi2_sf_closed_forms_and_arrays():
    # dof 1: P(|z| > sqrt(x)); dof 2: exp(-x / 2); dof 3: dof 1 plus sqrt(2 x / pi) exp(-x / 2)
    for x in (0.0, 0.3, 1.0, 4.0, 10.828, 40.0):
        assert abs(float(chi2_sf(x, 1)) - math.erfc(math.sqrt(x / 2.0))) < CLOSED_FORM_ATOL
        assert abs(float(chi2_sf(x, 2)) - math.exp(-x / 2.0)) < CLOSED_FORM_ATOL
        ref3 = math.erfc(math.sqrt(x / 2.0)) + math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
        assert abs(float(chi2_sf(x, 3)) - ref3) < CLOSED_FORM_ATOL
    x = np.array([[0.5, 3.841459], [7.814728, 100.0]])
    for dof in (1, 2, 3, 4, 5):
        got = chi2_sf(x, dof)
        assert got.shape == x.shape
        np.testing.assert_allclose(got.ravel(), [chi2_sf(float(v), dof) for v in x.ravel()], rtol=0,
                                   atol=CLOSED_FORM_ATOL)
    assert chi2_sf(np.array([]), 2).shape == (0,)
    assert float(chi2_sf(-1.0, 3)) == 1.0 and float(chi2_sf(0.0, 4)) == 1.0
    # decreasing in x, increasing in dof
    grid = np.linspace(0.0, 30.0, 61)
    for dof in range(1, 7):
        assert np.all(np.diff(chi2_sf(grid, dof)) <= 0.0)
        assert np.all(chi2_sf(grid[1:], dof + 1) > chi2_sf(grid[1:], dof))


def test_noncentral_chi2_sf_one_component_closed_form():
    # chi'2_1(lam) is (z + sqrt(lam))^2: P(> c) = Phi(sqrt(lam) - sqrt(c)) + Phi(-sqrt(lam) - sqrt(c))
    for c in (1.0, 3.841459, 10.827566):
        for lam in (0.0, 1.0, 5.0, 17.075, 40.0):
            ref = _phi(math.sqrt(lam) - math.sqrt(c)) + _phi(-math.sqrt(lam) - math.sqrt(c))
            assert abs(noncentral_chi2_sf(c, 1, lam) - ref) < CLOSED_FORM_ATOL, (c, lam)
    for dof in (1, 2, 3):  # lam 0 is the central chi-square
        assert abs(noncentral_chi2_sf(5.0, dof, 0.0) - float(chi2_sf(5.0, dof))) < CLOSED_FORM_ATOL


@pytest.mark.parametrize("dof", [1, 2, 3, 4])
def test_noncentral_chi2_sf_by_monte_carlo(dof):
    rng = np.random.default_rng(1000 + dof)
    for lam in (3.0, noncentrality(ALPHA, BETA, dof), 30.0):
        mean = np.zeros(dof)
        mean[0] = math.sqrt(lam)
        t = np.sum((rng.normal(size=(MC_DRAWS, dof)) + mean) ** 2, axis=1)
        for x in (chi2_quantile(0.95, dof), chi2_quantile(1.0 - ALPHA, dof), lam + dof):
            p = noncentral_chi2_sf(x, dof, lam)
            se = math.sqrt(p * (1.0 - p) / MC_DRAWS)
            assert abs(np.mean(t > x) - p) < MC_Z * se + 1.0 / MC_DRAWS, (dof, lam, x, p, np.mean(t > x))


def test_noncentrality_is_baardas_lambda0():
    assert abs(noncentrality(0.001, 0.2, 1) - LAMBDA0_1D) < LAMBDA0_ATOL
    lam = [noncentrality(ALPHA, BETA, m) for m in (1, 2, 3)]
    assert lam[0] < lam[1] < lam[2]  # more components, the same power needs a larger blunder
    for m, l0 in zip((1, 2, 3), lam):  # the definition: the test of size alpha has power 1 - beta at lambda0
        assert abs(noncentral_chi2_sf(chi2_quantile(1.0 - ALPHA, m), m, l0) - (1.0 - BETA)) < 1e-9
    assert noncentrality(0.05, 0.2, 1) == pytest.approx(7.849, abs=LAMBDA0_ATOL)  # the textbook 1.96 + 0.84


def test_noncentral_chi2_sf_for_a_large_noncentrality():
    assert noncentral_chi2_sf(10.0, 1, 2000.0) == pytest.approx(1.0)


# ------------------------------------------------------------------------------- against a dense solution
@pytest.fixture(scope="module")
def tiny():
    """A tiny flight with every kind of tested measurement, strip bias states and a lever arm (more shared keys),
    solved by the adjustment's own pieces: (block, layout, graph, spans, solution, keys, boresight R)."""
    flight = make_iso_flight(np.random.default_rng(5), n_strips=2, images_per_strip=4, cross_strips=1,
                             obs_per_image=30, lever_arm_sigma_m=0.02)
    block = flight.block
    options = QUIET.with_(bias="strip")
    layout = make_layout(block, options)
    state, dropped = initial_state(block, layout)
    assert not dropped
    graph, spans = build_graph(block, layout)
    keys = shared_keys(layout)
    sol = solve(graph, values_from_state(layout, state), keys, options)
    B0 = state_from_values(layout, sol.values, state).boresight[0]
    return block, layout, graph, spans, sol, keys, B0


def _dense(graph, values, keys_order):
    """Whitened (A, e) of the whole linear graph at ``values``, the rows of each factor and the columns of each key."""
    linear = graph.linearize(values)
    ordering = gtsam.Ordering()
    for k in keys_order:
        ordering.push_back(k)
    A, b = linear.jacobian(ordering)
    rows = np.concatenate([[0], np.cumsum([np.asarray(linear.at(i).jacobian()[0]).shape[0]
                                           for i in range(linear.size())])])
    zero = values.zeroVectors()
    dims = [zero.at(k).size for k in keys_order]
    cols = dict(zip(keys_order, np.concatenate([[0], np.cumsum(dims)])[:-1]))
    return np.asarray(A), -np.asarray(b).ravel(), rows, cols


def test_redundancy_statistics_and_mdb_equal_the_dense_computation(tiny):
    block, layout, graph, spans, sol, keys, B0 = tiny
    lp = sol.linearization_point
    t = measurement_tests(block, layout, graph, spans, lp, sol.bayes_tree, lp, keys, B0)
    order = [int(k) for k in lp.keys()]
    A, e, rows, cols = _dense(graph, lp, order)
    assert A.shape[0] > A.shape[1]
    Ninv = np.linalg.inv(A.T @ A)
    Q = np.eye(len(A)) - A @ Ninv @ A.T
    factors = [f for kind in TESTED for f in spans.indices(kind)]
    kinds = [kind for kind in TESTED for _ in spans.indices(kind)]
    assert len(t) == len(factors) and list(t.kind) == kinds
    assert {k for k in kinds} == set(TESTED)  # every kind is there
    b = slice(cols[boresight_key(0)], cols[boresight_key(0)] + 3)
    Jb = angle_jacobian_deg("boresight", B0) @ F_CV_PHOTO
    lam0 = {m: noncentrality(ALPHA, BETA, m) for m in (1, 2, 3)}
    for n, f in enumerate(factors):
        r = slice(rows[f], rows[f + 1])
        m = TESTED[kinds[n]][1]
        assert rows[f + 1] - rows[f] == m
        Qf = Q[r, r]
        np.testing.assert_allclose(t.redundancy[n, :m], np.diag(Qf), rtol=0, atol=DENSE_ATOL)
        np.testing.assert_allclose(t.whitened[n, :m], e[r], rtol=0, atol=DENSE_ATOL)
        assert np.all(np.isnan(t.redundancy[n, m:]))
        q, U = np.linalg.eigh(Qf)
        seen = q >= MIN_REDUNDANCY
        assert t.rank[n] == seen.sum() and t.controlled[n] == seen.any()
        if not seen.any():
            assert np.isnan(t.statistic[n]) and not t.rejected[n]
            continue
        p = U.T @ e[r]
        T = float(np.sum(p[seen] ** 2 / q[seen]))
        assert abs(t.statistic[n] - T) < DENSE_ATOL * max(1.0, T)
        assert abs(t.p_value[n] - float(chi2_sf(T, int(seen.sum())))) < DENSE_ATOL
        assert t.rejected[n] == (T > chi2_quantile(1.0 - ALPHA, int(seen.sum())))
        d = np.diag(Qf)
        w = np.where(d >= MIN_REDUNDANCY, e[r] / np.sqrt(np.maximum(d, MIN_REDUNDANCY)), np.nan)
        np.testing.assert_allclose(t.w[n, :m], w, rtol=0, atol=DENSE_ATOL * max(1.0, np.nanmax(np.abs(w))))
        first = int(np.argmax(seen))
        mdb = math.sqrt(lam0[int(seen.sum())] / q[first])
        assert abs(t.mdb_sigma[n] - mdb) < DENSE_ATOL * mdb
        # external reliability: the blunder mdb * u (whitened) on its rows moves the estimate by N^-1 A_f^T nabla
        dx = Ninv @ A[r].T @ (mdb * U[:, first])
        assert abs(t.boresight_effect_deg[n] - np.linalg.norm(Jb @ dx[b])) < DENSE_ATOL * max(
            1e-6, t.boresight_effect_deg[n])
    # units: px for the image measurements, the declared sigma times the whitened values
    proj = np.char.startswith(t.kind.astype(str), "projection")
    sig = block.observations.sigma_px[t.record[proj]]
    np.testing.assert_allclose(t.residual[proj, :2], t.whitened[proj, :2] * sig[:, None], rtol=1e-12)
    np.testing.assert_allclose(t.mdb[proj], t.mdb_sigma[proj] * sig, rtol=1e-12)
    # the records: each image measurement's row holds its image and point
    obs = block.observations
    assert np.array_equal(obs.image_index[t.record[proj]], t.image[proj])
    assert np.array_equal(obs.point_id[t.record[proj]].astype(str), t.point[proj].astype(str))
    gnss = t.kind.astype(str) == "gnss"
    assert np.array_equal(t.record[gnss], np.arange(layout.n_images))
    np.testing.assert_allclose(t.residual[gnss], t.whitened[gnss] * block.images.sigma_position_m, rtol=1e-12)


def test_the_adjustments_tests_equal_the_consistent_ones_to_first_order(tiny):
    block, layout, graph, spans, sol, keys, B0 = tiny
    lp = sol.linearization_point
    exact = measurement_tests(block, layout, graph, spans, lp, sol.bayes_tree, lp, keys, B0)
    used = measurement_tests(block, layout, graph, spans, sol.values, sol.bayes_tree, lp, keys, B0)
    assert np.array_equal(used.rank, exact.rank)
    np.testing.assert_allclose(used.redundancy, exact.redundancy, rtol=0, atol=LAST_STEP_REDUNDANCY)
    np.testing.assert_allclose(used.whitened, exact.whitened, rtol=0, atol=LAST_STEP_SIGMA)
    # sqrt(T) is a norm of the residuals: it moves by at most their change over the smallest tested eigenvalue
    np.testing.assert_allclose(np.sqrt(used.statistic), np.sqrt(exact.statistic), rtol=0,
                               atol=LAST_STEP_SIGMA / math.sqrt(MIN_REDUNDANCY))
    # and adjust_block's measurement tests are these (from its own start: another path to the same optimum)
    r = adjust_block(block, None, TESTS.with_(bias="strip"))
    mt = r.measurement_tests
    assert np.array_equal(mt.record, exact.record) and np.array_equal(mt.rank, exact.rank)
    np.testing.assert_allclose(mt.redundancy, exact.redundancy, rtol=0, atol=LAST_STEP_REDUNDANCY)
    np.testing.assert_allclose(mt.whitened, exact.whitened, rtol=0, atol=LAST_STEP_SIGMA)
    np.testing.assert_allclose(mt.mdb, exact.mdb, rtol=LAST_STEP_REDUNDANCY)
    # the redundancy numbers are between 0 and 1; a measurement nothing checks is not tested
    red = r.measurement_tests.redundancy
    assert np.nanmin(red) >= -DENSE_ATOL and np.nanmax(red) <= 1.0 + DENSE_ATOL


def test_the_tests_refuse_a_robust_kernel(tiny):
    block = tiny[0]
    layout = make_layout(block, QUIET.with_(robust="huber"))
    with pytest.raises(InputError, match="robust"):
        measurement_tests(block, layout, None, None, None, None, None, [])
    with pytest.raises(InputError, match="robust"):
        snoop(block, None, AdjustOptions(quiet=True, robust="huber"))
    with pytest.raises(InputError, match="robust"):
        AdjustOptions(robust="huber", snoop=True)


def test_the_mdb_has_the_stated_power_in_the_linear_model(tiny):
    """Noise drawn from each measurement's own residual cofactor Q_f, plus the MDB along its least-checked
    direction (whitened): the test rejects with probability 1 - beta, for every controlled measurement."""
    block, layout, graph, spans, sol, keys, B0 = tiny
    lp = sol.linearization_point
    t = measurement_tests(block, layout, graph, spans, lp, sol.bayes_tree, lp, keys, B0)
    A, _, rows, _ = _dense(graph, lp, [int(k) for k in lp.keys()])
    Q = np.eye(len(A)) - A @ np.linalg.solve(A.T @ A, A.T)
    factors = [f for kind in TESTED for f in spans.indices(kind)]
    rng = np.random.default_rng(77)
    draws = 400
    hits = trials = 0
    for n, f in enumerate(factors):
        if not t.controlled[n]:
            continue
        r = slice(rows[f], rows[f + 1])
        q, U = np.linalg.eigh(Q[r, r])
        seen = q >= MIN_REDUNDANCY
        k = int(seen.sum())
        first = int(np.argmax(seen))
        nabla = t.mdb_sigma[n] * U[:, first]
        noise = (rng.normal(size=(draws, len(q))) * np.sqrt(np.maximum(q, 0.0))) @ U.T
        e = noise + Q[r, r] @ nabla
        p = e @ U
        T = np.sum(np.where(seen, p ** 2 / np.maximum(q, MIN_REDUNDANCY), 0.0), axis=1)
        hits += int(np.sum(T > t.critical[k]))
        trials += draws
    lo, hi = _binomial_bounds(trials, 1.0 - BETA)
    assert lo <= hits <= hi, (hits / trials, 1.0 - BETA)


# ----------------------------------------------------------------------------------------- clean flights
@pytest.fixture(scope="module")
def clean_tests():
    """The measurement tests of clean flights (no blunder; the declared sigmas are the simulated ones)."""
    out = []
    for seed in CLEAN_SEEDS:
        r = adjust_block(_small_flight(seed).block, None, TESTS)
        out.append(r.measurement_tests)
    return out


def test_clean_flights_reject_about_alpha(clean_tests):
    controlled = sum(int(t.controlled.sum()) for t in clean_tests)
    rejected = sum(int(t.rejected.sum()) for t in clean_tests)
    assert all(not (t.rejected & ~t.controlled).any() for t in clean_tests)
    lo, hi = _binomial_bounds(controlled, ALPHA)
    assert lo <= rejected <= hi, (rejected, controlled, lo, hi)
    # the p-values are uniform: the fractions below 0.05 and 0.5
    p = np.concatenate([t.p_value[t.controlled] for t in clean_tests])
    assert len(p) == controlled and np.all((p >= 0) & (p <= 1))
    for level in (0.05, 0.5):
        lo, hi = _binomial_bounds(len(p), level)
        assert lo <= int(np.sum(p < level)) <= hi, (level, np.mean(p < level))


def test_clean_flights_mean_statistic_is_the_rank(clean_tests):
    rank = np.concatenate([t.rank for t in clean_tests])
    T = np.concatenate([t.statistic for t in clean_tests])
    kinds = np.concatenate([t.kind.astype(str) for t in clean_tests])
    for k in (1, 2, 3):
        sel = rank == k
        assert sel.sum() > 100, (k, sel.sum())
        se = math.sqrt(2.0 * k / sel.sum())
        assert abs(T[sel].mean() - k) < MEAN_T_Z * se, (k, T[sel].mean(), se)
    # the image measurements of tie points in two images are checked across the epipolar line only (rank 1);
    # those in three or more in both directions (rank 2)
    assert set(rank[np.char.startswith(kinds, "projection")].tolist()) <= {0, 1, 2}
    # Baarda's w of each component is standard normal
    w = np.concatenate([t.w[:, :3].ravel() for t in clean_tests])
    w = w[np.isfinite(w)]
    assert abs(np.mean(w ** 2) - 1.0) < MEAN_T_Z * math.sqrt(2.0 / len(w))


def test_two_view_tie_measurements_have_rank_one():
    block = _small_flight(CLEAN_SEEDS[0]).block
    t = adjust_block(block, None, TESTS).measurement_tests
    tie = t.kind.astype(str) == "projection_tie"
    pid = t.point.astype(str)
    ids, counts = np.unique(pid[tie], return_counts=True)
    views = dict(zip(ids.tolist(), counts.tolist()))
    n_views = np.array([views.get(p, 0) for p in pid])
    two = tie & (n_views == 2)
    assert two.any()
    assert np.all(t.rank[two] == 1)
    # the two measurements of a two-view point see the same misfit: equal statistics
    for p in ids[counts == 2][:10]:
        s = t.statistic[tie & (pid == p)]
        assert abs(s[0] - s[1]) < 1e-3 * max(1.0, s.max())  # to the share of the poses in them


# --------------------------------------------------------------------------------------- planted blunders
def _with_blunders(block, rows, offsets_px):
    from dataclasses import replace

    uv = np.array(block.observations.uv_px, dtype=float)
    uv[rows] += np.asarray(offsets_px, dtype=float)
    return replace(block, observations=replace(block.observations, uv_px=uv))


def _multi_view_tie_rows(block, t, min_views=3):
    """Rows of block.observations of tie measurements of rank 2 whose point is seen in >= min_views images."""
    tie = (t.kind.astype(str) == "projection_tie") & (t.rank == 2)
    pid = block.observations.point_id.astype(str)
    ids, counts = np.unique(pid, return_counts=True)
    views = dict(zip(ids.tolist(), counts.tolist()))
    rows = t.record[tie]
    return rows[np.array([views[p] >= min_views for p in pid[rows]])]


@pytest.fixture(scope="module")
def planted():
    """The first of a few seeds whose clean flight has no false rejection (about one in three has one, at alpha
    0.001 and ~1000 tests): then whatever is rejected after planting comes from the plant."""
    for seed in range(7, 17):
        block = _small_flight(seed).block
        t = adjust_block(block, None, TESTS).measurement_tests
        if not t.rejected.any():
            return block, t, _multi_view_tie_rows(block, t)
    raise AssertionError("no clean flight without a false rejection in 10 seeds")


def test_a_planted_blunder_is_rejected_with_the_largest_statistic(planted):
    block, t, rows = planted
    row = int(rows[len(rows) // 2])
    bad = _with_blunders(block, [row], [[BLUNDER_PX * 0.6, -BLUNDER_PX * 0.8]])
    t2 = adjust_block(bad, None, TESTS).measurement_tests
    n = int(np.flatnonzero((t2.record == row) & np.char.startswith(t2.kind.astype(str), "projection"))[0])
    assert t2.rejected[n]
    assert int(np.nanargmax(t2.statistic)) == n
    assert int(np.nanargmin(t2.p_value)) == n
    assert np.nanmax(np.abs(t2.w[n])) == np.nanmax(np.abs(t2.w[np.char.startswith(t2.kind.astype(str),
                                                                                      "projection")]))
    assert t.mdb[n] < BLUNDER_PX  # the test could see it
    # the residual is the blunder seen through the redundancy (px, opposite sign: adjusted minus measured)
    assert np.linalg.norm(t2.residual[n, :2]) > 0.3 * BLUNDER_PX


def test_snooping_removes_the_planted_blunders_and_maps_rows_to_the_input(planted):
    block, t, rows = planted
    obs = block.observations
    # two blunders in one image: one goes per round (the larger first), so the second is removed from a block
    # that has lost a row before it; a third in another image and point goes in the first round
    img = obs.image_index[rows]
    same = rows[img == np.bincount(img).argmax()]
    first, second = int(same[0]), int(same[-1])
    other = next(int(r) for r in rows if obs.image_index[r] != obs.image_index[first]
                 and obs.point_id[r] not in (obs.point_id[first], obs.point_id[second]))
    assert first < second
    bad = _with_blunders(block, [first, second, other], [[2 * BLUNDER_PX, 0.0], [0.0, BLUNDER_PX],
                                                         [-BLUNDER_PX, BLUNDER_PX]])
    s = snoop(bad, None, QUIET)
    assert s.clean and s.stopped is None
    got = {r.row: r.round for r in s.removed}
    assert {first: 1, other: 1, second: 2}.items() <= got.items(), got
    # beyond the plants at most the odd false alarm of a ~1000-measurement flight (alpha 0.001)
    assert len(got) <= 3 + MAX_FALSE_ALARMS
    assert s.rounds == max(got.values()) + 1  # the last round finds nothing
    for r in s.removed:
        assert r.kind == "projection_tie" and r.image == str(block.images.ids[obs.image_index[r.row]])
        assert r.point == str(obs.point_id[r.row])
        assert r.statistic > chi2_quantile(1.0 - ALPHA, r.rank) and r.p_value < ALPHA and r.w > 3.0
        assert 0.0 < r.redundancy < 1.0 and len(r.residual) == 2
    for r in s.removed:
        if r.row in (first, second, other):
            assert r.rank == 2 and r.mdb < BLUNDER_PX
    # the final block is the input without those rows, in order
    keep = np.setdiff1d(np.arange(len(obs)), list(got))
    assert np.array_equal(s.original_rows, keep)
    assert np.array_equal(s.block.observations.uv_px, bad.observations.uv_px[keep])
    assert not s.result.measurement_tests.rejected.any()


def test_adjust_checked_reports_rows_of_the_input(planted):
    block, t, rows = planted
    row = int(rows[0])
    bad = _with_blunders(block, [row], [[0.0, BLUNDER_PX]])
    r = adjust_checked(bad, None, QUIET.with_(snoop=True))
    removed = [x.row for x in r.snooping.removed]
    assert removed[0] == row and r.snooping.removed[0].round == 1 and len(removed) <= 1 + MAX_FALSE_ALARMS
    for x in r.snooping.removed:  # each names its measurement of the input block
        assert x.point == str(bad.observations.point_id[x.row])
        assert x.image == str(bad.images.ids[bad.observations.image_index[x.row]])
    assert r.snooping.result is None  # not kept twice
    mt = r.measurement_tests
    proj = np.char.startswith(mt.kind.astype(str), "projection")
    assert not set(removed) & set(mt.record[proj].tolist())
    full = adjust_block(bad, None, TESTS).measurement_tests
    full_rows = full.record[np.char.startswith(full.kind.astype(str), "projection")]
    assert sorted(mt.record[proj].tolist() + removed) == sorted(full_rows.tolist())
    obs = bad.observations
    assert np.array_equal(obs.image_index[mt.record[proj]], mt.image[proj])  # rows of the input block
    assert np.array_equal(obs.point_id[mt.record[proj]].astype(str), mt.point[proj].astype(str))
    assert not set(removed) & set(np.asarray(r.residual_arrays["projection_obs_rows"]).tolist())
    # without snooping nothing is tested or removed
    plain = adjust_checked(bad, None, QUIET)
    assert plain.snooping is None and plain.measurement_tests is None


def test_snooping_stops_when_the_declared_sigmas_are_wrong():
    from dataclasses import replace

    block = _small_flight(8).block
    optimistic = replace(block, observations=replace(block.observations,
                                                     sigma_px=block.observations.sigma_px / 4.0))
    s = snoop(optimistic, None, QUIET)
    n_removed = sum(r.kind.startswith("projection") for r in s.removed)
    assert s.stopped is not None and "sigma0" in s.stopped and not s.clean
    assert n_removed <= MAX_REMOVED_FRACTION * len(block.observations)
    r = adjust_checked(optimistic, None, QUIET.with_(snoop=True))
    assert any("data snooping stopped" in w for w in r.warnings)


class _Stats:
    """The fields of MeasurementTests that significance() reads."""

    def __init__(self, T, rank):
        self.statistic = np.asarray(T, dtype=float)
        self.rank = np.asarray(rank, dtype=np.int64)
        self.controlled = self.rank > 0
        self.p_value = np.array([float(chi2_sf(x, k)) if k else np.nan for x, k in zip(self.statistic, self.rank)])

    def __len__(self):
        return len(self.statistic)


#: -log p of the asymptotic form against a closed form, where p underflows (absolute, in nepers).
LOG_P_ATOL = 1e-2


def test_significance_keeps_huge_statistics_ordered():
    """-log p for the ranking of data snooping: exact while p is a float, and where p underflows to 0 (T of a
    50-sigma blunder) still growing with T, not tied."""
    T = np.geomspace(1.0, 1e6, 400)
    for k in (1, 2, 3):
        s = significance(_Stats(T, np.full(len(T), k)))
        assert np.all(np.isfinite(s))
        assert np.all(np.diff(s) > -LOG_P_ATOL), k  # increasing (to the asymptotic form's accuracy at the switch)
        assert s[-1] > s[len(T) // 2] + 1e5  # far beyond the 690 of -log(1e-300)
        h = T / 2.0
        if k == 2:  # exact: p = exp(-T/2)
            np.testing.assert_allclose(s, h, rtol=0, atol=LOG_P_ATOL)
        if k == 1:  # p = erfc(sqrt(h)) ~ exp(-h) / sqrt(pi h) (1 - 1 / (2 h)): -log p beyond h = 50
            far = h > 50
            ref = h + 0.5 * np.log(np.pi * h) - np.log1p(-0.5 / h + 0.75 / h ** 2)
            np.testing.assert_allclose(s[far], ref[far], rtol=0, atol=LOG_P_ATOL)
    s = significance(_Stats([5.0, np.nan, 3.0], [2, 0, 1]))
    assert s[1] == -np.inf and np.isfinite(s[[0, 2]]).all()


def test_a_large_blunder_does_not_take_its_points_good_measurements(planted):
    """A 60 px blunder (120 sigma) in a point seen three times inflates the other two far beyond any p-value a
    float holds; they must stay: only the most significant of the point goes."""
    block, t, rows = planted
    pid = block.observations.point_id.astype(str)
    ids, counts = np.unique(pid, return_counts=True)
    views = dict(zip(ids.tolist(), counts.tolist()))
    row = int(next(r for r in rows if views[pid[r]] == 3))
    bad = _with_blunders(block, [row], [[36.0, 48.0]])
    t2 = adjust_block(bad, None, TESTS).measurement_tests
    same = (t2.point.astype(str) == pid[row]) & np.char.startswith(t2.kind.astype(str), "projection")
    assert same.sum() == 3 and np.all(t2.p_value[same] == 0.0)  # all three beyond a float
    s = snoop(bad, None, QUIET)
    point_rows = set(np.flatnonzero(pid == pid[row]).tolist())
    gone = [r.row for r in s.removed if r.row in point_rows]
    assert gone == [row], gone


def _gcp_off(block, metres_sigma: float = 20.0):
    """``block`` with one GCP's surveyed height off by ``metres_sigma`` of its sigma (0.6 m); (block, points row)."""
    from dataclasses import replace

    pts = block.points
    j = int(np.flatnonzero(pts.role == "gcp")[len(pts.ids) // 4])
    xyz = np.array(pts.xyz_l, dtype=float)
    xyz[j, 2] += metres_sigma * pts.sigma_m[j, 2]
    return replace(block, points=replace(pts, xyz_l=xyz)), j


def test_a_gcp_whose_survey_is_wrong_becomes_a_check_point(planted):
    block = planted[0]
    bad, j = _gcp_off(block)
    pid = str(block.points.ids[j])
    s = snoop(bad, None, QUIET)
    gcp = [r for r in s.removed if r.kind == "gcp_prior"]
    assert len(gcp) == 1 and gcp[0].row == j and gcp[0].point == pid and gcp[0].image == ""
    assert gcp[0].rank == 3 and len(gcp[0].residual) == 3 and gcp[0].p_value < ALPHA
    assert s.block.points.role[j] == "check" and s.clean
    # the stated rule: the coordinate goes only in a round where none of the point's image measurements is rejected
    assert all(r.round < gcp[0].round for r in s.removed if r.kind.startswith("projection") and r.point == pid)
    assert not s.result.measurement_tests.rejected.any()
    from iso.adjust.export import checks_text, flagged_rows

    r = adjust_checked(bad, None, QUIET.with_(snoop=True))
    assert f"GCPs made check points: {pid}" in "\n".join(checks_text(r))
    row = next(x for x in flagged_rows(r) if x[2] == "gcp_prior")
    assert row[1] == "made check point" and row[5] == ""  # no line of observations.csv


def test_a_wrong_gcp_survey_costs_no_good_image_measurement(planted):
    block = planted[0]
    bad, j = _gcp_off(block)
    s = snoop(bad, None, QUIET)
    pid = str(block.points.ids[j])
    assert not [r.row for r in s.removed if r.kind.startswith("projection") and r.point == pid]


def test_snooping_with_applied_sigmas_keeps_the_good_measurements(planted):
    from dataclasses import replace

    block, t, rows = planted
    blunders = [int(rows[3]), int(rows[200])]
    bad = _with_blunders(block, blunders, [[BLUNDER_PX, 0.0], [0.0, -BLUNDER_PX]])
    bad = replace(bad, observations=replace(bad.observations, sigma_px=bad.observations.sigma_px / 2.0))
    r = adjust_checked(bad, None, QUIET.with_(snoop=True, estimate_sigmas="apply"))
    removed = [x.row for x in r.snooping.removed if x.kind.startswith("projection")]
    assert set(blunders) <= set(removed)
    assert len(removed) <= len(blunders) + MAX_FALSE_ALARMS, len(removed)
    image = next(c for c in r.variance.components if c.name.startswith("image:"))
    assert abs(image.factor - 2.0) < 3.0 * image.sigma_of_factor, image


def test_snooping_cut_at_max_rounds_returns_the_block_it_adjusted(planted):
    block, t, rows = planted
    obs = block.observations
    img = obs.image_index[rows]
    same = rows[img == np.bincount(img).argmax()][:3]
    bad = _with_blunders(block, same, [[BLUNDER_PX, 0.0]] * len(same))
    s = snoop(bad, None, QUIET, max_rounds=1)
    assert not s.clean and s.rounds == 1
    mt = s.result.measurement_tests
    proj = np.char.startswith(mt.kind.astype(str), "projection")
    # the result's records are rows of the returned block, and original_rows map them to the input
    assert mt.record[proj].max() < len(s.block.observations), "the result has rows the returned block lacks"
    assert np.array_equal(s.block.observations.point_id[mt.record[proj]].astype(str), mt.point[proj].astype(str))
    assert np.array_equal(bad.observations.point_id[s.original_rows[mt.record[proj]]].astype(str),
                          mt.point[proj].astype(str))


@pytest.mark.slow
def test_a_blunder_of_the_mdb_is_found_with_the_stated_power():
    """End to end: per seed, a tie measurement of rank 2 (the middle one of a fixed order), its MDB along its
    least-checked direction from the clean adjustment (direction from the dense cofactor of that measurement), then
    the adjustment again with that blunder: rejected in about 1 - beta of the seeds."""
    seeds = range(300, 400)
    hits = 0
    for seed in seeds:
        flight = _small_flight(seed, n_strips=2, images_per_strip=5, obs_per_image=30)
        block = flight.block
        options = QUIET
        layout = make_layout(block, options)
        state, _ = initial_state(block, layout)
        graph, spans = build_graph(block, layout)
        keys = shared_keys(layout)
        sol = solve(graph, values_from_state(layout, state), keys, options)
        lp = sol.linearization_point
        t = measurement_tests(block, layout, graph, spans, lp, sol.bayes_tree, lp, keys)
        rows = _multi_view_tie_rows(block, t)
        row = int(rows[len(rows) // 2])
        n = int(np.flatnonzero((t.record == row) & (t.kind.astype(str) == "projection_tie"))[0])
        A, _, frows, _ = _dense(graph, lp, [int(k) for k in lp.keys()])
        f = list(spans.indices("projection_tie"))[n - spans.count("projection_gcp")]
        r = slice(frows[f], frows[f + 1])
        Q = np.eye(2) - A[r] @ np.linalg.solve(A.T @ A, A[r].T)
        q, U = np.linalg.eigh(Q)
        nabla_px = t.mdb_sigma[n] * U[:, 0] * block.observations.sigma_px[row]
        t2 = adjust_block(_with_blunders(block, [row], [nabla_px]), None, TESTS).measurement_tests
        m = np.flatnonzero((t2.record == row) & (t2.kind.astype(str) == "projection_tie"))[0]
        hits += bool(t2.rejected[m])
    lo, hi = _binomial_bounds(len(seeds), 1.0 - BETA)
    assert lo <= hits <= hi, hits / len(seeds)

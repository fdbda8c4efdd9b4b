"""The ISO solver: the same minimum as the reference LM (tests/unit/lm_reference.py), damping when a Gauss-Newton step fails, clear errors."""

import gtsam
import numpy as np
import pytest

from iso.adjust.graph import build_graph
from iso.adjust.init import initial_state
from iso.adjust.layout import make_layout
from iso.adjust.marginals import shared_keys
from iso.adjust.options import AdjustOptions
from iso.adjust.solve import check_keys, solve
from iso.adjust.values import values_from_state
from iso.errors import InputError, NumericalError
from iso.adjust.keys import bias_key, point_key, pose_key
from tests.unit.lm_reference import levenberg_marquardt

from tests.unit.adjust_synthetic import make_iso_flight

#: Two optimisers at the same minimum: relative agreement of chi², and of every variable (tangent norm).
SAME_MINIMUM_REL = 1e-7
SAME_VALUES_TANGENT = 1e-6
QUIET = AdjustOptions(quiet=True)


@pytest.fixture(scope="module")
def problem():
    flight = make_iso_flight(np.random.default_rng(21), n_strips=2, images_per_strip=5, obs_per_image=40,
                             lever_arm_sigma_m=0.02)
    layout = make_layout(flight.block, AdjustOptions(bias="strip"))
    state, _ = initial_state(flight.block, layout)
    graph, _ = build_graph(flight.block, layout)
    return graph, values_from_state(layout, state), shared_keys(layout)


def test_same_minimum_as_the_reference_lm(problem):
    graph, values, keys = problem
    sol = solve(graph, values, keys, QUIET.with_(abs_tol=1e-8))
    ref, _ = levenberg_marquardt(graph, values, rel_tol=1e-12, abs_tol=1e-12, max_iterations=100)
    assert sol.trace.converged and sol.trace.final_error < sol.trace.initial_error
    assert sol.trace.final_error == pytest.approx(graph.error(ref), rel=SAME_MINIMUM_REL)
    delta = ref.localCoordinates(sol.values)
    assert max(np.abs(delta.at(int(k))).max() for k in ref.keys()) < SAME_VALUES_TANGENT
    # the kept factorisation is undamped, at the last linearisation point, shared keys in the root clique
    root = sol.bayes_tree.roots()[0].conditional()
    assert set(keys) <= {int(k) for k in root.keys()}
    assert set(int(k) for k in list(root.keys())[-len(keys):]) == set(keys)  # eliminated last
    assert graph.error(sol.linearization_point) >= sol.trace.final_error


def test_values_are_not_modified(problem):
    graph, values, keys = problem
    before = graph.error(values)
    solve(graph, values, keys, QUIET)
    assert graph.error(values) == before


def _atan_graph(target: float):
    """One scalar x with error atan(x) - target: Gauss-Newton from far away overshoots."""
    def error(this, v, H):
        x = v.atVector(this.keys()[0])[0]
        if H is not None:
            H[0] = np.array([[1.0 / (1.0 + x * x)]])
        return np.array([np.arctan(x) - target])

    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, 0.01), [bias_key(0)], error))
    values = gtsam.Values()
    values.insert(bias_key(0), np.array([10.0]))
    return graph, values


def test_a_failed_gauss_newton_step_is_damped():
    graph, values = _atan_graph(0.0)
    sol = solve(graph, values, [], QUIET.with_(abs_tol=1e-12))
    assert sol.values.atVector(bias_key(0))[0] == pytest.approx(0.0, abs=1e-6)
    assert sum(r.rejected_trials for r in sol.trace.iterations) > 0
    assert sol.trace.iterations[-1].damping == 0.0  # back to Gauss-Newton at the end


def test_no_convergence_is_a_numerical_error():
    graph, values = _atan_graph(0.0)
    with pytest.raises(NumericalError, match="no convergence in 2 iterations"):
        solve(graph, values, [], QUIET.with_(max_iterations=2))


def test_missing_and_unused_keys_are_clear_errors(problem):
    graph, values, keys = problem
    missing = gtsam.Values(values)
    missing.erase(point_key(0))
    with pytest.raises(InputError, match=r"ground point 0 \(p0\), which is not in the Values \(missing key\)"):
        check_keys(graph, missing)
    extra = gtsam.Values(values)
    extra.insert(pose_key(999), gtsam.Pose3())
    with pytest.raises(InputError, match=r"no factor constrains pose of image 999"):
        solve(graph, extra, keys, QUIET)


def test_a_factor_listing_a_key_twice_is_a_clear_error():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.BetweenFactorPoint3(point_key(1), point_key(1), np.zeros(3), gtsam.noiseModel.Unit.Create(3)))
    values = gtsam.Values()
    values.insertPoint3(point_key(1), np.zeros(3))
    with pytest.raises(InputError, match="more than once"):
        check_keys(graph, values)


def test_an_unconstrained_direction_is_a_numerical_error_naming_the_variable():
    # a point seen by one camera only: its depth is free
    cal = gtsam.Cal3DS2(1000.0, 1000.0, 0.0, 500.0, 500.0, 0.0, 0.0, 0.0, 0.0)
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(pose_key(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
    graph.add(gtsam.GenericProjectionFactorCal3DS2(np.array([510.0, 490.0]), gtsam.noiseModel.Isotropic.Sigma(2, 1.0),
                                                   pose_key(0), point_key(0), cal))
    values = gtsam.Values()
    values.insert(pose_key(0), gtsam.Pose3())
    values.insertPoint3(point_key(0), np.array([1.0, -1.0, 100.0]))
    with pytest.raises(NumericalError, match=r"singular \(indeterminate near ground point 0 \(p0\)\)"):
        solve(graph, values, [], QUIET)



def test_stopping_after_a_step_leaves_less_than_the_tolerance_to_gain():
    # a block where the loop stops after a step on the extrapolated remaining decrease (no confirming
    # elimination); what it leaves is below abs_tol, measured against a tightly converged reference
    flight = make_iso_flight(np.random.default_rng(31), n_strips=3, images_per_strip=5, obs_per_image=40,
                             lever_arm_sigma_m=0.02)
    layout = make_layout(flight.block, AdjustOptions(bias="strip"))
    state, _ = initial_state(flight.block, layout)
    graph, _ = build_graph(flight.block, layout)
    values, keys = values_from_state(layout, state), shared_keys(layout)
    sol = solve(graph, values, keys, QUIET)
    assert sol.trace.reason.startswith("decrease")
    tight = solve(graph, values, keys, QUIET.with_(abs_tol=1e-10, rel_tol=1e-14))
    assert 0.0 <= sol.trace.final_error - tight.trace.final_error <= QUIET.abs_tol
    assert len(sol.trace.iterations) < len(tight.trace.iterations)

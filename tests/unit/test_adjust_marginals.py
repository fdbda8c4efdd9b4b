"""Marginals from the solver's Bayes tree: the root clique's joint covariance equals GTSAM's Marginals, the other
variables too, and the conversions to boundary units are right."""

import gtsam
import numpy as np
import pytest

from iso.adjust.graph import build_graph
from iso.adjust.init import initial_state
from iso.adjust.layout import make_layout
from iso.adjust.marginals import (correlation, joint_covariance, pose_covariance_photo, recover_joint,
                                  recover_covariances, shared_keys)
from iso.adjust.options import AdjustOptions
from iso.adjust.solve import solve
from iso.adjust.values import values_from_state
from iso.errors import NumericalError
from iso.adjust.keys import bias_key, point_key, pose_key
from iso.geometry.rotations import F_CV_PHOTO

from tests.unit.adjust_synthetic import make_iso_flight

#: Two computations of one covariance agree to rounding (relative to its largest element).
SAME_COV_REL = 1e-9


def _solved(bias, gnss_shift=True):
    flight = make_iso_flight(np.random.default_rng(31), n_strips=3, images_per_strip=5, obs_per_image=40,
                             lever_arm_sigma_m=0.02, bias_start_sigma_deg=0.005, bias_walk_deg_per_sqrt_s=0.001)
    layout = make_layout(flight.block, AdjustOptions(bias=bias, gnss_shift=gnss_shift))
    state, _ = initial_state(flight.block, layout)
    graph, _ = build_graph(flight.block, layout)
    keys = shared_keys(layout)
    sol = solve(graph, values_from_state(layout, state), keys, AdjustOptions(quiet=True))
    return graph, sol, keys, layout


def _marginals_joint(graph, values, keys):
    joint = gtsam.Marginals(graph, values).jointMarginalCovariance(keys)
    return np.block([[joint.at(a, b) for b in keys] for a in keys])


@pytest.mark.parametrize("bias", ["strip", "random-walk"])
def test_root_clique_covariance_equals_gtsam_marginals(bias):
    graph, sol, keys, _ = _solved(bias)
    ours = joint_covariance(sol.bayes_tree, sol.linearization_point, keys)
    ref = _marginals_joint(graph, sol.linearization_point, keys)
    assert ours.shape == ref.shape == (3 * len(keys),) * 2
    np.testing.assert_allclose(ours, ref, rtol=0, atol=SAME_COV_REL * np.abs(ref).max())


def test_other_variables_through_the_bayes_tree():
    graph, sol, keys, layout = _solved("random-walk")
    values = sol.linearization_point
    query = [keys[0], bias_key(4), pose_key(3), point_key(7)]
    ref = _marginals_joint(graph, values, query)
    ours = joint_covariance(sol.bayes_tree, values, query)  # GTSAM's joint marginal (not all in the root)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=SAME_COV_REL * np.abs(ref).max())
    # top-down recovery: every knot and pose, and their cross-covariance with the shared keys
    wanted = [bias_key(k) for k in range(layout.n_bias)] + [pose_key(i) for i in range(layout.n_images)]
    cov, cross = recover_covariances(sol.bayes_tree, values, wanted, keys)
    assert set(cov) == set(wanted)
    marg = gtsam.Marginals(graph, values)
    for key in (bias_key(0), bias_key(4), bias_key(layout.n_bias - 1), pose_key(0), pose_key(layout.n_images - 1)):
        joint = _marginals_joint(graph, values, [key] + keys)
        d = cov[key].shape[0]
        np.testing.assert_allclose(cov[key], marg.marginalCovariance(key), rtol=0,
                                   atol=SAME_COV_REL * np.abs(joint).max())
        np.testing.assert_allclose(cross[key], joint[:d, d:], rtol=0, atol=SAME_COV_REL * np.abs(joint).max())
    with pytest.raises(NumericalError, match="not a variable"):
        joint_covariance(sol.bayes_tree, values, [bias_key(10_000)])


def test_pose_covariance_in_photo_axes_and_local_frame():
    graph, sol, _, _ = _solved("none", gnss_shift=False)
    pose = sol.linearization_point.atPose3(pose_key(2))
    R_k2l = pose.rotation().matrix()
    raw = gtsam.Marginals(graph, sol.linearization_point).marginalCovariance(pose_key(2))
    cov = pose_covariance_photo(raw, R_k2l)
    # sample GTSAM's tangent (w, v) and measure the photo-axes rotation vector and the local centre directly
    rng = np.random.default_rng(0)
    R_c2l = R_k2l @ F_CV_PHOTO
    rot, centre = [], []
    for x in rng.multivariate_normal(np.zeros(6), raw, 2000):
        p = pose.retract(x)
        d = R_c2l.T @ p.rotation().matrix() @ F_CV_PHOTO
        rot.append([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])
        centre.append(p.translation() - pose.translation())
    sample = np.cov(np.column_stack([np.array(rot) / 2.0, centre]).T)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), np.sqrt(np.diag(sample)), rtol=0.08)


def test_correlation():
    c = correlation(np.array([[4.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(c, [[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 0.0]])


#: First-order bound on the relative change of a covariance when the linearisation point moves by a small step:
#: the Jacobians change by (rotation step, rad) + (translation step / object distance), the covariance (an inverse
#: of J^T J) by at most a few times that; 10 is the margin.
FIRST_ORDER_MARGIN = 10.0


def test_marginal_from_the_previous_factorisation_is_the_estimates_to_first_order():
    # the solver stops after a step whose extrapolated remaining decrease is below tolerance, keeping the
    # factorisation the step came from: the kept tree is one step away from the returned values
    flight = make_iso_flight(np.random.default_rng(31), n_strips=3, images_per_strip=5, obs_per_image=40,
                             lever_arm_sigma_m=0.02)
    layout = make_layout(flight.block, AdjustOptions(bias="strip"))
    state, _ = initial_state(flight.block, layout)
    graph, _ = build_graph(flight.block, layout)
    keys = shared_keys(layout)
    sol = solve(graph, values_from_state(layout, state), keys, AdjustOptions(quiet=True))
    assert sol.trace.reason.startswith("decrease")
    step = sol.linearization_point.localCoordinates(sol.values)
    rot = max(np.abs(step.at(pose_key(i))[:3]).max() for i in range(layout.n_images))
    trans = max(np.abs(step.at(pose_key(i))[3:]).max() for i in range(layout.n_images))
    trans = max([trans] + [np.abs(step.at(point_key(j))).max() for j in range(layout.n_points)])
    assert rot + trans > 0.0  # the last step was taken: the tree is not at the returned values
    centres = np.array([sol.values.atPose3(pose_key(i)).translation() for i in range(layout.n_images)])
    points = np.array([sol.values.atPoint3(point_key(j)) for j in range(layout.n_points)])
    distance = centres[:, 2].mean() - points[:, 2].mean()
    bound = FIRST_ORDER_MARGIN * (rot + trans / distance)
    ours = joint_covariance(sol.bayes_tree, sol.values, keys)
    ref = _marginals_joint(graph, sol.values, keys)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=max(bound, SAME_COV_REL) * np.abs(ref).max())


@pytest.mark.parametrize("bias", ["strip", "random-walk"])
def test_joint_covariance_of_every_factors_keys_equals_gtsam_marginals(bias):
    """recover_joint: the joint covariance of the keys of each factor (pose and point of a projection, pose and bias
    knot of an attitude factor...) with the shared keys, as GTSAM's joint marginals give it."""
    graph, sol, keys, layout = _solved(bias)
    values = sol.linearization_point
    shared = set(keys)
    groups = []
    for i in range(graph.size()):
        own = tuple(int(k) for k in graph.at(i).keys() if int(k) not in shared)
        if own and own not in groups:
            groups.append(own)
    rng = np.random.default_rng(0)
    pick = [groups[n] for n in sorted(rng.choice(len(groups), size=25, replace=False))]
    ours = recover_joint(sol.bayes_tree, values, pick, keys)
    marginals = gtsam.Marginals(graph, values)
    for g, block in zip(pick, ours):
        q = list(g) + list(keys)
        joint = marginals.jointMarginalCovariance(q)
        ref = np.block([[joint.at(a, b) for b in q] for a in q])
        np.testing.assert_allclose(block, ref, rtol=0, atol=SAME_COV_REL * np.abs(ref).max())
    assert any(len(g) == 2 for g in pick)  # pose and point together, not only single keys

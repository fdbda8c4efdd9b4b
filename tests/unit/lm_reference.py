"""Test support (not in the package): a small Levenberg-Marquardt loop over ``graph.linearize(values)``, the
*reference* optimiser, not the pipeline's.

What it is for: the ISO adjustment does not use :func:`levenberg_marquardt`; :func:`iso.adjust.solve.solve` has
its own loop, because it must order the shared keys last and keep its final factorisation (the boresight marginal
is then free) and stops on an extrapolated decrease. It is an independent, textbook implementation
(GTSAM's stopping rule, optional ``diag(J^T J)`` damping, a callback per step) against which the tests check that
the ISO solver reaches the same minimum (tests/unit/test_adjust_solve.py), and that the custom factors give
consistent estimates and marginals on small graphs (tests/unit/test_optimize.py). It returns the ISO solver's records
(:class:`iso.adjust.solve.LMIteration`, :class:`iso.adjust.solve.LMTrace`). Solver features belong in
:mod:`iso.adjust.solve`; this loop stays textbook.

Why not ``gtsam.LevenbergMarquardtOptimizer``: with Python ``CustomFactor``s in the graph its cost per iteration
grows faster than the graph (the issue attributes it to the Values being copied for each Python callback; not
verified here). Measured on simulated blocks with two
CustomFactors per image: 100 images 0.11 s here vs 0.16 s, 400 images (10 700 factors) 0.49 s vs 1.27 s, same
minimum; on tiny graphs GTSAM's is faster by a millisecond or two. This loop linearises once per iteration,
damps the linear system with ``lambda I`` (or ``lambda diag(J^T J)``) by adding one Jacobian factor per variable,
solves it with GTSAM's sparse multifrontal elimination (COLAMD ordering, computed once) and accepts a step when
the nonlinear error decreases. Convergence is GTSAM's rule: relative or absolute decrease of the error below
``rel_tol`` / ``abs_tol``, or the error below ``error_tol``. The error is GTSAM's: half the sum of squared
whitened residuals (after robust kernels).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from iso.adjust.keys import check_graph_keys, describe_key
from iso.adjust.solve import LMIteration, LMTrace
from iso.errors import InputError, NumericalError


def _non_finite_factor(graph, values) -> str:
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        try:
            err = f.error(values)
        except RuntimeError as exc:
            return f"factor {i} on {_keys_text(f)} failed: {exc}"
        if not math.isfinite(err):
            return f"factor {i} on {_keys_text(f)} has error {err}"
    return "no single factor is non-finite"


def _keys_text(factor) -> str:
    return ", ".join(describe_key(k) for k in factor.keys())


def _error(graph, values, what: str) -> float:
    try:
        err = float(graph.error(values))
    except RuntimeError as exc:
        raise NumericalError(f"evaluating the graph {what} failed: {exc}") from exc
    return err


def _solver_message(exc: Exception) -> str:
    text = str(exc)
    # GTSAM names the variable as "... near variable <key> ..."; translate it.
    for word in text.replace(",", " ").replace(".", " ").split():
        if word.isdigit() and int(word) > 1 << 56:
            return text.replace(word, describe_key(int(word)))
    return text


def levenberg_marquardt(graph, values, *, max_iterations: int = 100, rel_tol: float = 1e-5,
                        abs_tol: float = 1e-5, error_tol: float = 0.0, lambda_initial: float = 1e-5,
                        lambda_max: float = 1e10, diagonal_damping: bool = False,
                        require_convergence: bool = True,
                        callback: Callable[[LMIteration, object], None] | None = None):
    """Minimise ``graph.error`` from ``values`` -> ``(values, LMTrace)``; ``values`` itself is not modified.

    ``callback(record, values)`` is called after every accepted step. Raises InputError if the graph and the
    Values do not fit (:func:`iso.adjust.keys.check_graph_keys`), NumericalError if the error is not finite, the linear
    solve fails, or (with ``require_convergence``) ``max_iterations`` pass without convergence. When no damped step
    can lower the error any more (damping above ``lambda_max``) the point is a minimum to rounding: converged.
    """
    import gtsam

    if max_iterations < 1:
        raise InputError(f"max_iterations must be >= 1, got {max_iterations}")
    t0 = time.perf_counter()
    check_graph_keys(graph, values)
    err = _error(graph, values, "at the initial values")
    if not math.isfinite(err):
        raise NumericalError(f"initial error is not finite: {_non_finite_factor(graph, values)}")
    initial = err
    zero = values.zeroVectors()
    dims = [(int(k), zero.at(int(k)).size) for k in values.keys()]
    lam, nu = float(lambda_initial), 2.0
    ordering = None
    records: list[LMIteration] = []
    converged, reason = False, f"{max_iterations} iterations without convergence"

    for it in range(1, max_iterations + 1):
        try:
            linear = graph.linearize(values)
        except RuntimeError as exc:
            raise NumericalError(f"linearising the graph failed at iteration {it}: {exc}") from exc
        diag = _hessian_diagonal(linear, dims) if diagonal_damping else None
        err_model0 = linear.error(zero)
        rejected = 0
        stop = None
        while True:
            damped = linear.clone()
            for key, d in dims:
                scale = np.full(d, math.sqrt(lam))
                if diag is not None:
                    scale = np.sqrt(lam * np.clip(diag[key], 1e-6, 1e32))
                damped.add(gtsam.JacobianFactor(key, np.diag(scale), np.zeros(d), gtsam.noiseModel.Unit.Create(d)))
            if ordering is None:
                ordering = gtsam.Ordering.ColamdGaussianFactorGraph(damped)
            try:
                delta = damped.optimize(ordering)
            except RuntimeError as exc:
                raise NumericalError(f"linear solve failed at iteration {it}: {_solver_message(exc)}") from exc
            model_decrease = err_model0 - linear.error(delta)
            trial = values.retract(delta)
            new_err = _error(graph, trial, f"at iteration {it}")
            if math.isfinite(new_err) and new_err < err and model_decrease > 0:
                rho = (err - new_err) / model_decrease
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            if rejected == 0 and (model_decrease <= abs_tol or model_decrease <= rel_tol * err):
                # Even the least-damped step of this linearisation promises less than the tolerance.
                stop = f"predicted decrease {model_decrease:.3g} below tolerance"
                break
            rejected += 1
            lam *= nu
            nu *= 2.0
            if lam > lambda_max:
                stop = "no damped step lowers the error (a minimum to rounding)"
                break
        if stop is not None:
            records.append(LMIteration(it, err, lam, 0.0, rejected, time.perf_counter() - t0))
            converged, reason = True, stop
            break
        decrease = err - new_err
        values, err = trial, new_err
        rec = LMIteration(it, err, lam, float(delta.norm()), rejected, time.perf_counter() - t0)
        records.append(rec)
        if callback is not None:
            callback(rec, values)
        if err <= error_tol:
            converged, reason = True, f"error {err:.6g} <= error_tol"
            break
        if decrease <= abs_tol or decrease <= rel_tol * (err + decrease):
            converged, reason = True, f"decrease {decrease:.3g} below tolerance"
            break

    trace = LMTrace(initial, err, tuple(records), converged, reason, time.perf_counter() - t0)
    if not converged and require_convergence:
        raise NumericalError(f"Levenberg-Marquardt: {reason} (error {initial:.6g} -> {err:.6g})")
    return values, trace


def _hessian_diagonal(linear, dims) -> dict[int, np.ndarray]:
    """Diagonal of J^T J per key, from the whitened Jacobian blocks of every factor."""
    out = {key: np.zeros(d) for key, d in dims}
    for i in range(linear.size()):
        f = linear.at(i)
        if f is None:
            continue
        A, _ = f.jacobian()
        col = 0
        for k in f.keys():
            d = out[int(k)].size
            out[int(k)] += np.sum(A[:, col:col + d] ** 2, axis=0)
            col += d
    return out

"""The ISO side of ``scripts/bench_adjust.py``: the whole ISO calibration timed stage by stage, with its memory,
optionally under cProfile, and a watcher that keeps the stages of a run the benchmark had to stop.

Blocks, tolerances and the memory probes are shared with the baselines (``scripts/bench_common.py``).
"""

from __future__ import annotations

import time

import numpy as np

from bench_common import MAX_ITERATIONS, REL_TOL, memory_kib

#: Functions listed by the ISO profile.
PROFILE_TOP = 25
#: Stages of ``result.timing_s`` that make up the set-up before the solve.
ISO_BUILD_STAGES = ("layout", "init", "build")
#: Stages after the boresight marginal (state read-back, bias covariances, residuals): reported, not in the ratio.
ISO_REST_STAGES = ("state", "marginal_extra", "residuals")


def watch_iso_stages(progress_file) -> bool:
    """Append each stage of the ISO pipeline, as it ends, to ``progress_file`` (JSON lines: stage, seconds, memory;
    and the solver's trace: iterations, errors).

    The benchmark stops an ISO run that takes too long; this keeps the stages it finished. It wraps the
    pipeline's stage clock (``iso.adjust.pipeline._Clock.lap``) and its ``solve`` without changing what they do
    or measure; False if the clock is not there.
    """
    import json

    from iso.adjust import pipeline

    clock = getattr(pipeline, "_Clock", None)
    if clock is None or not hasattr(clock, "lap"):
        return False
    lap = clock.lap

    def lap_and_log(self, name: str) -> None:
        lap(self, name)
        with open(progress_file, "a") as fh:
            fh.write(json.dumps({"stage": name, "s": self.timing[name], **memory_kib()}) + "\n")

    clock.lap = lap_and_log
    solve = getattr(pipeline, "solve", None)
    if solve is not None:
        def solve_and_log(*args, **kwargs):
            solution = solve(*args, **kwargs)
            trace = solution.trace
            with open(progress_file, "a") as fh:
                fh.write(json.dumps({"trace": {
                    "iterations": len(trace.iterations), "initial_error": float(trace.initial_error),
                    "final_error": float(trace.final_error),
                    "rejected_steps": int(sum(it.rejected_trials for it in trace.iterations))}}) + "\n")
            return solution

        pipeline.solve = solve_and_log
    return True


def iso_calibration(block, *, rel_tol: float = REL_TOL, max_iterations: int = MAX_ITERATIONS,
                    true_boresight_deg=None, profile: bool = False) -> dict:
    """The whole ISO calibration of ``block`` (``iso.adjust.calibrate_iso``) -> its timings, iterations, cost.

    ``build_s`` = layout + init + build of ``result.timing_s``; ``solve_s``; ``marginal_s`` (the joint marginal
    of the shared keys, boresight included); ``rest_s`` the stages after it; ``call_s`` the whole call. With
    ``true_boresight_deg`` the boresight error in units of its σ is reported (a check that it worked). With
    ``profile`` the call runs under cProfile and ``profile`` holds the top functions by own time.
    """
    from iso.adjust import AdjustOptions, calibrate_iso  # ImportError while iso.adjust is not there

    options = AdjustOptions(rel_tol=rel_tol, max_iterations=max_iterations, quiet=True)
    profiler = None
    if profile:
        import cProfile

        profiler = cProfile.Profile()
        profiler.enable()
    t0 = time.perf_counter()
    result = calibrate_iso(block, options)
    call = time.perf_counter() - t0
    if profiler is not None:
        profiler.disable()
    timing = {k: float(v) for k, v in result.timing_s.items()}
    trace = result.trace
    mount = result.mounts[0]
    out = {"build_s": sum(timing.get(k, 0.0) for k in ISO_BUILD_STAGES), "solve_s": timing["solve"],
           "marginal_s": timing["marginal"], "rest_s": sum(timing.get(k, 0.0) for k in ISO_REST_STAGES),
           "call_s": call, "timing_s": timing, "iterations": len(trace.iterations),
           "rejected_steps": int(sum(it.rejected_trials for it in trace.iterations)),
           "initial_error": float(trace.initial_error), "final_error": float(trace.final_error),
           "sigma0": float(result.sigma0), "converged": bool(result.converged),
           "boresight_deg": mount.boresight_deg.tolist(), "sigma_boresight_deg": mount.sigma_boresight_deg.tolist(),
           "dof": int(result.dof), "observations": int(result.n_observations)}
    out["total_s"] = out["build_s"] + out["solve_s"] + out["marginal_s"]
    if true_boresight_deg is not None:
        err = mount.boresight_deg - np.asarray(true_boresight_deg, dtype=float)
        out["boresight_error_sigmas"] = (err / mount.sigma_boresight_deg).tolist()
    if profiler is not None:
        import io
        import pstats

        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(PROFILE_TOP)
        out["profile"] = text.getvalue()
        try:
            out["breakdown"] = iso_breakdown(block, rel_tol=rel_tol)
        except Exception as exc:  # the pipeline's internals changed: the profile above still holds
            out["breakdown"] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def iso_breakdown(block, *, rel_tol: float = REL_TOL) -> dict:
    """Where one ISO iteration spends its time, by factor kind and by phase (s, one measurement each).

    Rebuilds the graph with the pipeline's own pieces (``iso.adjust.layout/init/values/graph/marginals``) and
    times: linearising each kind of factor alone, linearising and eliminating the whole graph (COLAMD, shared keys
    last, as the solver does), the same for the projection factors and GCP priors alone (what a plain bundle
    adjustment eliminates), one ``graph.error`` and one back-substitution + retract.
    """
    import gtsam

    from iso.adjust import AdjustOptions
    from iso.adjust.graph import build_graph
    from iso.adjust.init import initial_state
    from iso.adjust.layout import make_layout
    from iso.adjust.marginals import shared_keys
    from iso.adjust.values import values_from_state
    from iso.adjust.keys import point_key, pose_key

    def timed(f):
        t = time.perf_counter()
        r = f()
        return time.perf_counter() - t, r

    layout = make_layout(block, AdjustOptions(rel_tol=rel_tol, quiet=True))
    state, _ = initial_state(block, layout)
    values = values_from_state(layout, state)
    graph, spans = build_graph(block, layout)
    out = {"linearize_by_kind_s": {}, "factors_by_kind": {}}
    for kind, (start, stop) in spans.spans.items():
        if stop > start:
            part = gtsam.NonlinearFactorGraph()
            for i in range(start, stop):
                part.add(graph.at(i))
            out["linearize_by_kind_s"][kind] = timed(lambda: part.linearize(values))[0]
            out["factors_by_kind"][kind] = stop - start
    out["linearize_s"], linear = timed(lambda: graph.linearize(values))
    out["ordering_s"], ordering = timed(
        lambda: gtsam.Ordering.ColamdConstrainedLastGaussianFactorGraph(linear, shared_keys(layout)))
    out["eliminate_s"], bayes_tree = timed(lambda: linear.eliminateMultifrontal(ordering))
    out["error_s"] = timed(lambda: graph.error(values))[0]
    out["backsubstitute_retract_s"] = timed(lambda: values.retract(bayes_tree.optimize()))[0]
    plain = gtsam.NonlinearFactorGraph()
    for kind in ("projection_gcp", "projection_tie", "gcp_prior"):
        for i in spans.indices(kind):
            plain.add(graph.at(i))
    plain_values = gtsam.Values()
    for i in range(layout.n_images):
        plain_values.insert(pose_key(i), values.atPose3(pose_key(i)))
    for j in range(layout.n_points):
        plain_values.insertPoint3(point_key(j), values.atPoint3(point_key(j)))
    plain_linear = plain.linearize(plain_values)
    plain_ordering = gtsam.Ordering.ColamdGaussianFactorGraph(plain_linear)
    out["plain_eliminate_s"] = timed(lambda: plain_linear.eliminateMultifrontal(plain_ordering))[0]
    return out

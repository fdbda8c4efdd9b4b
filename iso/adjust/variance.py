"""Variance components: the real sigma of each group of measurements, from the adjustment's own residuals.

sigma0 says whether the declared sigmas are off by one common factor. When they are off per group (the image
measurements right, the GNSS heights five times optimistic), the covariances are wrong in a way sigma0 cannot
show. Förstner's estimator with redundancy numbers (:mod:`iso.adjust.reliability`) gives each group g its own
factor from the whitened residuals ``e`` and the redundancy numbers ``r`` of its components,

    ``s_g^2 = sum_g e^2 / sum_g r``,

the ratio of the group's actual to its declared variance (1 when the declared sigmas are right; the sum of all
redundancy numbers is the degrees of freedom, so this is sigma0^2 for the whole block). Iterated: the group's
sigmas are scaled by ``s_g``, the block adjusted again, until every factor is within :data:`CONVERGED_RELATIVE` of 1.

The groups: the image measurements of each camera (both components, GCP and tie points), the GNSS positions per
axis of the local frame (east, north, up), the INS attitudes per axis (the project's angle columns, through the
nominal mount: exact for 'axes' noise on a nadir, forward or side mount, first order otherwise), and the GCP
coordinates. A group with less than :data:`MIN_GROUP_REDUNDANCY` of redundancy, or whose components the others
hardly check (mean redundancy number below :data:`MIN_MEAN_REDUNDANCY`), cannot be estimated (its factor would be
noise): it keeps its declared sigmas and says so; which groups are estimated is decided in the first round, and a
group the iteration takes below those bounds is dropped and the rest estimated again.
The standard error shown, ``factor / sqrt(2 r)``, is that of one round when the sigmas are right (an upper bound:
``Var(sum e^2) = 2 tr(Q_g^2) <= 2 tr(Q_g)``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from iso.errors import InputError
from iso.geometry.rotations import CAMERA_AXIS_OF_COLUMN, CONVENTION_COLUMNS

#: Iteration stops when every group's factor s_g is within this of 1 (relative, on the sigma).
CONVERGED_RELATIVE = 0.005
#: ... or within this fraction of its own standard error (1 / sqrt(2 r)): a change the data cannot tell.
SETTLED_FRACTION = 0.1
#: Most iterations of the estimation.
MAX_ITERATIONS = 12
#: A group needs this much redundancy (sum of its redundancy numbers) for its sigma to be estimated: the relative
#: standard error of s_g is about 1 / sqrt(2 r), 16 % at 20.
MIN_GROUP_REDUNDANCY = 20.0
#: ... and a mean redundancy number of at least this per component: a group the other measurements hardly check
#: (the INS roll and pitch of a block with GCPs, the GCP coordinates themselves: 0.2 each) has residuals that are
#: mostly the others' errors, and its factor scatters far beyond ``1 / sqrt(2 r)`` in the iteration.
MIN_MEAN_REDUNDANCY = 0.5
_LOCAL_AXES = ("east", "north", "up")


@dataclass(frozen=True)
class VarianceComponent:
    """One group: ``name`` (e.g. ``image:cam``, ``gnss:up``, ``ins:heading_deg``, ``gcp``), ``n`` residual
    components, ``redundancy`` (sum of their redundancy numbers), ``factor`` the estimated sigma over the declared
    one (cumulative over the iterations; nan when not estimated), ``sigma_of_factor`` its standard error
    (``factor / sqrt(2 r)``), ``declared`` and ``estimated`` a typical sigma of the group in its unit (median over
    its measurements), ``unit``, ``estimated_ok`` (enough redundancy)."""

    name: str
    n: int
    redundancy: float
    factor: float
    sigma_of_factor: float
    declared: float
    estimated: float
    unit: str
    estimated_ok: bool


@dataclass(frozen=True)
class VarianceResult:
    """The adjustment with the estimated sigmas (``result``), the ``block`` carrying them, the ``components``,
    ``iterations`` and ``converged``; ``applied``: whether ``result`` uses the estimated sigmas (``--estimate-sigmas``)
    or only reports them beside the declared ones."""

    result: object
    block: object
    components: tuple
    iterations: int
    converged: bool
    applied: bool

    def table(self) -> str:
        lines = [f"{'group':22s} {'n':>7s} {'redundancy':>10s} {'declared':>12s} {'estimated':>12s} {'factor':>13s}"]
        for c in self.components:
            f = f"{c.factor:.3f} ± {c.sigma_of_factor:.3f}" if c.estimated_ok else "not estimated"
            est = f"{c.estimated:.4g} {c.unit}" if c.estimated_ok else "-"
            lines.append(f"{c.name:22s} {c.n:7d} {c.redundancy:10.1f} {c.declared:9.4g} {c.unit:2s} {est:>12s} "
                         f"{f:>13s}")
        return "\n".join(lines)


def _ins_column_of_body_axis(block, conv: str, camera_of_image: np.ndarray) -> np.ndarray:
    """(N, 3) the project's angle column whose sigma is body axis k's, per image (through its camera's mount)."""
    n = len(camera_of_image)
    if conv == "rph-ned":
        return np.broadcast_to(np.arange(3), (n, 3))
    from iso.adjust.layout import mounts_c2b

    M = mounts_c2b(block.config)[camera_of_image]  # (N, 3, 3) camera -> body
    cam_axis = np.argmax(np.abs(M), axis=2)  # body axis k <- camera axis
    col_of_cam_axis = np.argsort(np.asarray(CAMERA_AXIS_OF_COLUMN[conv]))
    return col_of_cam_axis[cam_axis]


def _groups(block, tests) -> list:
    """[(name, unit, selector (n, 3) bool over tests' components, declared sigma per component (n, 3))]."""
    t = tests
    kind = t.kind.astype(str)
    n = len(t)
    comp = np.zeros((n, 3), dtype=bool)
    imgs = block.images
    out = []
    proj = np.char.startswith(kind, "projection")
    obs_cam = np.full(n, -1)
    obs_cam[proj] = np.asarray(imgs.camera)[t.image[proj]]
    sig_px = np.full((n, 3), np.nan)
    sig_px[proj, :2] = block.observations.sigma_px[t.record[proj]][:, None]
    for c, cam in enumerate(block.config.cameras):
        sel = comp.copy()
        sel[proj & (obs_cam == c), :2] = True
        if sel.any():
            out.append((f"image:{cam.name}", "px", sel, sig_px))
    gnss = kind == "gnss"
    sig_g = np.full((n, 3), np.nan)
    sig_g[gnss] = np.asarray(imgs.sigma_position_m)[t.record[gnss]]
    for a, axis in enumerate(_LOCAL_AXES):
        sel = comp.copy()
        sel[gnss, a] = True
        if sel.any():
            out.append((f"gnss:{axis}", "m", sel, sig_g))
    att = kind == "attitude"
    conv = block.config.gnss_ins.attitude
    col = np.zeros((n, 3), dtype=np.int64)
    sig_a = np.full((n, 3), np.nan)
    if att.any():
        rec = t.record[att]
        col[att] = _ins_column_of_body_axis(block, conv, np.asarray(imgs.camera)[rec])
        sig_a[att] = np.take_along_axis(np.asarray(imgs.sigma_attitude_deg)[rec], col[att], axis=1)
    for j, name in enumerate(CONVENTION_COLUMNS[conv]):
        sel = comp.copy()
        sel[att] = col[att] == j
        if sel.any():
            out.append((f"ins:{name}", "deg", sel, sig_a))
    gcp = kind == "gcp_prior"
    if gcp.any():
        sel = comp.copy()
        sel[gcp] = True
        sig_p = np.full((n, 3), np.nan)
        sig_p[gcp] = np.asarray(block.points.sigma_m)[t.record[gcp]]
        out.append(("gcp", "m", sel, sig_p))
    return out


def estimable(n: int, redundancy: float) -> bool:
    """Whether a group of ``n`` residual components with that total redundancy can have its sigma estimated."""
    return redundancy >= MIN_GROUP_REDUNDANCY and redundancy >= MIN_MEAN_REDUNDANCY * n


def estimate_factors(block, tests, only=None) -> list:
    """One round: ``[(name, unit, n, redundancy, s_g (nan if not estimable), declared median)]``; ``only``: the
    names to estimate (decided once, in the first round), or None (those :func:`estimable` now)."""
    groups = _groups(block, tests)
    out = []
    e2 = tests.whitened ** 2
    r = tests.redundancy
    for name, unit, sel, sig in groups:
        n = int(sel.sum())
        red = float(np.nansum(r[sel]))
        ok = estimable(n, red) if only is None else name in only
        s = float(np.sqrt(np.nansum(e2[sel]) / red)) if ok and red > 0 else float("nan")
        out.append((name, unit, n, red, s, float(np.nanmedian(sig[sel]))))
    return out


def scaled(block, factors: dict):
    """The block with each group's sigmas multiplied by its factor (``{group name: factor}``, the names of
    :class:`VarianceComponent`; nan or missing: unchanged)."""
    imgs, obs, pts = block.images, block.observations, block.points
    sigma_px = np.array(obs.sigma_px, dtype=float)
    sigma_pos = np.array(imgs.sigma_position_m, dtype=float)
    sigma_att = np.array(imgs.sigma_attitude_deg, dtype=float)
    sigma_pts = np.array(pts.sigma_m, dtype=float)
    cams = np.asarray(imgs.camera)[obs.image_index]
    names = [cam.name for cam in block.config.cameras]
    for name, s in factors.items():
        if s is None or not np.isfinite(s):
            continue
        what, _, sub = name.partition(":")
        if what == "image":
            sigma_px[cams == names.index(sub)] *= s
        elif what == "gnss":
            sigma_pos[:, _LOCAL_AXES.index(sub)] *= s
        elif what == "ins":
            sigma_att[:, list(CONVENTION_COLUMNS[block.config.gnss_ins.attitude]).index(sub)] *= s
        elif what == "gcp":
            sigma_pts[pts.mask("gcp")] *= s
        else:
            raise InputError(f"unknown variance-component group {name!r}")
    return replace(block, observations=replace(obs, sigma_px=sigma_px),
                   images=replace(imgs, sigma_position_m=sigma_pos, sigma_attitude_deg=sigma_att),
                   points=replace(pts, sigma_m=sigma_pts))


def rebased(variance: VarianceResult, factors: dict) -> VarianceResult:
    """``variance`` estimated on a block whose sigmas were already ``factors`` times the declared ones, expressed
    against the declared sigmas (the factors multiplied)."""
    comps = []
    for c in variance.components:
        f0 = factors.get(c.name, 1.0)
        f0 = 1.0 if f0 is None or not np.isfinite(f0) else f0
        comps.append(replace(c, factor=c.factor * f0, sigma_of_factor=c.sigma_of_factor * f0,
                             declared=c.declared / f0, estimated=c.estimated))
    return replace(variance, components=tuple(comps))


def _components(block, tests, total: dict, rounds, chosen=None) -> tuple:
    comps = []
    for name, unit, n, red, s, declared in estimate_factors(block, tests, chosen):
        f = total.get(name, 1.0) if np.isfinite(s) else float("nan")
        last_red = next((r for nm, _, _, r, _, _ in rounds if nm == name), red)
        comps.append(VarianceComponent(name=name, n=n, redundancy=last_red, factor=f,
                                       sigma_of_factor=f / np.sqrt(2.0 * max(last_red, 1e-9)),
                                       declared=declared, estimated=declared * f, unit=unit,
                                       estimated_ok=bool(np.isfinite(s))))
    return tuple(comps)


def one_round(block, tests) -> VarianceResult:
    """The variance components of one round, from an adjustment with the declared sigmas (``tests``: its
    :class:`iso.adjust.reliability.MeasurementTests`): what the sigmas are estimated to be, not applied. A first-order
    estimate (the iterated one, :func:`estimate_sigmas`, moves it by about the errors of the other groups' sigmas)."""
    rounds = estimate_factors(block, tests)
    total = {name: s for name, _, _, _, s, _ in rounds if np.isfinite(s)}
    return VarianceResult(result=None, block=block, components=_components(block, tests, total, rounds),
                          iterations=1, converged=False, applied=False)


def estimate_sigmas(block, calibration=None, options=None, *, apply: bool = True, adjust=None,
                    max_iterations: int = MAX_ITERATIONS, progress=None) -> VarianceResult:
    """Iterated variance-component estimation (module docstring) -> :class:`VarianceResult`.

    ``apply``: the returned ``result`` is the adjustment with the estimated sigmas (else the declared ones', the
    components only reported). ``adjust(block, calibration, options)`` as in :func:`iso.adjust.reliability.snoop`.
    """
    from iso.adjust.options import AdjustOptions
    from iso.adjust.pipeline import adjust_block

    adjust = adjust or adjust_block
    options = replace(options or AdjustOptions(), measurement_tests=True)
    if options.robust is not None:
        raise InputError("variance components need the least-squares adjustment: no robust kernel (--robust)",
                         column="robust")
    if options.a_posteriori:
        options = replace(options, a_posteriori=False)  # the factors replace the common one
    first = adjust(block, calibration, options)
    chosen = {name for name, _, n, red, _, _ in estimate_factors(block, first.measurement_tests)
              if estimable(n, red)}
    for _attempt in range(len(chosen) + 1):
        current, result, total, converged, it, rounds = block, first, {}, False, 0, []
        for it in range(1, max_iterations + 1):
            rounds = estimate_factors(current, result.measurement_tests, chosen)
            step = {name: s for name, _, _, _, s, _ in rounds if np.isfinite(s)}
            settled = {name: max(CONVERGED_RELATIVE, SETTLED_FRACTION / np.sqrt(2.0 * red))
                       for name, _, _, red, s, _ in rounds if np.isfinite(s)}
            if progress:
                progress(f"variance components, iteration {it}: "
                         + ", ".join(f"{k} {v:.3f}" for k, v in step.items()))
            if all(abs(s - 1.0) < settled[k] for k, s in step.items()):
                converged = True
                break
            for k, s in step.items():
                total[k] = total.get(k, 1.0) * s
            current = scaled(current, step)
            result = adjust(current, calibration, options)
        # a group whose redundancy the iteration took below the bounds was drifting (its sigma shrinking, its
        # weight growing, its residuals going to the others): it keeps its declared sigmas and the rest start over
        faded = {name for name, _, n, red, _, _ in rounds if name in chosen and not estimable(n, red)}
        if not faded:
            break
        if progress:
            progress(f"variance components: {', '.join(sorted(faded))} not estimable (the others hardly check "
                     "them); estimated again without")
        chosen -= faded
    comps = _components(block, first.measurement_tests, total, rounds, chosen)
    return VarianceResult(result=result if apply else first, block=current if apply else block,
                          components=comps, iterations=it, converged=converged, applied=apply)

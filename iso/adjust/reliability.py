"""Reliability of the ISO adjustment: Baarda's test of every measurement, its redundancy, the smallest blunder the
test finds and what such a blunder does to the boresight.

From the adjustment's own last linearisation (whitened Jacobian ``A``, whitened residuals ``e``) and the Bayes
tree of its solve: for a measurement of m components with Jacobian ``A_f`` on its keys K, ``H_f = A_f Σ_KK A_f^T``
(Σ_KK the joint covariance of K, :func:`iso.adjust.marginals.recover_joint`: no dense inverse of the system) and
the cofactor of its residuals is ``Q_f = I - H_f``. Then

* the redundancy numbers are ``diag(Q_f)`` (between 0, a measurement nothing else checks, and 1);
* the test statistic is ``T = e^T Q_f^-1 e``, chi-square with m degrees of freedom when the measurement has no
  blunder; Baarda's w of component k is ``e_k / sqrt(Q_f[k, k])`` (standard normal); the test rejects at
  ``T > chi2_m(1 - alpha)``;
* the minimal detectable blunder (internal reliability) is ``sqrt(lambda0 / q_min)`` standard deviations along the
  measurement's least-checked direction (``q_min`` the smallest eigenvalue of ``Q_f``), ``lambda0`` the
  non-centrality at which the test finds a blunder with probability ``1 - beta``;
* its effect on the boresight (external reliability) is ``Σ_bK A_f^T nabla``: what that undetected blunder would
  move the boresight by, in the paper's angles.

The test is taken in the directions in which the other measurements check it (eigenvalues of ``Q_f`` of at least
:data:`MIN_REDUNDANCY`: a tie point seen twice is checked across its epipolar line only); a measurement checked in
no direction is *uncontrolled*, reported and never tested.

**Data snooping** (:func:`snoop`): adjust, test, remove, adjust again, until no image measurement is rejected. The
rule of a round: an image measurement goes when it is rejected and its test is the most significant (smallest
p-value) of the rejected ones both of its image and of its ground point (a blunder inflates the residuals of the
measurements that share its image or its point; those stay and are tested again). A GCP whose surveyed coordinate
is rejected, more significantly than any image measurement of the round, becomes a check point (one per round, the
most significant; while blunders inflate every residual, the image measurements go first). GNSS and INS records are tested and
reported, never removed (a record is the flight, not a measurement to drop).

The tested measurements are the image measurements (2 components, pixels), the GNSS positions (3, m), the INS
attitudes (3, deg) and the surveyed GCP coordinates (3, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from iso.adjust.graph import attitude_cov_body, factor_records
from iso.adjust.keys import boresight_key
from iso.adjust.marginals import recover_joint
from iso.errors import InputError
from iso.geometry.rotations import F_CV_PHOTO, angle_jacobian_deg

#: Significance of the test of one measurement (Baarda's alpha_0): 1 in 1000 good measurements is rejected.
ALPHA = 0.001
#: Probability that a blunder of the minimal detectable size goes unseen (1 - power).
BETA = 0.20
#: Smallest redundancy (eigenvalue of Q_f) of a measurement that is tested; below it a blunder cannot be seen.
MIN_REDUNDANCY = 0.01
#: The kinds of measurement tested, with their unit and the number of components.
TESTED = {"projection_gcp": ("px", 2), "projection_tie": ("px", 2), "gnss": ("m", 3), "attitude": ("deg", 3),
          "gcp_prior": ("m", 3)}


# ------------------------------------------------------------------------------------------ chi-square
def chi2_sf(x, dof: int):
    """P(chi2_dof > x) for integer ``dof`` >= 1, closed form (x scalar or array; :func:`_chi2_sf_scalar` on each)."""
    x = np.asarray(x, dtype=float)
    return np.array([_chi2_sf_scalar(v, dof) for v in x.ravel().tolist()], dtype=float).reshape(x.shape)


def _chi2_sf_scalar(x: float, dof: int) -> float:
    """P(chi2_dof > x) of one number, in plain floats: ``exp(-x/2)`` times the Poisson sum for an even ``dof``,
    ``erfc(sqrt(x/2))`` plus the half-integer terms for an odd one (the quantile and non-centrality searches call
    it often)."""
    h = max(x, 0.0) / 2.0
    if dof % 2 == 0:
        term = total = 1.0
        for i in range(1, dof // 2):
            term *= h / i
            total += term
        return math.exp(-h) * total
    out = math.erfc(math.sqrt(h))
    if dof > 1:
        term = math.sqrt(h) / math.gamma(1.5)
        total = term
        for i in range(1, (dof - 1) // 2):
            term *= h / (i + 0.5)
            total += term
        out += math.exp(-h) * total
    return out


def chi2_quantile(p: float, dof: int) -> float:
    """The x with P(chi2_dof <= x) = p, by bisection on :func:`chi2_sf`."""
    lo, hi = 0.0, max(10.0, 10.0 * dof)
    while _chi2_sf_scalar(hi, dof) > 1.0 - p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _chi2_sf_scalar(mid, dof) > 1.0 - p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def noncentral_chi2_sf(x: float, dof: int, lam: float) -> float:
    """P(chi'2_dof(lam) > x): the Poisson mixture of central chi-squares with dof + 2k degrees of freedom, the
    Poisson weights in logs and summed outward from their mode (no underflow for a large ``lam``)."""
    h = lam / 2.0
    mode = int(h)

    def weight(k: int) -> float:
        return math.exp(-h + (k * math.log(h) if h > 0 else 0.0) - math.lgamma(k + 1)) if h > 0 else float(k == 0)

    total = 0.0
    for step in (1, -1):
        k = mode if step == 1 else mode - 1
        while k >= 0:
            w = weight(k)
            total += w * _chi2_sf_scalar(x, dof + 2 * k)
            if w < 1e-17 and abs(k - h) > 10.0:
                break
            k += step
    return total


@lru_cache(maxsize=64)
def noncentrality(alpha: float, beta: float, dof: int) -> float:
    """lambda0: the non-centrality at which the test of size ``alpha`` on ``dof`` components rejects with
    probability 1 - ``beta`` (17.07 for dof 1, alpha 0.001, beta 0.2)."""
    c = chi2_quantile(1.0 - alpha, dof)
    lo, hi = 0.0, 10.0
    while noncentral_chi2_sf(c, dof, hi) < 1.0 - beta:
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if noncentral_chi2_sf(c, dof, mid) < 1.0 - beta:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------------------------------------- tests
@dataclass(frozen=True)
class MeasurementTests:
    """Baarda's test of every tested measurement of one adjustment, in factor order (module docstring).

    Per measurement n: ``kind[n]`` (a key of :data:`TESTED`), ``record[n]`` (projection: the row of
    ``block.observations``; gnss/attitude: the image row; gcp_prior: the row of ``block.points``), ``image[n]``
    (image row, -1 for a GCP coordinate), ``point[n]`` (point id or ''), ``statistic`` T, ``p_value``,
    ``w`` (m) Baarda's w per component (nan beyond the measurement's components), ``residual`` (m) in the
    measurement's unit (px, m, deg), ``whitened`` (m) the residuals over their declared sigma, ``redundancy`` (m)
    per component, ``rank`` the number of directions in which the others check it (eigenvalues of Q_f at least
    :data:`MIN_REDUNDANCY`; the test has that many degrees of freedom, T and the MDB are taken in them),
    ``controlled`` (rank > 0), ``rejected`` (T above the critical value of its rank), ``mdb_sigma`` the minimal
    detectable blunder in declared sigmas along the least-checked direction that is checked, ``mdb`` the same in the
    measurement's unit, ``boresight_effect_deg`` what a blunder of that size moves the first estimated boresight
    by (norm of the paper angles, deg; nan without an estimated boresight).
    """

    kind: np.ndarray
    record: np.ndarray
    image: np.ndarray
    point: np.ndarray
    statistic: np.ndarray
    p_value: np.ndarray
    w: np.ndarray
    residual: np.ndarray
    whitened: np.ndarray
    redundancy: np.ndarray
    controlled: np.ndarray
    rejected: np.ndarray
    rank: np.ndarray
    mdb_sigma: np.ndarray
    mdb: np.ndarray
    boresight_effect_deg: np.ndarray
    alpha: float
    beta: float
    critical: dict
    lambda0: dict

    def __len__(self) -> int:
        return len(self.kind)

    def _images(self) -> np.ndarray:
        return np.char.startswith(self.kind.astype(str), "projection")

    def per_image(self, n_images: int) -> dict:
        """Per image row: ``measurements`` (tested image measurements), their ``mean_redundancy``, the largest
        MDB (``mdb_px``) and the largest boresight effect of a blunder of that size (``boresight_effect_deg``); nan
        for an image without tested image measurements."""
        proj = self._images()
        img = self.image[proj]
        count = np.bincount(img, minlength=n_images)
        red = np.bincount(img, weights=np.nanmean(self.redundancy[proj][:, :2], axis=1), minlength=n_images)
        mdb = np.full(n_images, np.nan)
        eff = np.full(n_images, np.nan)
        for arr, src in ((mdb, self.mdb[proj]), (eff, self.boresight_effect_deg[proj])):
            ok = np.isfinite(src)
            np.fmax.at(arr, img[ok], src[ok])
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_red = np.where(count > 0, red / np.maximum(count, 1), np.nan)
        return {"measurements": count, "mean_redundancy": mean_red, "mdb_px": mdb, "boresight_effect_deg": eff}

    def image_summary(self) -> dict:
        """The image measurements as a whole: ``tested``, ``uncontrolled`` (checked by no other), their
        ``mean_redundancy``, the median and largest MDB (px) and the largest boresight effect (arcsec); None where
        no value is finite."""
        proj = self._images()

        def finite(f, v, scale=1.0):
            return float(f(v)) * scale if np.isfinite(v).any() else None

        mdb, eff = self.mdb[proj], self.boresight_effect_deg[proj]
        return {"tested": int(proj.sum()), "uncontrolled": int((~self.controlled[proj]).sum()),
                "mean_redundancy": finite(np.nanmean, self.redundancy[proj][:, :2]),
                "median_mdb_px": finite(np.nanmedian, mdb), "max_mdb_px": finite(np.nanmax, mdb),
                "max_boresight_effect_arcsec": finite(np.nanmax, eff, 3600.0)}


def _sigma_units(block, layout, kind: str, records: np.ndarray) -> np.ndarray:
    """(n, m): the declared sigma of each component in the measurement's unit (for the MDB in that unit)."""
    if kind.startswith("projection"):
        s = block.observations.sigma_px[layout.obs_rows[records]]
        return np.column_stack([s, s])
    if kind == "gnss":
        return np.asarray(block.images.sigma_position_m, dtype=float)[records]
    if kind == "attitude":  # body axes, deg (the diagonal of the body-axes covariance)
        return np.degrees(np.sqrt(np.diagonal(attitude_cov_body(block, layout)[records], axis1=1, axis2=2)))
    return np.asarray(block.points.sigma_m, dtype=float)[records[:, 1]]


def measurement_tests(block, layout, graph, spans, values, bayes_tree, linearization_point, shared,
                      boresight_R=None, *, alpha: float = ALPHA, beta: float = BETA) -> MeasurementTests:
    """Test every measurement of :data:`TESTED` in ``graph`` (module docstring).

    ``values`` the optimum, ``bayes_tree`` its factorisation at ``linearization_point``, ``shared`` the keys in
    the root clique; ``boresight_R``: the first estimated boresight's paper-axes matrix (for the boresight effect in
    paper angles), or None.
    """
    if layout.robust is not None:
        raise InputError("the measurement tests need the least-squares adjustment: no robust kernel (a kernel "
                         "down-weights exactly the residuals the test must see)")
    linear = graph.linearize(values)
    records = factor_records(block, layout)
    shared = [int(k) for k in shared]
    shared_at, off = {}, 0
    zero = values.zeroVectors()
    for k in shared:
        shared_at[k] = off
        off += zero.at(k).size
    e_dim = off
    b_rows = None
    c0 = layout.cameras[0]
    if boresight_R is not None and layout.estimates_boresight(c0) and boresight_key(c0) in shared_at:
        b_rows = slice(shared_at[boresight_key(c0)], shared_at[boresight_key(c0)] + 3)
        Jb = angle_jacobian_deg("boresight", boresight_R) @ F_CV_PHOTO
    factors, kinds = [], []
    for kind in TESTED:
        for f in spans.indices(kind):
            factors.append(f)
            kinds.append(kind)
    A_list, b_list, groups, layouts = [], [], [], []
    for f in factors:
        jf = linear.at(f)
        keys = [int(k) for k in jf.keys()]
        A, b = jf.jacobian()  # whitened, columns in the order of the factor's keys
        A_list.append(np.asarray(A, dtype=float))
        b_list.append(np.asarray(b, dtype=float))
        own = tuple(k for k in keys if k not in shared_at)
        groups.append(own)
        layouts.append(keys)
    blocks = recover_joint(bayes_tree, linearization_point, groups, shared)
    lam0 = {m: noncentrality(alpha, beta, m) for m in range(1, 4)}
    crit = {m: chi2_quantile(1.0 - alpha, m) for m in lam0}
    n = len(factors)
    M = 3
    T = np.full(n, np.nan)
    w = np.full((n, M), np.nan)
    red = np.full((n, M), np.nan)
    whit = np.full((n, M), np.nan)
    controlled = np.zeros(n, dtype=bool)
    mdb_sigma = np.full(n, np.nan)
    effect = np.full(n, np.nan)
    rank = np.zeros(n, dtype=np.int64)
    # the factors in batches of one shape (measurement size, columns of the joint covariance they use)
    batches: dict = {}
    for i, (A, keys, S) in enumerate(zip(A_list, layouts, blocks)):
        d_own = S.shape[0] - e_dim
        cols, own_at = [], 0
        for k in keys:
            d = zero.at(k).size
            if k in shared_at:
                cols.extend(range(d_own + shared_at[k], d_own + shared_at[k] + d))
            else:
                cols.extend(range(own_at, own_at + d))
                own_at += d
        batches.setdefault((A.shape[0], S.shape[0], d_own, tuple(cols)), []).append(i)
    for (m, dim, d_own, cols), idx in batches.items():
        idx = np.asarray(idx)
        A_full = np.zeros((len(idx), m, dim))
        A_full[:, :, list(cols)] = np.stack([A_list[i] for i in idx])
        S = np.stack([blocks[i] for i in idx])
        SA = S @ np.swapaxes(A_full, 1, 2)  # (k, dim, m)
        Q = np.eye(m) - A_full @ SA
        Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
        e = -np.stack([b_list[i] for i in idx])  # (k, m) whitened residuals
        q, U = np.linalg.eigh(Q)  # ascending
        diag = np.diagonal(Q, axis1=1, axis2=2)
        red[idx, :m] = diag
        whit[idx, :m] = e
        seen = q >= MIN_REDUNDANCY  # the directions in which the measurement is checked by the others
        k = seen.sum(axis=1)
        rank[idx] = k
        ok = k > 0
        controlled[idx] = ok
        proj = np.einsum("kij,ki->kj", U, e)
        T[idx] = np.where(ok, np.sum(np.where(seen, proj ** 2 / np.maximum(q, MIN_REDUNDANCY), 0.0), axis=1), np.nan)
        w[idx, :m] = np.where(ok[:, None] & (diag >= MIN_REDUNDANCY), e / np.sqrt(np.maximum(diag, MIN_REDUNDANCY)),
                              np.nan)
        first = np.argmax(seen, axis=1)  # the least-checked direction that is checked at all
        q_first = q[np.arange(len(idx)), first]
        lam = np.array([lam0.get(int(v), np.nan) for v in k])
        mdb = np.where(ok, np.sqrt(lam / np.maximum(q_first, MIN_REDUNDANCY)), np.nan)
        mdb_sigma[idx] = mdb
        if b_rows is not None:
            nabla = U[np.arange(len(idx)), :, first] * mdb[:, None]  # (k, m)
            moved = np.einsum("kbm,km->kb", SA[:, d_own + b_rows.start:d_own + b_rows.stop, :], nabla)
            effect[idx] = np.where(ok, np.linalg.norm(moved @ Jb.T, axis=1), np.nan)
    kinds_arr = np.array(kinds, dtype=object)
    p = np.full(n, np.nan)
    for k in range(1, 4):
        sel = rank == k
        p[sel] = chi2_sf(T[sel], k)
    rejected = controlled & (T > np.array([crit.get(k, np.inf) for k in rank.tolist()]))
    record = np.zeros(n, dtype=np.int64)
    image = np.full(n, -1, dtype=np.int64)
    point = np.full(n, "", dtype=object)
    residual = np.full((n, M), np.nan)
    mdb = np.full(n, np.nan)
    obs = block.observations
    start = 0
    for kind in TESTED:
        cnt = spans.count(kind)
        sl = slice(start, start + cnt)
        start += cnt
        if not cnt:
            continue
        rec = records[kind]
        m = TESTED[kind][1]
        sig = _sigma_units(block, layout, kind, rec)
        if kind.startswith("projection"):
            rows = layout.obs_rows[rec]
            record[sl] = rows
            image[sl] = obs.image_index[rows]
            point[sl] = obs.point_id[rows]
        elif kind == "gcp_prior":
            record[sl] = rec[:, 1]
            point[sl] = block.points.ids[rec[:, 1]]
        else:
            record[sl] = rec
            image[sl] = rec
        residual[sl, :m] = whit[sl, :m] * sig
        mdb[sl] = mdb_sigma[sl] * np.max(sig, axis=1)
    return MeasurementTests(kind=kinds_arr, record=record, image=image, point=point, statistic=T, p_value=p, w=w,
                            residual=residual, whitened=whit, redundancy=red, controlled=controlled,
                            rejected=rejected, rank=rank, mdb_sigma=mdb_sigma, mdb=mdb, boresight_effect_deg=effect,
                            alpha=alpha, beta=beta, critical=crit, lambda0=lam0)


# ------------------------------------------------------------------------------------------ data snooping
#: Most rounds of data snooping; a flight that needs more is reported as not snooped clean.
MAX_ROUNDS = 30
#: Data snooping stops once it has removed this fraction of the image measurements: blunders are a few; when the
#: test rejects many more, the declared sigmas are wrong (sigma0), and removing would only thin the block.
MAX_REMOVED_FRACTION = 0.05


@dataclass(frozen=True)
class Removed:
    """One measurement data snooping removed (or a GCP it turned into a check point): ``round`` (1-based),
    ``kind``, ``row`` (of the input block's observations.csv rows, or points row for a GCP), ``image`` id (or
    ''), ``point`` id, the test statistic ``statistic`` with its ``rank`` (degrees of freedom) and ``p_value``,
    ``w`` the largest |Baarda w| of its components, ``residual`` (px for an image measurement, m for a GCP),
    ``redundancy`` (mean of its components) and ``mdb`` (same unit as the residual)."""

    round: int
    kind: str
    row: int
    image: str
    point: str
    statistic: float
    rank: int
    p_value: float
    w: float
    residual: tuple
    redundancy: float
    mdb: float


@dataclass(frozen=True)
class SnoopResult:
    """The adjustment after data snooping (``result``, whose ``measurement_tests`` are those of the clean block),
    the ``removed`` measurements in the order they went, ``rounds`` run, ``clean`` (no image measurement rejected
    at the end), ``block`` the block that was finally adjusted, and ``flagged_records``: GNSS/INS records rejected at
    the end (kept)."""

    result: object
    removed: tuple
    rounds: int
    clean: bool
    block: object
    flagged_records: tuple
    original_rows: np.ndarray
    stopped: str | None = None


def _without(block, drop_rows: np.ndarray, demote_points: list):
    from dataclasses import replace

    obs = block.observations
    keep = np.ones(len(obs), dtype=bool)
    keep[drop_rows] = False
    obs = obs.subset(keep)
    pts = block.points
    if demote_points:
        role = pts.role.copy()
        role[np.isin(pts.ids, np.asarray(demote_points, dtype=object))] = "check"
        pts = replace(pts, role=role)
    return replace(block, observations=obs, points=pts), keep


def _most_significant(score: np.ndarray, group: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """(n,) bool: ``sel`` and the highest ``score`` of the selected members of its ``group``."""
    out = np.zeros(len(score), dtype=bool)
    idx = np.flatnonzero(sel)
    if not len(idx):
        return out
    _, g = np.unique(group[idx], return_inverse=True)
    best = np.full(g.max() + 1, -np.inf)
    np.maximum.at(best, g, score[idx])
    out[idx] = score[idx] >= best[g]
    return out


#: The kinds data snooping removes (image measurements) or demotes (GCP coordinates); GNSS/INS records it reports.
REMOVABLE = ("projection_gcp", "projection_tie", "gcp_prior")


def _removable(t: MeasurementTests) -> np.ndarray:
    """(n,) bool: the rejected measurements that snooping would still remove or demote."""
    return t.rejected & np.isin(t.kind.astype(str), REMOVABLE)


def significance(t: MeasurementTests) -> np.ndarray:
    """-log(p value) of each measurement's test (-inf where untested), exact while the p-value is a float and by
    its asymptotic form ``T/2 - (k/2 - 1) log(T/2) + log Gamma(k/2)`` beyond: blunders of 50 sigma stay ordered."""
    out = np.full(len(t), -np.inf)
    ok = t.controlled & np.isfinite(t.statistic)
    p = np.asarray(t.p_value, dtype=float)
    exact = ok & (p > 1e-200)
    out[exact] = -np.log(p[exact])
    far = ok & ~exact
    if far.any():
        k = t.rank[far].astype(float)
        h = t.statistic[far] / 2.0
        out[far] = h - (k / 2.0 - 1.0) * np.log(h) + np.array([math.lgamma(v / 2.0) for v in k])
    return out


def snoop(block, calibration=None, options=None, *, max_rounds: int = MAX_ROUNDS, adjust=None, progress=None):
    """Data snooping of ``block`` (module docstring) -> :class:`SnoopResult`.

    ``adjust(block, calibration, options)``: the adjustment to iterate (default
    :func:`iso.adjust.pipeline.adjust_block`); ``options`` must not have a robust kernel. ``progress(text)``: told
    one line per round.
    """
    from dataclasses import replace

    from iso.adjust.options import AdjustOptions
    from iso.adjust.pipeline import adjust_block

    adjust = adjust or adjust_block
    options = replace(options or AdjustOptions(), measurement_tests=True)
    if options.robust is not None:
        raise InputError("data snooping is a least-squares method: use it without a robust kernel (--robust)",
                         column="robust")
    original_rows = np.arange(len(block.observations))
    removed: list[Removed] = []
    stopped = None
    current = block
    result = None
    clean = False
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        result = adjust(current, calibration, options)
        t = result.measurement_tests
        kind = t.kind.astype(str)
        proj = np.char.startswith(kind, "projection")
        score = significance(t)
        image_measure = t.rejected & proj
        gcp_coord = t.rejected & (kind == "gcp_prior")
        if not _removable(t).any():
            clean = True
            break
        go = (_most_significant(score, np.where(proj, t.image, -1), image_measure)
              & _most_significant(score, np.where(proj, t.point, ""), image_measure))
        demote = []
        # a GCP's surveyed coordinate goes when its test is more significant than that of every rejected image
        # measurement of the round (else those are the suspects); the most significant such GCP of the round
        if gcp_coord.any():
            top = score[image_measure].max() if image_measure.any() else -np.inf
            # while blunders inflate everything, image measurements go first
            cand = [n for n in np.flatnonzero(gcp_coord).tolist() if score[n] > top]
            if cand:
                worst = max(cand, key=lambda n: score[n])
                demote = [str(t.point[worst])]
                go &= t.point != t.point[worst]  # its image measurements stay (they go with the point's role)
                removed.append(_removed(rounds, t, worst, current, None))
        rows = t.record[go]
        n_image_removed = sum(r.kind.startswith("projection") for r in removed) + len(rows)
        if n_image_removed > MAX_REMOVED_FRACTION * len(block.observations):
            stopped = (f"data snooping stopped in round {rounds}: it would remove {n_image_removed} of the "
                       f"{len(block.observations)} image measurements (more than {MAX_REMOVED_FRACTION:.0%}), with "
                       f"sigma0 {result.sigma0:.2f}: rather than a few blunders, the declared sigmas do not fit the "
                       "residuals (see the variance components); nothing more is removed")
            if progress:
                progress(stopped)
            break
        for n in np.flatnonzero(go).tolist():
            removed.append(_removed(rounds, t, n, current, int(original_rows[t.record[n]])))
        if progress:
            progress(f"data snooping round {rounds}: sigma0 {result.sigma0:.3f}, {int(image_measure.sum())} image "
                     f"measurements rejected, {len(rows)} removed" + (f", GCP {demote[0]} made a check point"
                                                                      if demote else ""))
        current, keep = _without(current, rows, demote)
        original_rows = original_rows[keep]
    else:  # the rounds ran out after a removal: the result must be that of the block as it now is
        result = adjust(current, calibration, options)
        clean = not _removable(result.measurement_tests).any()
    t = result.measurement_tests
    flagged = tuple(_removed(rounds, t, n, current, int(t.record[n]))
                    for n in np.flatnonzero(t.rejected & np.isin(t.kind.astype(str), ["gnss", "attitude"])))
    return SnoopResult(result=result, removed=tuple(removed), rounds=rounds, clean=clean, block=current,
                       flagged_records=flagged, original_rows=original_rows, stopped=stopped)


def _removed(rnd: int, t: MeasurementTests, n: int, block, row) -> Removed:
    kind = str(t.kind[n])
    m = TESTED[kind][1]
    img = int(t.image[n])
    return Removed(round=rnd, kind=kind, row=int(t.record[n]) if row is None else int(row),
                   image=str(block.images.ids[img]) if img >= 0 else "", point=str(t.point[n]),
                   statistic=float(t.statistic[n]), rank=int(t.rank[n]), p_value=float(t.p_value[n]),
                   w=float(np.nanmax(np.abs(t.w[n, :m]))) if np.isfinite(t.w[n, :m]).any() else float("nan"),
                   residual=tuple(float(v) for v in t.residual[n, :m]),
                   redundancy=float(np.mean(t.redundancy[n, :m])), mdb=float(t.mdb[n]))

"""Marginal covariances of the ISO adjustment, from the Bayes tree of the final linearisation.

The solver (:mod:`iso.adjust.solve`) eliminates the *shared* variables last (:func:`shared_keys`: boresight, lever
arm, intrinsics, strip biases, GNSS shifts), so they make up the root clique of the Bayes tree and their joint
covariance is the inverse of the root conditional's information, ``(R^T R)^-1`` (:func:`joint_covariance`): a
matrix of a few dozen rows, without eliminating anything again. Everything else (random-walk bias knots, poses)
comes from a top-down covariance recovery over the same Bayes tree (:func:`recover_covariances`).

Units at the boundary: the boresight in the paper's angles (deg², via the exact Jacobian of the angles at the
estimate), the lever arm in m², biases in deg² (body axes), GNSS shifts in m². Poses: rotation as a right
perturbation in photogrammetric camera axes (rad), centre in the local frame (m).
"""

from __future__ import annotations

import numpy as np

from iso.errors import NumericalError
from iso.adjust.keys import (bias_key, boresight_key, calibration_key, describe_key, gnss_drift_key, gnss_shift_key,
                      lever_arm_key, parse_key)
from iso.geometry.rotations import F_CV_PHOTO



def shared_keys(layout) -> list[int]:
    """Keys eliminated last: per camera boresight, lever arm and intrinsics (if estimated); strip-model bias
    states; GNSS shifts and drifts. (Random-walk knots are many and stay in the COLAMD part.)"""
    keys = []
    for c in layout.cameras:
        if layout.estimates_boresight(c):
            keys.append(boresight_key(c))
        if layout.estimates_lever_arm(c):
            keys.append(lever_arm_key(c))
        if layout.self_calibration:
            keys.append(calibration_key(c))
    if layout.bias_model == "strip":
        keys += [bias_key(k) for k in range(layout.n_bias)]
    keys += [gnss_shift_key(u) for u in range(layout.n_shift)]
    if layout.gnss_drift:
        keys += [gnss_drift_key(u) for u in range(layout.n_shift)]
    return keys


#: Tangent dimension of each value type of :data:`iso.adjust.keys.KEY_FAMILIES`.
_DIM = {"Pose3": 6, "Rot3": 3, "Point3": 3, "Vector": 3, "Cal3DS2": 9}


def key_dims(values, keys) -> list[int]:
    """Tangent dimension of each key (from its family; ``values`` is checked to hold it)."""
    out = []
    for k in keys:
        parsed = parse_key(int(k))
        if parsed is None or not values.exists(int(k)):
            raise NumericalError(f"{describe_key(int(k))} is not a variable of the adjustment")
        out.append(_DIM[parsed[0].value_type])
    return out


def joint_covariance(bayes_tree, values, keys) -> np.ndarray:
    """Joint covariance of ``keys`` (in their tangent spaces, in the order given) from the Bayes tree.

    If they are the last frontal variables of a root clique (as the solver's ordering makes them), the root
    conditional is upper triangular, ``R = [[R11, R12], [0, R22]]`` with ``R22`` on them, and their marginal
    information is ``R22^T R22``: the covariance is ``R22^-1 R22^-T``. If they lie elsewhere in a root clique,
    the rows of ``R^-1`` give it; otherwise GTSAM's joint marginal.
    """
    keys = [int(k) for k in keys]
    if not keys:
        return np.zeros((0, 0))
    dims = key_dims(values, keys)
    for root in bayes_tree.roots():
        cond = root.conditional()
        frontal = [int(k) for k in cond.keys()]
        if not set(keys) <= set(frontal):
            continue
        fdims = key_dims(values, frontal)
        start = np.concatenate([[0], np.cumsum(fdims)]).astype(int)
        first = len(frontal) - len(keys)
        if set(frontal[first:]) != set(keys):
            first = 0
        R = np.asarray(cond.R(), dtype=float)[start[first]:, start[first]:]
        model = cond.get_model()
        if model is not None:
            R = R / np.asarray(model.sigmas(), dtype=float)[start[first]:, None]
        at = {k: start[i] - start[first] for i, k in enumerate(frontal) if i >= first}
        idx = np.concatenate([np.arange(at[k], at[k] + d) for k, d in zip(keys, dims)])
        try:
            rows = np.linalg.inv(R)[idx]
        except np.linalg.LinAlgError as exc:
            raise NumericalError(f"the root clique of the adjustment is singular: {exc}") from None
        return rows @ rows.T
    joint = bayes_tree.jointMarginalCovariance(keys)
    start = np.concatenate([[0], np.cumsum(dims)])
    cov = np.zeros((start[-1], start[-1]))
    for a, ka in enumerate(keys):
        for b, kb in enumerate(keys):
            cov[start[a]:start[a + 1], start[b]:start[b + 1]] = joint.at(ka, kb)
    return cov


class _Dims:
    """Tangent dimension of keys, each family looked up once (``values`` checked to hold every key asked)."""

    def __init__(self, values):
        self.values = values
        self.of: dict[int, int] = {}

    def __call__(self, keys) -> list[int]:
        out = []
        for k in keys:
            d = self.of.get(k)
            if d is None:
                d = self.of[k] = key_dims(self.values, [k])[0]
            out.append(d)
        return out

    def index(self, keys, at: dict) -> np.ndarray:
        """Rows of ``keys`` in a matrix whose key blocks start at ``at``."""
        if not keys:
            return np.zeros(0, dtype=int)
        return np.concatenate([np.arange(at[k], at[k] + d) for k, d in zip(keys, self(keys))])

    def offsets(self, keys) -> dict:
        start = np.concatenate([[0], np.cumsum(self(keys))]).astype(int)
        return {k: int(start[i]) for i, k in enumerate(keys)}


def _frontal_split(cond, dims: _Dims):
    keys = [int(k) for k in cond.keys()]
    kd = dims(keys)
    n_frontal_dims = cond.R().shape[0]
    k, acc = 0, 0
    while acc < n_frontal_dims:
        acc += kd[k]
        k += 1
    return keys[:k], keys[k:]


def _clique_id(clique) -> int:
    return int(clique.conditional().firstFrontalKey())


def recover_covariances(bayes_tree, values, wanted, extra=()) -> tuple[dict, dict]:
    """Marginal covariances of the ``wanted`` keys and their cross-covariances with the ``extra`` keys, by
    top-down covariance recovery over the Bayes tree -> ``(cov, cross)``, ``cov[k]`` (d, d) and ``cross[k]``
    (d, e) (columns in the order of ``extra``).

    A clique's conditional is ``R x_F + S x_S = d`` with unit noise, so ``x_F = A x_S + R^-1 w`` with ``A = -R^-1 S``:
    ``cov_FF = R^-1 R^-T + A cov_SS A^T``, ``cov_F. = A cov_S.``. Starting at the root and going down only through
    the cliques on the paths to the wanted keys, each clique's covariance comes from its parent's (the separator
    lies in the parent's frontals and separator). Only the rows of the frontal keys that are wanted or lie in the
    separator of a clique further down are formed (``F_n``), over ``F_n + S + extra``: a clique on the way costs
    about ``|F_n| (|F| + |S|) |S|``, not ``|F|^2 |S|``, and GTSAM's shortcut eliminations are not used at all (~0.2 s
    per pose at 250 images). The ``extra`` keys (e.g. the shared ones) are carried along for the
    cross-covariances; they must lie in the root clique.
    """
    wanted = {int(k) for k in wanted}
    extra = [int(k) for k in extra]
    dims = _Dims(values)
    needed: dict[int, object] = {}
    for key in wanted:
        clique = bayes_tree[key]
        while True:
            cid = _clique_id(clique)
            if cid in needed:
                break
            needed[cid] = clique
            if clique.isRoot():
                break
            clique = clique.parent()
    # frontal keys each needed clique must hand down: wanted ones and those in a needed child's separator
    split = {cid: _frontal_split(c.conditional(), dims) for cid, c in needed.items()}
    handed: dict[int, set] = {cid: set() for cid in needed}
    for cid, clique in needed.items():
        if not clique.isRoot():
            pid = _clique_id(clique.parent())
            handed[pid].update(split[cid][1])
    cov_out, cross_out = {}, {}
    stack = [(root, None, None) for root in bayes_tree.roots() if _clique_id(root) in needed]
    while stack:
        clique, parent_keys, parent_cov = stack.pop()
        cid = _clique_id(clique)
        cond = clique.conditional()
        frontal, sep = split[cid]
        keep = [k for k in frontal if k in wanted or k in handed[cid] or k in extra]
        R = np.asarray(cond.R(), dtype=float)
        S = np.asarray(cond.S(), dtype=float) if sep else np.zeros((R.shape[0], 0))
        model = cond.get_model()
        if model is not None:
            w = 1.0 / np.asarray(model.sigmas(), dtype=float)[:, None]
            R, S = R * w, S * w
        try:
            Rinv = np.linalg.inv(R)
        except np.linalg.LinAlgError as exc:
            raise NumericalError(f"a clique of the adjustment is singular near {describe_key(frontal[0])}: "
                                 f"{exc}") from None
        Rinv_n = Rinv[dims.index(keep, dims.offsets(frontal))]
        if parent_keys is None:
            missing = [describe_key(k) for k in extra if k not in frontal]
            if missing:  # extra keys outside the root clique: not supported here
                raise NumericalError(f"{', '.join(missing)} not in the root clique of the adjustment")
            keys = keep
            cov = Rinv_n @ Rinv_n.T
        else:
            rest = sep + [k for k in extra if k not in sep and k not in frontal]
            idx = dims.index(rest, parent_keys)
            cov_rr = parent_cov[idx][:, idx]  # rows then columns: half the time of np.ix_ here
            n_sep = S.shape[1]
            A = -Rinv_n @ S
            cov_Fr = A @ cov_rr[:n_sep, :]
            cov_FF = Rinv_n @ Rinv_n.T + cov_Fr[:, :n_sep] @ A.T
            keys = keep + rest
            cov = np.block([[cov_FF, cov_Fr], [cov_Fr.T, cov_rr]])
        at = dims.offsets(keys)
        e_idx = dims.index(extra, at)
        for k, d in zip(keep, dims(keep)):
            if k in wanted:
                cov_out[k] = cov[at[k]:at[k] + d, at[k]:at[k] + d].copy()
                cross_out[k] = cov[at[k]:at[k] + d, e_idx].copy()
        for i in range(clique.nrChildren()):
            child = clique[i]
            if _clique_id(child) in needed:
                stack.append((child, at, cov))
    return cov_out, cross_out


def pose_covariance_photo(cov_tangent: np.ndarray, R_k2l: np.ndarray) -> np.ndarray:
    """A pose's (6, 6) covariance in GTSAM's tangent -> [rotation, photo camera axes, rad; centre, local, m].

    GTSAM's Pose3 tangent is (w, v) in CV camera axes with ``C + R_k2l v``; the photo-axes rotation is ``F w``.
    """
    T = np.zeros((6, 6))
    T[:3, :3] = F_CV_PHOTO
    T[3:, 3:] = R_k2l
    return T @ cov_tangent @ T.T


def correlation(cov: np.ndarray) -> np.ndarray:
    """Correlation matrix of a covariance (zero rows stay zero)."""
    s = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        c = cov / np.outer(s, s)
    c[~np.isfinite(c)] = 0.0
    return c

"""Marginal covariances of the ISO adjustment, from the Bayes tree of the final linearisation.

The solver (:mod:`iso.adjust.solve`) eliminates the *shared* variables last (:func:`shared_keys`: boresight, lever
arm, intrinsics, strip biases, GNSS shifts), so they make up the root clique of the Bayes tree and their joint
covariance is the inverse of the root conditional's information, ``(R^T R)^-1`` (:func:`joint_covariance`): a
matrix of a few dozen rows, without eliminating anything again. Everything else (random-walk bias knots, poses)
comes from a top-down covariance recovery over the same Bayes tree (:func:`recover_covariances`), and so does the
joint covariance of the keys of any factor (:func:`recover_joint`, for the redundancy numbers).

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
        rows = []
        for k, d in zip(keys, self(keys)):
            a = at[k]
            rows.extend(range(a, a + d))
        return np.array(rows, dtype=np.int64)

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
    (d, e) (columns in the order of ``extra``); :func:`recover_joint` with one key per group."""
    wanted = list(dict.fromkeys(int(k) for k in wanted))
    blocks = recover_joint(bayes_tree, values, [(k,) for k in wanted], extra)
    dims = _Dims(values)
    cov_out, cross_out = {}, {}
    for k, block in zip(wanted, blocks):
        d = dims([k])[0]
        cov_out[k] = block[:d, :d].copy()
        cross_out[k] = block[:d, d:].copy()
    return cov_out, cross_out


def recover_joint(bayes_tree, values, groups, extra=()) -> list:
    """The joint covariance of each group of keys together with the ``extra`` keys, by top-down covariance
    recovery over the Bayes tree -> one (d_g + e, d_g + e) matrix per group, rows in the order of the group's keys
    and then of ``extra``.

    A clique's conditional is ``R x_F + S x_S = d`` with unit noise, so ``x_F = A x_S + R^-1 w`` with ``A = -R^-1 S``:
    ``cov_FF = R^-1 R^-T + A cov_SS A^T``, ``cov_F. = A cov_S.``. Starting at the root and going down only through
    the cliques on the paths to the groups, each clique's covariance comes from its parent's (the separator lies in
    the parent's frontals and separator). A group is read where its deepest key is frontal: the keys of any factor
    lie in that clique's frontals and separator, so the joint covariance of every factor's keys is found there (the
    selected inverse a redundancy number needs), without a dense inverse. Only the rows of the frontal keys that are
    in a group, in the separator of a clique further down, or extra are formed: a clique on the way costs about
    ``|F_n| (|F| + |S|) |S|``. The ``extra`` keys (e.g. the shared ones) are carried along; they must lie in the root
    clique. A group whose keys do not share a clique path is a NumericalError.
    """
    groups = [tuple(int(k) for k in g) for g in groups]
    extra = [int(k) for k in extra]
    extra_set = set(extra)
    dims = _Dims(values)
    needed: dict[int, object] = {}
    depth: dict[int, int] = {}

    def climb(clique) -> int:
        path = []
        while True:
            cid = _clique_id(clique)
            if cid in depth:
                break
            path.append((cid, clique))
            if clique.isRoot():
                depth[cid] = 0
                needed[cid] = clique
                path.pop()
                break
            clique = clique.parent()
        base = depth[_clique_id(clique)]
        for n, (cid, c) in enumerate(reversed(path), start=1):
            depth[cid] = base + n
            needed[cid] = c
        return _clique_id(path[0][1]) if path else _clique_id(clique)

    target_of_key: dict[int, int] = {}
    for g in groups:
        for key in g:
            if key not in target_of_key:
                target_of_key[key] = climb(bayes_tree[key])
    targets: dict[int, list] = {}
    for n, g in enumerate(groups):
        if g:
            cid = max((target_of_key[k] for k in g), key=lambda c: depth[c])
            targets.setdefault(cid, []).append(n)
    split = {cid: _frontal_split(c.conditional(), dims) for cid, c in needed.items()}
    handed: dict[int, set] = {cid: set() for cid in needed}
    in_group: dict[int, set] = {cid: set() for cid in needed}
    for cid, members in targets.items():
        for n in members:
            in_group[cid].update(groups[n])
    for cid, clique in needed.items():
        if not clique.isRoot():
            handed[_clique_id(clique.parent())].update(split[cid][1])
    out: list = [None] * len(groups)
    e_dim = sum(dims(extra))
    for n, g in enumerate(groups):
        if not g:
            out[n] = np.zeros((e_dim, e_dim))
    stack = [(root, None, None) for root in bayes_tree.roots() if _clique_id(root) in needed]
    while stack:
        clique, parent_keys, parent_cov = stack.pop()
        cid = _clique_id(clique)
        cond = clique.conditional()
        frontal, sep = split[cid]
        keep = [k for k in frontal if k in in_group[cid] or k in handed[cid] or k in extra_set]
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
            nf = cov_FF.shape[0]
            cov = np.empty((nf + cov_rr.shape[0],) * 2)  # np.block, without its per-call overhead
            cov[:nf, :nf] = cov_FF
            cov[:nf, nf:] = cov_Fr
            cov[nf:, :nf] = cov_Fr.T
            cov[nf:, nf:] = cov_rr
        at = dims.offsets(keys)
        mine = targets.get(cid, ())
        if mine:
            e_idx = dims.index(extra, at)
            for n in mine:
                missing = [describe_key(k) for k in groups[n] if k not in at]
                if missing:
                    raise NumericalError(f"{', '.join(missing)} not found with {describe_key(groups[n][0])} in the "
                                         "Bayes tree of the adjustment")
                idx = np.concatenate([dims.index(list(groups[n]), at), e_idx])
                out[n] = cov[idx][:, idx]
        for i in range(clique.nrChildren()):
            child = clique[i]
            if _clique_id(child) in needed:
                stack.append((child, at, cov))
    return out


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

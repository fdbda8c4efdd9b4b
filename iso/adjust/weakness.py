"""Weak geometry: what a flight cannot separate, named from the adjustment's own joint covariance.

The shared unknowns (boresights, lever arms, intrinsics, strip biases, GNSS shifts and drifts) have a joint
covariance from the root of the Bayes tree (:mod:`iso.adjust.marginals`); a random-walk bias adds each knot's
correlation with the boresight. Two unknowns whose correlation reaches :data:`CORRELATION_WARN` in magnitude are
ones the flight barely tells apart: the adjustment still returns numbers, but their sigmas are large and their
values trade against each other. Each such pair is named with what usually causes it and the flight that cures it:

* boresight and attitude bias: a constant INS offset in body axes turns the images exactly as a boresight does;
  only the bias prior and the bias's variation between strips (strip model) or in time (random walk) separate
  them, so a single strip, a short flight or a loose bias sigma leaves them together;
* lever arm and GNSS shift: no attitude variation (with one heading the lever arm is a constant offset, as a GNSS
  shift is);
* boresight and lever arm; focal length and a height (lever arm z, GNSS shift up): flat terrain flown at one
  height (a focal-length change is a height change);
* a GNSS shift and its drift: strips too short in time.

The condition number of the correlation matrix of the shared unknowns is reported beside them; at
:data:`CONDITION_SINGULAR` the system is singular to working precision and the adjustment is refused (an
:class:`iso.errors.InputError`, exit 2: the flight cannot determine what was asked) rather than return numbers.
"""

from __future__ import annotations

import numpy as np

from iso.errors import InputError

#: |correlation| from which two unknowns are called not separated by the flight.
CORRELATION_WARN = 0.9
#: Condition number of the shared unknowns' correlation matrix from which the system is singular: the
#: covariance's smallest direction is then rounding (1e12 ~ 1 / sqrt(machine epsilon) squared of a 1e-4 std).
CONDITION_SINGULAR = 1e12
#: Two strips fly the same line direction when their headings agree within this, modulo 180 deg.
SAME_DIRECTION_DEG = 20.0


def _family(label: str) -> tuple[str, str]:
    """(family, owner) of a correlation label (iso.adjust.pipeline._label)."""
    owner, _, what = label.rpartition(":")
    if what.startswith("boresight_"):
        return "boresight", owner
    if what.startswith("lever_arm_"):
        return "lever arm", owner
    if what in ("focal_px", "cx_px", "cy_px"):
        return "focal length" if what == "focal_px" else "principal point", owner
    if label.startswith("bias["):
        return "attitude bias", label[5:label.index("]")]
    if label.startswith("gnss_shift["):
        return "GNSS shift", label[11:label.index("]")]
    if label.startswith("gnss_drift["):
        return "GNSS drift", label[11:label.index("]")]
    return label, ""


def flight_directions(block) -> tuple[int, int]:
    """(number of strips, number of distinct line directions) of the flight, from the INS headings per strip."""
    from iso.geometry.rotations import T_NED_ENU, rph_deg_from_rot

    imgs = block.images
    R_b2n = T_NED_ENU @ np.asarray(imgs.R_b2l)  # local ENU -> NED at the origin: the heading of each record
    heading = np.asarray(rph_deg_from_rot(R_b2n)[2], dtype=float)
    strips = np.asarray(imgs.strip).astype(str)
    names = sorted(set(strips.tolist()))
    dirs = []
    for s in names:
        h = np.radians(heading[strips == s])
        # the mean line direction modulo 180 deg: average the doubled angle
        dirs.append(np.degrees(np.arctan2(np.sin(2 * h).mean(), np.cos(2 * h).mean()) / 2.0) % 180.0)
    distinct: list[float] = []
    for d in dirs:
        if all(min(abs(d - e), 180.0 - abs(d - e)) > SAME_DIRECTION_DEG for e in distinct):
            distinct.append(d)
    return len(names), len(distinct)


def _why(a: str, b: str, strips: int, directions: int) -> str:
    pair = {a, b}
    flight = f"the flight has {strips} strip{'s' * (strips != 1)} in {directions} line direction" \
             f"{'s' * (directions != 1)}"
    if pair == {"boresight", "attitude bias"}:
        return (f"a constant INS attitude offset (body axes) turns the images exactly as a boresight does, so only "
                f"the bias model's prior and its variation between strips or in time tell them apart; {flight}. "
                "More strips (independent strip offsets average out), a longer flight for a random walk, or a "
                "tighter declared bias sigma (if the INS is that good) separate them; the sigmas shown already "
                "carry the trade-off")
    if pair == {"lever arm", "GNSS shift"}:
        return (f"with little attitude variation a lever arm is a constant offset, as a GNSS shift is; {flight}: "
                "opposite headings separate them, or fix the lever arm to a surveyed value")
    if pair == {"boresight", "lever arm"}:
        return f"a lever arm moves the images as a small turn does over flat ground at one height; {flight}"
    if "focal length" in pair and pair & {"lever arm", "GNSS shift"}:
        return ("over flat terrain at one height a focal-length change is a height change: fly two heights or "
                "over relief, or keep the focal length fixed")
    if pair == {"GNSS shift", "GNSS drift"}:
        return "the strips are too short in time to tell a GNSS offset from its drift"
    return f"{flight}"


def weak_geometry(block, labels, corr, bias=None) -> list[str]:
    """Warnings naming the pairs of shared unknowns the flight cannot separate (module docstring), each with its
    correlation, and the condition number. InputError when the system is singular (:data:`CONDITION_SINGULAR`).

    ``labels``/``corr``: :attr:`iso.adjust.AdjustmentResult.correlations`; ``bias``: its
    :class:`iso.adjust.result.BiasEstimate` (a random walk's knot correlations with the boresight)."""
    labels = [str(x) for x in labels]
    corr = np.asarray(corr, dtype=float)
    out: list[str] = []
    if len(labels) == 0:
        return out
    strips, directions = flight_directions(block)
    ok = np.isfinite(np.diag(corr))
    eig = np.linalg.eigvalsh(corr[np.ix_(ok, ok)]) if ok.any() else np.ones(1)
    cond = float(eig[-1] / max(eig[0], 1e-300))
    fam = [_family(x) for x in labels]
    pairs: dict[tuple, tuple[float, str, str]] = {}
    n = len(labels)
    for i in range(n):
        for j in range(i + 1, n):
            if fam[i] == fam[j] or fam[i][0] == fam[j][0] and fam[i][0] in ("attitude bias", "GNSS shift"):
                continue  # within one unknown, or neighbouring strips of one model
            r = corr[i, j]
            if np.isfinite(r) and abs(r) >= CORRELATION_WARN:
                key = tuple(sorted((fam[i][0], fam[j][0])))
                if key not in pairs or abs(r) > abs(pairs[key][0]):
                    pairs[key] = (float(r), labels[i], labels[j])
    if bias is not None and getattr(bias, "corr_with_boresight", None) is not None:
        c = np.asarray(bias.corr_with_boresight, dtype=float)
        if c.size and np.nanmax(np.abs(c)) >= CORRELATION_WARN:
            k, a, b = np.unravel_index(np.nanargmax(np.abs(c)), c.shape)
            key = ("attitude bias", "boresight")
            r = float(c[k, a, b])
            if key not in pairs or abs(r) > abs(pairs[key][0]):
                axis = "xyz"[a]
                pairs[key] = (r, f"bias knot {k} ({axis})", f"boresight {('ax', 'ay', 'az')[b]}")
    if cond >= CONDITION_SINGULAR:
        named = "; ".join(f"{a} and {b} (correlation {r:+.6f})" for r, a, b in pairs.values())
        raise InputError(f"the flight cannot determine the unknowns asked for: the system is singular (condition "
                         f"number {cond:.2g} of the shared unknowns' correlations)"
                         + (f"; not separated: {named}" if named else "")
                         + "; fix one of each pair (a surveyed lever arm, no GNSS shift) or fly the geometry that "
                         "separates them")
    for (fa, fb), (r, a, b) in sorted(pairs.items(), key=lambda kv: -abs(kv[1][0])):
        out.append(f"weak geometry: {fa} and {fb} are not separated by this flight ({a} / {b}: correlation "
                   f"{r:+.3f}; condition number {cond:.3g}): {_why(fa, fb, strips, directions)}")
    return out

"""GTSAM keys of the iso factor graph: the one place where keys are made, described and checked.

Every variable of the integrated-sensor-orientation graph (docs/DESIGN.md "The factor graph") belongs to one key
family; its key is ``gtsam.symbol(letter, index)``:

======  ============  ====================================  ==================  ===============================
letter  family        index                                 value type          meaning
======  ============  ====================================  ==================  ===============================
``x``   pose          image index i (row of Images)         ``gtsam.Pose3``     camera pose, CV camera axes ->
                                                                                local ENU (``R_k2l``, centre C)
``b``   boresight     camera index                          ``gtsam.Rot3``      boresight B in CV camera axes
                                                                                (``F B_paper F``)
``a``   lever_arm     camera index                          Point3              camera centre minus GNSS/INS
                                                                                reference point, body FRD, m
``g``   bias          attitude-bias state k (a strip or a   Vector (size 3)     INS attitude error, body axes,
                      knot in time; the builder numbers)                        rad (``R_ins = R_b2l Exp(g)``)
``s``   gnss_shift    shift unit (the block, or a strip)    Point3              GNSS offset of the block or of a
                                                                                strip, local ENU, m
``d``   gnss_drift    shift unit                            Point3              GNSS drift of that unit, local
                                                                                ENU, m/s
``p``   point         point index j (tie points and GCPs)   Point3              ground point, local ENU, m
``k``   calibration   camera index                          ``gtsam.Cal3DS2``   intrinsics (self-calibration)
======  ============  ====================================  ==================  ===============================

"Point3" values are inserted with ``Values.insertPoint3`` and "Vector" values with ``Values.insert`` of a numpy
array. GTSAM stores them as different types, and a factor on a Vector (``BetweenFactorVector``,
``PriorFactorVector``) cannot read a Point3; :func:`insert_value` does the right one for each family and
:func:`check_graph_keys` checks the stored types.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from iso.errors import InputError

# gtsam.Symbol keeps the index in the low 56 bits.
_MAX_INDEX = (1 << 56) - 1


@dataclass(frozen=True)
class KeyFamily:
    """One family of keys: its symbol letter, what its index counts, and the GTSAM value type it holds."""

    letter: str
    name: str
    index_meaning: str
    value_type: str  # 'Pose3' | 'Rot3' | 'Point3' | 'Vector' | 'Cal3DS2'
    description: str


#: The key families by name (the table in the module docstring).
KEY_FAMILIES: dict[str, KeyFamily] = {
    f.name: f
    for f in (
        KeyFamily("x", "pose", "image", "Pose3", "pose of image"),
        KeyFamily("b", "boresight", "camera", "Rot3", "boresight of camera"),
        KeyFamily("a", "lever_arm", "camera", "Point3", "lever arm of camera"),
        KeyFamily("g", "bias", "bias state", "Vector", "attitude-bias state"),
        KeyFamily("s", "gnss_shift", "shift unit", "Point3", "GNSS shift of unit"),
        KeyFamily("d", "gnss_drift", "shift unit", "Point3", "GNSS drift of unit"),
        KeyFamily("p", "point", "point", "Point3", "ground point"),
        KeyFamily("k", "calibration", "camera", "Cal3DS2", "calibration of camera"),
    )
}
_BY_LETTER = {f.letter: f for f in KEY_FAMILIES.values()}


#: Bit position of a symbol's letter: ``gtsam.symbol(c, j) == (ord(c) << 56) | j`` (tests/unit/test_keys.py checks
#: it against gtsam).
_LETTER_SHIFT = 56


def _symbol(family: str, index) -> int:
    if type(index) is not int:  # the common case (a Python int) skips the slower checks
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise InputError(f"{KEY_FAMILIES[family].description} index must be an integer, got {index!r}")
        index = int(index)
    if not 0 <= index <= _MAX_INDEX:
        raise InputError(f"{KEY_FAMILIES[family].description} index must be in [0, 2^56), got {index}")
    return (ord(KEY_FAMILIES[family].letter) << _LETTER_SHIFT) | index


def keys_of(family: str, indices) -> list[int]:
    """Keys of many indices of one family (a name of :data:`KEY_FAMILIES`) at once -> list of Python ints.

    Vectorised: the indices are validated once as an array (integers in [0, 2^56), InputError otherwise), and the
    keys computed arithmetically, equal to ``gtsam.symbol(letter, index)`` for each.
    """
    if family not in KEY_FAMILIES:
        raise InputError(f"unknown key family {family!r}; one of {sorted(KEY_FAMILIES)}")
    idx = np.asarray(indices)
    if idx.size == 0:
        return []
    if idx.dtype == np.bool_ or not np.issubdtype(idx.dtype, np.integer):
        raise InputError(f"{KEY_FAMILIES[family].description} indices must be integers, got dtype {idx.dtype}")
    if int(idx.min()) < 0 or int(idx.max()) > _MAX_INDEX:
        bad = int(idx.min()) if int(idx.min()) < 0 else int(idx.max())
        raise InputError(f"{KEY_FAMILIES[family].description} index must be in [0, 2^56), got {bad}")
    base = np.uint64(ord(KEY_FAMILIES[family].letter) << _LETTER_SHIFT)
    return (idx.reshape(-1).astype(np.uint64) | base).tolist()


def pose_key(image: int) -> int:
    """Key of the camera pose (``Pose3``, CV camera axes -> local) of image ``image``."""
    return _symbol("pose", image)


def boresight_key(camera: int) -> int:
    """Key of the boresight (``Rot3`` in CV camera axes) of camera ``camera``."""
    return _symbol("boresight", camera)


def lever_arm_key(camera: int) -> int:
    """Key of the lever arm (Point3, body axes, m) of camera ``camera``."""
    return _symbol("lever_arm", camera)


def bias_key(k: int) -> int:
    """Key of attitude-bias state ``k`` (Vector of size 3, body axes, rad); per strip or per knot in time."""
    return _symbol("bias", k)


def gnss_shift_key(unit: int) -> int:
    """Key of the GNSS shift (Point3, local ENU, m) of shift unit ``unit`` (the block, or a strip)."""
    return _symbol("gnss_shift", unit)


def gnss_drift_key(unit: int) -> int:
    """Key of the GNSS drift (Point3, local ENU, m/s) of shift unit ``unit``."""
    return _symbol("gnss_drift", unit)


def point_key(j: int) -> int:
    """Key of ground point ``j`` (Point3, local ENU, m): tie points and GCPs share this family."""
    return _symbol("point", j)


def calibration_key(camera: int) -> int:
    """Key of the intrinsics (``Cal3DS2``) of camera ``camera``."""
    return _symbol("calibration", camera)


def parse_key(key: int) -> tuple[KeyFamily, int] | None:
    """``key`` -> (its family, its index), or None if it is not an iso key."""
    import gtsam

    sym = gtsam.Symbol(int(key))
    family = _BY_LETTER.get(chr(sym.chr()))
    return None if family is None else (family, int(sym.index()))


def key_index(key: int, family: str) -> int:
    """The index of ``key``, which must belong to ``family`` (a name of :data:`KEY_FAMILIES`), else InputError."""
    parsed = parse_key(key)
    if parsed is None or parsed[0].name != family:
        raise InputError(f"{describe_key(key)} is not a key of family {family!r}")
    return parsed[1]


def describe_key(key: int, names: Mapping[str, Sequence[str]] | None = None) -> str:
    """A key in words, for messages: ``"pose of image 3 (x3)"``.

    ``names`` optionally maps a family name to labels by index (e.g. ``{"pose": image_ids}``), giving
    ``"pose of image 3 'IMG_0042' (x3)"``. A key that is no iso key is described by its number.
    """
    import gtsam

    parsed = parse_key(key)
    if parsed is None:
        sym = gtsam.Symbol(int(key))
        shown = f", symbol {sym.string()!r}" if sym.chr() else ""
        return f"key {int(key)} (not an iso key{shown})"
    family, index = parsed
    text = f"{family.description} {index}"
    labels = (names or {}).get(family.name)
    if labels is not None and 0 <= index < len(labels):
        text += f" {str(labels[index])!r}"
    return f"{text} ({family.letter}{index})"


def insert_value(values, key: int, value) -> None:
    """Insert ``value`` under ``key`` as the GTSAM type its family holds; InputError if the key is already there.

    Pose3/Rot3/Cal3DS2 families take those objects; Point3 families take 3 numbers (``insertPoint3``); the bias
    family takes 3 numbers stored as a Vector.
    """
    import gtsam

    parsed = parse_key(key)
    if parsed is None:
        raise InputError(f"{describe_key(key)}: only iso keys can be inserted")
    if values.exists(int(key)):
        raise InputError(f"duplicated key: {describe_key(key)} is already in the Values")
    family = parsed[0]
    expected = {"Pose3": gtsam.Pose3, "Rot3": gtsam.Rot3, "Cal3DS2": gtsam.Cal3DS2}.get(family.value_type)
    if expected is not None:
        if not isinstance(value, expected):
            raise InputError(f"{describe_key(key)} needs a gtsam.{family.value_type}, got {type(value).__name__}")
        values.insert(int(key), value)
        return
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{describe_key(key)} needs 3 finite numbers, got {np.asarray(value).tolist()}")
    if family.value_type == "Point3":
        values.insertPoint3(int(key), v)
    else:
        values.insert(int(key), v)


def check_graph_keys(graph, values, *, allow_unused: bool = False) -> None:
    """Check that ``graph`` and ``values`` fit together before optimising; InputError naming the key if not.

    Checked: every factor's keys exist in ``values``; no factor lists the same key twice; every iso key holds its
    family's value type (a Point3 stored as a Vector, say, fails here and not deep inside a factor); and (unless
    ``allow_unused``) every variable in ``values`` is referenced by some factor (an unconstrained variable makes
    the normal equations singular).
    """
    used: set[int] = set()
    for i in range(graph.size()):
        factor = graph.at(i)
        if factor is None:  # a removed slot
            continue
        keys = [int(k) for k in factor.keys()]
        seen: set[int] = set()
        for k in keys:
            if k in seen:
                raise InputError(f"factor {i} lists {describe_key(k)} more than once (duplicated key)")
            seen.add(k)
            if not values.exists(k):
                raise InputError(f"factor {i} references {describe_key(k)}, which is not in the Values (missing key)")
        used.update(seen)
    for k in used:
        _check_type(values, k)
    if not allow_unused:
        unused = [int(k) for k in values.keys() if int(k) not in used]
        if unused:
            listed = ", ".join(describe_key(k) for k in unused[:5])
            more = f" and {len(unused) - 5} more" if len(unused) > 5 else ""
            raise InputError(f"no factor constrains {listed}{more} (unused variable in the Values)")


def _check_type(values, key: int) -> None:
    parsed = parse_key(key)
    if parsed is None:
        return
    family = parsed[0]
    getter = getattr(values, "at" + family.value_type)
    try:
        getter(int(key))
    except RuntimeError:
        raise InputError(f"{describe_key(key)} must hold a {family.value_type} (see iso.adjust.keys.insert_value)") from None

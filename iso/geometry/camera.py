"""The camera: intrinsics, lens distortion, projection and its inverse (CONVENTIONS.md §2d, FORMAT.md ``[camera]``).

Frames: ``c`` is the photogrammetric camera (x right, y up, z towards the viewer; it looks along -z), ``k`` the
computer-vision camera of OpenCV/GTSAM (x right, y down, z forward), ``F = R_c2k = R_k2c = diag(1, -1, -1)``.
Every rotation passed in is ``R_c2l``: photogrammetric camera axes to the local frame l (camera to world).

Pixels (FORMAT.md): ``u`` = column to the right, ``v`` = row down, (0, 0) at the centre of the top-left pixel, so
the image spans ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``. Photo coordinates (mm, frame c, principal point at the
origin): ``x = (u - cx) * pixel_mm``, ``y = -(v - cy) * pixel_mm``.

Distortion is the Brown/OpenCV model on normalised CV coordinates ``(xn, yn) = (x_k / z_k, y_k / z_k)``, with
``r2 = xn^2 + yn^2``:

    xd = xn (1 + k1 r2 + k2 r2^2 + k3 r2^3) + 2 p1 xn yn + p2 (r2 + 2 xn^2)
    yd = yn (1 + k1 r2 + k2 r2^2 + k3 r2^3) + p1 (r2 + 2 yn^2) + 2 p2 xn yn
    u = f xd + cx,   v = f yd + cy

which is ``cv2.projectPoints`` with ``dist = (k1, k2, p1, p2, k3)`` and, for k3 = 0, GTSAM ``Cal3DS2.uncalibrate``
(``Cal3DS2_Base.cpp``: ``g = 1 + k1 rr + k2 rr^2``, ``dx = 2 p1 xy + p2 (rr + 2 xx)``, ``dy = 2 p2 xy + p1 (rr +
2 yy)``). ``Cal3DS2`` has no k3; see :meth:`Camera.calibration_for_graph` for a camera that needs it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from iso.errors import InputError, NumericalError, shown
from iso.geometry.rotations import F_CV_PHOTO, check_rotation, rot3_from_matrix

#: Newton iterations allowed to invert the distortion (realistic lenses need 3-6).
_UNDISTORT_MAX_ITER = 50
#: Convergence of the inversion: size of the last Newton step in normalised units, relative to max(1, |xd|).
_UNDISTORT_TOL = 1e-12

#: Pixel pitches real cameras have, mm: 0.5 um (the smallest phone sensors have ~0.6 um) to 50 um (thermal
#: microbolometers have 12-25 um, the oldest 50 um). Outside it, the value is in another unit (um or m, a factor
#: 1000 off) and :class:`Camera` refuses it.
PIXEL_MM_RANGE = (0.0005, 0.05)
#: Focal lengths real lenses have, mm: 0.3 mm (micro cameras with a 0.35 mm sensor; phone ultra-wides have
#: 1.5 mm, UAV cameras 4-35 mm) to 2000 mm (the longest telephoto lenses; aerial cameras have 30-300 mm).
#: A value in um or m (a factor 1000 off) falls outside for every lens shorter than 300 mm; the field-of-view
#: check below catches the rest.
FOCAL_MM_RANGE = (0.3, 2000.0)
#: Horizontal fields of view ``2 atan(w / 2 f)`` a frame camera of this model can have, degrees: 1 deg (a 2000 mm
#: lens on a 35 mm sensor is 1.03 deg) to 170 deg (a pinhole with Brown distortion cannot image 180 deg; real
#: rectilinear lenses stop near 120 deg).
FOV_DEG_RANGE = (1.0, 170.0)
#: The unit mistakes the messages suggest: (factor from the value given to mm, the unit it was then given in).
_UNIT_GUESSES = ((1e-3, "um"), (1e3, "m"))

#: Image width and height a camera may have, pixels (the largest aerial sensors have about 26,000 x 17,000).
MAX_IMAGE_PX = 1_000_000

_DISTORTION = ("k1", "k2", "k3", "p1", "p2")
_TOML_KEYS = ("name", "width_px", "height_px", "focal_px", "focal_mm", "pixel_mm", "cx_px", "cy_px") + _DISTORTION


def _points(a, dim: int, name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """``a`` as an (N, dim) float array, and the leading shape to restore ((), or (N,))."""
    arr = np.asarray(a, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != dim:
        raise InputError(f"{name} must have shape ({dim},) or (N, {dim}), got {arr.shape}")
    return arr.reshape(-1, dim), arr.shape[:-1]


def _real(value, column: str) -> float:
    finite = False
    if not isinstance(value, bool) and isinstance(value, numbers.Real):
        try:
            finite = math.isfinite(float(value))
        except OverflowError:  # an integer beyond the float range
            pass
    if not finite:
        raise InputError(f"must be a finite number, got {shown(value)}", column=column)
    return float(value)


def _positive_int(value, column: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 < int(value) <= MAX_IMAGE_PX:
        raise InputError(f"must be a positive integer (at most {MAX_IMAGE_PX} pixels), got {shown(value)}",
                         column=column)
    return int(value)


def _unit_hint(key: str, value: float, lo: float, hi: float) -> str:
    """``": did you mean key = X (value um)?"`` when a factor 1000 brings ``value`` into [lo, hi], else ""."""
    for factor, unit in _UNIT_GUESSES:
        if lo <= value * factor <= hi:
            return f": did you mean {key} = {value * factor:.6g} ({value:g} {unit})?"
    return ""


def _range_problem(key: str, value: float, lo: float, hi: float, what: str) -> str | None:
    """The message for a length outside what cameras have (the key, the value, the likely mistake), or None."""
    if lo <= value <= hi:
        return None
    return (f"{key} = {value:g} is {value:g} mm; {what} are {lo:g}-{hi:g} mm"
            f"{_unit_hint(key, value, lo, hi) or ': check the unit'}")


def horizontal_fov_deg(width_px: int, focal_px: float) -> float:
    """The horizontal field of view of a pinhole camera, degrees: ``2 atan(w / 2 f)``."""
    return math.degrees(2.0 * math.atan(width_px / (2.0 * focal_px)))


def _fov_problem(width_px: int, focal_px: float, given: str, hints: tuple[str, str]) -> str | None:
    """The message for a field of view no frame camera has: ``given`` says how the focal length was given,
    ``hints`` the likely mistake when the field is too wide and when it is too narrow."""
    fov = horizontal_fov_deg(width_px, focal_px)
    lo, hi = FOV_DEG_RANGE
    if lo <= fov <= hi:
        return None
    return (f"{given} gives a horizontal field of view of {fov:.3g} deg (2 atan(w / 2 f), w = {width_px} px); "
            f"frame cameras have {lo:g}-{hi:g} deg: {hints[0] if fov > hi else hints[1]}")


@dataclass(frozen=True)
class Camera:
    """A frame camera: square pixels, no skew, Brown/OpenCV distortion (see the module docstring).

    ``focal_px`` (f) and the principal point ``(cx_px, cy_px)`` are in pixels; ``pixel_mm`` (pixel pitch, mm) is
    optional and only needed for photo coordinates in mm. Validated on construction (InputError naming the field),
    with what real cameras have: ``pixel_mm`` in :data:`PIXEL_MM_RANGE` and a horizontal field of view in
    :data:`FOV_DEG_RANGE` (a value outside is a unit mistake; the message suggests the likely one).
    """

    name: str
    width_px: int
    height_px: int
    focal_px: float
    cx_px: float
    cy_px: float
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    pixel_mm: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"camera name must be a non-empty string, got {shown(self.name)}", column="name")
        for key in ("width_px", "height_px"):
            object.__setattr__(self, key, _positive_int(getattr(self, key), key))
        for key in ("focal_px", "cx_px", "cy_px") + _DISTORTION:
            object.__setattr__(self, key, _real(getattr(self, key), key))
        if self.focal_px <= 0.0:
            raise InputError(f"focal length must be > 0, got {self.focal_px}", column="focal_px")
        if self.pixel_mm is not None:
            pix = _real(self.pixel_mm, "pixel_mm")
            if pix <= 0.0:
                raise InputError(f"pixel size must be > 0, got {pix}", column="pixel_mm")
            problem = _range_problem("pixel_mm", pix, *PIXEL_MM_RANGE, "camera pixels")
            if problem:
                raise InputError(problem, column="pixel_mm")
            object.__setattr__(self, "pixel_mm", pix)
        for key, size in (("cx_px", self.width_px), ("cy_px", self.height_px)):
            if not -0.5 <= getattr(self, key) <= size - 0.5:
                raise InputError(f"principal point {getattr(self, key)} lies outside the image [-0.5, {size - 0.5}]",
                                 column=key)
        problem = _fov_problem(self.width_px, self.focal_px, f"focal_px = {self.focal_px:g}",
                               (f"is it the focal length in mm (then give focal_mm = {self.focal_px:g} with "
                                f"pixel_mm)?", "focal_px is in pixels: is it in another unit?"))
        if problem:
            raise InputError(problem, column="focal_px")

    # ------------------------------------------------------------------------------------------- constructors
    @classmethod
    def from_focal_mm(cls, name: str, width_px: int, height_px: int, focal_mm: float, pixel_mm: float,
                      cx_px: float, cy_px: float, **distortion: float) -> "Camera":
        """A camera from a focal length and a pixel pitch, both in mm (``focal_px = focal_mm / pixel_mm``).

        Beyond :class:`Camera`'s checks: ``focal_mm`` in :data:`FOCAL_MM_RANGE`, and the errors name the key given
        (``focal_mm``, ``pixel_mm``), pixel pitch first (a pitch in um makes any focal length look wrong).
        """
        focal_mm = _real(focal_mm, "focal_mm")
        pixel_mm = _real(pixel_mm, "pixel_mm")
        for key, value in (("focal_mm", focal_mm), ("pixel_mm", pixel_mm)):
            if value <= 0.0:
                raise InputError(f"must be > 0, got {value}", column=key)
        for key, value, limits, what in (("pixel_mm", pixel_mm, PIXEL_MM_RANGE, "camera pixels"),
                                         ("focal_mm", focal_mm, FOCAL_MM_RANGE, "camera focal lengths")):
            problem = _range_problem(key, value, *limits, what)
            if problem:
                raise InputError(problem, column=key)
        if isinstance(width_px, numbers.Integral) and not isinstance(width_px, bool) and width_px > 0:
            problem = _fov_problem(int(width_px), focal_mm / pixel_mm,
                                   f"focal_mm = {focal_mm:g} with pixel_mm = {pixel_mm:g} (focal_px = "
                                   f"{focal_mm / pixel_mm:.6g})",
                                   ("is focal_mm in m or cm?", "is focal_mm in um, or pixel_mm too small?"))
            if problem:
                raise InputError(problem, column="focal_mm")
        return cls(name, width_px, height_px, focal_mm / pixel_mm, cx_px, cy_px, pixel_mm=pixel_mm, **distortion)

    @classmethod
    def from_toml_table(cls, table: Mapping[str, Any], *, file=None, key_prefix: str = "camera") -> "Camera":
        """A camera from a FORMAT.md ``[camera]`` table (already parsed by tomllib).

        Keys: ``name`` (default "main"), ``width_px``, ``height_px``, ``cx_px``, ``cy_px`` (required), exactly one
        of ``focal_px`` or ``focal_mm`` (the latter with ``pixel_mm``), optional ``pixel_mm`` and ``k1 k2 k3 p1
        p2`` (default 0). Unknown keys are an error. Errors are InputErrors with ``file`` and the key path
        (``camera.focal_px``) as column.
        """
        def fail(message: str, key: str | None):
            return InputError(message, file=file, column=key_prefix if key is None else f"{key_prefix}.{key}")

        if not isinstance(table, Mapping):
            raise fail(f"must be a table, got {type(table).__name__}", None)
        unknown = sorted(set(table) - set(_TOML_KEYS))
        if unknown:
            raise fail(f"unknown key; allowed keys are {', '.join(_TOML_KEYS)}", unknown[0])
        for key in ("width_px", "height_px", "cx_px", "cy_px"):
            if key not in table:
                raise fail("missing key", key)
        if ("focal_px" in table) == ("focal_mm" in table):
            raise fail("give exactly one of focal_px or focal_mm (with pixel_mm)", "focal_px")
        if "focal_mm" in table and "pixel_mm" not in table:
            raise fail("focal_mm needs pixel_mm", "pixel_mm")
        try:
            values = {k: table[k] for k in ("name", "width_px", "height_px", "cx_px", "cy_px") + _DISTORTION
                      if k in table}
            values.setdefault("name", "main")
            pixel_mm = table.get("pixel_mm")
            if "focal_mm" in table:
                return cls.from_focal_mm(focal_mm=table["focal_mm"], pixel_mm=pixel_mm, **values)
            return cls(focal_px=table["focal_px"], pixel_mm=pixel_mm, **values)
        except InputError as err:
            raise fail(err.message, err.column) from None

    def intrinsics_dict(self) -> dict[str, Any]:
        """The FORMAT.md ``[camera]`` keys (focal as ``focal_px``): ``from_toml_table`` rebuilds this camera."""
        out: dict[str, Any] = {"name": self.name, "width_px": self.width_px, "height_px": self.height_px,
                               "focal_px": self.focal_px}
        if self.pixel_mm is not None:
            out["pixel_mm"] = self.pixel_mm
        out.update(cx_px=self.cx_px, cy_px=self.cy_px)
        out.update({k: getattr(self, k) for k in _DISTORTION})
        return out

    # ----------------------------------------------------------------------------------------------- intrinsics
    def _pixel_mm(self, what: str) -> float:
        if self.pixel_mm is None:
            raise InputError(f"camera {self.name!r} has no pixel_mm, which {what} needs", column="pixel_mm")
        return self.pixel_mm

    @property
    def focal_mm(self) -> float:
        """Focal length in mm (needs ``pixel_mm``; InputError otherwise)."""
        return self.focal_px * self._pixel_mm("focal_mm")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 calibration matrix ``[[f, 0, cx], [0, f, cy], [0, 0, 1]]`` (CV axes)."""
        return np.array([[self.focal_px, 0.0, self.cx_px], [0.0, self.focal_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(getattr(self, k) != 0.0 for k in _DISTORTION)

    def to_cal3ds2(self):
        """``gtsam.Cal3DS2(f, f, 0, cx, cy, k1, k2, p1, p2)``; InputError if k3 != 0 (Cal3DS2 has no k3)."""
        import gtsam

        if self.k3 != 0.0:
            raise InputError(f"camera {self.name!r} has k3 = {self.k3}, which gtsam.Cal3DS2 cannot carry; "
                             "use calibration_for_graph()", column="k3")
        return gtsam.Cal3DS2(self.focal_px, self.focal_px, 0.0, self.cx_px, self.cy_px,
                             self.k1, self.k2, self.p1, self.p2)

    def calibration_for_graph(self) -> tuple[Any, "PixelUndistortion | None"]:
        """The calibration a GTSAM projection factor should use, and how to prepare the measurements.

        k3 == 0: ``(self.to_cal3ds2(), None)``; measured pixels go into the factor as they are.
        k3 != 0: ``(Cal3DS2 without distortion (same f, cx, cy), undistort)``; ``undistort(uv)`` maps measured
        (distorted) pixels to ideal pixels, which the distortion-free calibration then predicts exactly.
        The measurement noise changes with the mapping: ``cov_ideal = J cov J^T`` with ``J = undistort.jacobian(uv)``
        (``undistort.cov_ideal_px2``). J differs from I by the local slope of the distortion (a few % at the
        corners of a typical lens), so keeping sigma_px unchanged is a first-order approximation in the distortion.
        """
        import gtsam

        if self.k3 == 0.0:
            return self.to_cal3ds2(), None
        ideal = gtsam.Cal3DS2(self.focal_px, self.focal_px, 0.0, self.cx_px, self.cy_px, 0.0, 0.0, 0.0, 0.0)
        return ideal, PixelUndistortion(self)

    # ---------------------------------------------------------------------------------------------- distortion
    def distort_normalized(self, xn) -> np.ndarray:
        """Ideal normalised CV coordinates (N, 2) -> distorted ones (N, 2) (model in the module docstring)."""
        p, shape = _points(xn, 2, "xn")
        x, y = p[:, 0], p[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.stack([xd, yd], -1).reshape(shape + (2,))

    def distort_jacobian_normalized(self, xn) -> np.ndarray:
        """d(distorted)/d(ideal) of :meth:`distort_normalized`, shape (N, 2, 2) (or (2, 2) for one point)."""
        p, shape = _points(xn, 2, "xn")
        x, y = p[:, 0], p[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        dradial_dr2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)
        J = np.empty(p.shape[:1] + (2, 2))
        J[:, 0, 0] = radial + 2.0 * x * x * dradial_dr2 + 2.0 * self.p1 * y + 6.0 * self.p2 * x
        J[:, 0, 1] = 2.0 * x * y * dradial_dr2 + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        J[:, 1, 0] = 2.0 * x * y * dradial_dr2 + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        J[:, 1, 1] = radial + 2.0 * y * y * dradial_dr2 + 6.0 * self.p1 * y + 2.0 * self.p2 * x
        return J.reshape(shape + (2, 2))

    def undistort_normalized(self, xd) -> np.ndarray:
        """Distorted normalised coordinates (N, 2) -> ideal ones, by Newton's method on the exact model.

        A point is done once a Newton step is below ``1e-12 * max(1, |xd|)``; that step is applied, and Newton
        converges quadratically, so the result is exact to rounding (~1e-16; 3-6 iterations for real lenses).
        Non-finite rows stay NaN. NumericalError if a point does not converge or lies beyond the fold of the model
        (where the Jacobian's determinant is <= 0 and the inverse is not unique).
        """
        target, shape = _points(xd, 2, "xd")
        if not self.has_distortion:
            return target.copy().reshape(shape + (2,))
        todo = np.all(np.isfinite(target), axis=1)
        x = np.where(todo[:, None], target, np.nan)
        tol = _UNDISTORT_TOL * np.maximum(1.0, np.linalg.norm(np.nan_to_num(target), axis=1))
        for _ in range(_UNDISTORT_MAX_ITER):
            if not np.any(todo):
                return x.reshape(shape + (2,))
            r = self.distort_normalized(x[todo]) - target[todo]
            J = self.distort_jacobian_normalized(x[todo])
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            if not np.all(det > 0.0):
                raise NumericalError(f"camera {self.name!r}: distortion is not invertible at normalised "
                                     f"{target[todo][~(det > 0.0)][0].tolist()} (beyond the fold of the model)")
            step = np.stack([J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1],
                             J[:, 0, 0] * r[:, 1] - J[:, 1, 0] * r[:, 0]], -1) / det[:, None]
            x[todo] -= step
            done = np.linalg.norm(step, axis=1) <= tol[todo]
            todo[np.flatnonzero(todo)[done]] = False
        if not np.any(todo):
            return x.reshape(shape + (2,))
        raise NumericalError(f"camera {self.name!r}: undistortion did not converge in {_UNDISTORT_MAX_ITER} "
                             f"iterations for {int(np.sum(todo))} point(s), e.g. normalised {target[todo][0].tolist()}")

    # ----------------------------------------------------------------------------------- pixels and photo (mm)
    def photo_mm_from_pixel(self, uv) -> np.ndarray:
        """Pixels (u right, v down) -> photo coordinates (mm, x right, y up): ``x = (u-cx) pix, y = -(v-cy) pix``.

        Purely affine: distorted pixels give distorted photo coordinates. Needs ``pixel_mm``.
        """
        p, shape = _points(uv, 2, "uv")
        pix = self._pixel_mm("photo coordinates")
        return np.stack([(p[:, 0] - self.cx_px) * pix, -(p[:, 1] - self.cy_px) * pix], -1).reshape(shape + (2,))

    def pixel_from_photo_mm(self, xy_mm) -> np.ndarray:
        """Photo coordinates (mm) -> pixels, the inverse of :meth:`photo_mm_from_pixel`."""
        p, shape = _points(xy_mm, 2, "xy_mm")
        pix = self._pixel_mm("photo coordinates")
        return np.stack([self.cx_px + p[:, 0] / pix, self.cy_px - p[:, 1] / pix], -1).reshape(shape + (2,))

    def contains(self, uv, margin_px: float = 0.0) -> np.ndarray:
        """Bool mask: inside ``[-0.5 + m, w - 0.5 - m] x [-0.5 + m, h - 0.5 - m]``, m = margin_px (NaN -> False)."""
        p, shape = _points(uv, 2, "uv")
        m = float(margin_px)
        with np.errstate(invalid="ignore"):
            inside = ((p[:, 0] >= -0.5 + m) & (p[:, 0] <= self.width_px - 0.5 - m)
                      & (p[:, 1] >= -0.5 + m) & (p[:, 1] <= self.height_px - 0.5 - m))
        return inside.reshape(shape)

    # -------------------------------------------------------------------------------- projection and its inverse
    def project(self, R_c2l, C_l, X_l) -> tuple[np.ndarray, np.ndarray]:
        """Project local points into the image (with distortion): returns ``(uv (N, 2), in_front (N,) bool)``.

        ``R_c2l`` (3, 3) photogrammetric camera to local, ``C_l`` (3,) the perspective centre, ``X_l`` (N, 3);
        a pose per point ((N, 3, 3), (N, 3)) also works. With ``d = R_c2l^T (X - C)``: ``xn = -d1/d3``,
        ``yn = d2/d3`` (collinearity ``x = -f d1/d3, y = -f d2/d3`` in frame c). Points not in front of the camera
        (``d3 >= 0``) get ``in_front = False`` and uv = NaN, so that a mirrored image point is never used by
        mistake. Note the polynomial model is only meaningful inside the calibrated field of view: far outside it
        a strong barrel distortion can fold points back into the image; use :meth:`contains` on ideal coordinates
        or limit the field angle when simulating.
        """
        X, shape = _points(X_l, 3, "X_l")
        R = check_rotation(R_c2l, "R_c2l")
        C = np.asarray(C_l, dtype=float)
        d = np.einsum("...ji,...j->...i", R, X - C)
        in_front = d[:, 2] < 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = np.stack([-d[:, 0] / d[:, 2], d[:, 1] / d[:, 2]], -1)
        xn[~in_front] = np.nan
        uv = self.focal_px * self.distort_normalized(xn) + np.array([self.cx_px, self.cy_px])
        return uv.reshape(shape + (2,)), in_front.reshape(shape)

    def ray_l_from_pixel(self, R_c2l, uv) -> np.ndarray:
        """Measured (distorted) pixels -> unit viewing directions in l (N, 3): the inverse of :meth:`project`.

        ``C_l + s * ray`` with ``s > 0`` is the line of sight of the pixel.
        """
        p, shape = _points(uv, 2, "uv")
        R = check_rotation(R_c2l, "R_c2l")
        xn = self.undistort_normalized((p - np.array([self.cx_px, self.cy_px])) / self.focal_px)
        d_c = np.stack([xn[:, 0], -xn[:, 1], -np.ones(len(xn))], -1)  # = F @ (xn, yn, 1)
        d_l = np.einsum("...ij,...j->...i", R, d_c)
        return (d_l / np.linalg.norm(d_l, axis=-1, keepdims=True)).reshape(shape + (3,))


@dataclass(frozen=True)
class PixelUndistortion:
    """Measured (distorted) pixels -> ideal pixels of the same camera without distortion (same f, cx, cy)."""

    camera: Camera

    def _normalized(self, uv) -> tuple[np.ndarray, tuple[int, ...]]:
        p, shape = _points(uv, 2, "uv")
        cam = self.camera
        return cam.undistort_normalized((p - np.array([cam.cx_px, cam.cy_px])) / cam.focal_px), shape

    def __call__(self, uv) -> np.ndarray:
        xn, shape = self._normalized(uv)
        cam = self.camera
        return (cam.focal_px * xn + np.array([cam.cx_px, cam.cy_px])).reshape(shape + (2,))

    def jacobian(self, uv) -> np.ndarray:
        """d(ideal px)/d(measured px), (N, 2, 2): the inverse of the distortion's Jacobian at the ideal point."""
        xn, shape = self._normalized(uv)
        return np.linalg.inv(self.camera.distort_jacobian_normalized(xn)).reshape(shape + (2, 2))

    def cov_ideal_px2(self, uv, sigma_px) -> np.ndarray:
        """Covariance (px^2, (N, 2, 2)) of the ideal pixels for isotropic measurement sigmas ``sigma_px``."""
        J = self.jacobian(np.atleast_2d(uv))
        s2 = np.broadcast_to(np.asarray(sigma_px, dtype=float) ** 2, J.shape[:1])
        return s2[:, None, None] * J @ np.swapaxes(J, -1, -2)


# ----------------------------------------------------------------------------------------------- GTSAM poses
def pose3_from_photo(R_c2l, C_l):
    """Photogrammetric EO (``R_c2l``, centre ``C_l``) -> ``gtsam.Pose3(Rot3(R_c2l @ F), C_l)``, CV camera axes."""
    import gtsam

    R_k2l = check_rotation(R_c2l, "R_c2l") @ F_CV_PHOTO
    C = np.asarray(C_l, dtype=float)
    if C.shape != (3,) or not np.all(np.isfinite(C)):
        raise InputError(f"C_l must be 3 finite numbers, got {C.tolist()}")
    return gtsam.Pose3(rot3_from_matrix(R_k2l), C)


def photo_from_pose3(pose) -> tuple[np.ndarray, np.ndarray]:
    """``gtsam.Pose3`` in CV camera axes -> ``(R_c2l, C_l)``: ``R_c2l = R_k2l @ F``."""
    return (np.asarray(pose.rotation().matrix(), dtype=float) @ F_CV_PHOTO,
            np.asarray(pose.translation(), dtype=float).copy())

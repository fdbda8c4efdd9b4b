"""Typed, validated records of a photogrammetric block, in the local frame (docs/DESIGN.md "Data flow").

The readers (:mod:`iso.project`) turn a project folder into a :class:`Block`; every algorithm takes a Block (or
parts of it) and never reads files. Bulk measurements are N-row numpy arrays, not lists of small objects.

Frames and names (CONVENTIONS.md): ``l`` is the local ENU tangent plane of :attr:`Block.frame`; ``b`` the IMU body
(FRD); ``c`` the photogrammetric camera (x right, y up, z back). ``R_b2l[i]`` maps body to local for image i.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from iso.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    from iso.geometry.camera import Camera
    from iso.geometry.frames import LocalFrame

ATTITUDE_CONVENTIONS = ("rph-ned", "opk", "pok")
BIAS_MODELS = ("none", "strip", "random-walk")
POINT_ROLES = ("gcp", "check")


def _frozen_array(a, dtype=float, shape_tail: tuple[int, ...] = (), name: str = "array") -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    if shape_tail and arr.shape[1:] != shape_tail:
        raise InputError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    arr.setflags(write=False)
    return arr


def _check_fields(obj, table: str, vectors, scalars, positive_vectors: bool = False) -> None:
    """Freeze and check the fields of a frozen dataclass read from ``[table]``: ``vectors`` 3 finite numbers (> 0
    with ``positive_vectors``), ``scalars`` a finite number >= 0; an InputError names ``table.field``."""
    for name in vectors:
        v = _frozen_array(getattr(obj, name))
        if v.shape != (3,) or not np.all(np.isfinite(v)) or (positive_vectors and np.any(v <= 0)):
            what = "3 numbers > 0" if positive_vectors else "3 finite numbers"
            raise InputError(f"{table}.{name} must be {what}, got {v.tolist()}")
        object.__setattr__(obj, name, v)
    for name in scalars:
        s = float(getattr(obj, name))
        if not np.isfinite(s) or s < 0:
            raise InputError(f"{table}.{name} must be a finite number >= 0, got {s}")
        object.__setattr__(obj, name, s)


@dataclass(frozen=True)
class Mount:
    """How the camera sits on the IMU (FORMAT.md ``[mount]``).

    ``R_c2b``: nominal mount, photogrammetric camera axes to body FRD axes. ``lever_arm_m``: camera perspective
    centre minus GNSS/INS reference point, body axes (forward, right, down). ``boresight_deg``: the a priori
    boresight (ax, ay, az) in the paper's convention (CONVENTIONS.md §2f), with one σ for all three angles.
    """

    R_c2b: np.ndarray
    lever_arm_m: np.ndarray
    lever_arm_sigma_m: float = 0.01
    boresight_deg: np.ndarray = field(default_factory=lambda: np.zeros(3))
    boresight_sigma_deg: float = 3.0

    def __eq__(self, other) -> bool:
        """Equal values (the arrays compared element by element)."""
        if not isinstance(other, Mount):
            return NotImplemented
        return (np.array_equal(self.R_c2b, other.R_c2b) and np.array_equal(self.lever_arm_m, other.lever_arm_m)
                and np.array_equal(self.boresight_deg, other.boresight_deg)
                and self.lever_arm_sigma_m == other.lever_arm_sigma_m
                and self.boresight_sigma_deg == other.boresight_sigma_deg)

    __hash__ = None  # holds arrays

    def __post_init__(self):
        from iso.geometry.rotations import check_rotation

        object.__setattr__(self, "R_c2b", _frozen_array(check_rotation(self.R_c2b, "mount.nominal")))
        _check_fields(self, "mount", ("lever_arm_m", "boresight_deg"), ("lever_arm_sigma_m", "boresight_sigma_deg"))


@dataclass(frozen=True)
class GnssInsSettings:
    """FORMAT.md ``[gnss_ins]``: the meaning of images.csv and the default stochastic model."""

    position_crs: str = "EPSG:4979"
    attitude: str = "rph-ned"
    position_sigma_m: np.ndarray = field(default_factory=lambda: np.array([0.05, 0.05, 0.10]))
    attitude_sigma_deg: np.ndarray = field(default_factory=lambda: np.array([0.005, 0.005, 0.008]))
    attitude_bias: str = "none"
    attitude_bias_sigma_deg: float = 0.01
    attitude_bias_walk_deg_per_sqrt_s: float = 0.0005

    def __post_init__(self):
        if self.attitude not in ATTITUDE_CONVENTIONS:
            raise InputError(f"gnss_ins.attitude must be one of {ATTITUDE_CONVENTIONS}, got {self.attitude!r}")
        if self.attitude_bias not in BIAS_MODELS:
            raise InputError(f"gnss_ins.attitude_bias must be one of {BIAS_MODELS}, got {self.attitude_bias!r}")
        _check_fields(self, "gnss_ins", ("position_sigma_m", "attitude_sigma_deg"),
                      ("attitude_bias_sigma_deg", "attitude_bias_walk_deg_per_sqrt_s"), positive_vectors=True)


@dataclass(frozen=True)
class ProjectConfig:
    """The whole of project.toml (FORMAT.md), typed. ``origin`` is "auto" or (lat_deg, lon_deg, h_m).

    ``mount`` is the top-level ``[mount]``; ``mounts`` holds one :class:`Mount` per camera (same order as
    ``cameras``): a camera's own ``[cameras.mount]`` merged over ``[mount]``, or ``[mount]`` itself. Not given, it
    is ``(mount,) * len(cameras)``. With one camera it is always ``(mount,)`` (a single camera's own table is
    merged into ``mount`` by the reader). Entries that are the top-level mount object follow it: after
    ``dataclasses.replace(config, mount=m)`` (or with other cameras) they are ``m``, while a camera's own mount
    stays as it is. Use :meth:`mount_of` for the mount of an image's camera.
    """

    name: str
    cameras: tuple["Camera", ...]
    mount: Mount
    gnss_ins: GnssInsSettings
    origin: str | tuple[float, float, float] = "auto"
    output_crs: str | None = None
    points_crs: str = "EPSG:4979"
    points_height: str = "ellipsoidal"
    sigma_px: float = 0.5
    format: str = "iso-project/1"
    mounts: tuple[Mount, ...] = ()
    #: The top-level mount the inherited entries of ``mounts`` were taken from (so that ``replace`` can follow it).
    _mount_basis: Mount | None = field(default=None, repr=False, compare=False, kw_only=True)

    def __post_init__(self):
        if not self.cameras:
            raise InputError("a project needs at least one camera")
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise InputError(f"camera names must be unique, got {names}")
        if not (np.isfinite(self.sigma_px) and self.sigma_px > 0):
            raise InputError(f"observations.sigma_px must be > 0, got {self.sigma_px}")
        if not isinstance(self.mount, Mount):
            raise InputError(f"mount must be a Mount, got {type(self.mount).__name__}")
        n, basis = len(self.cameras), self._mount_basis
        mounts = tuple(self.mounts)
        if not mounts or (basis is not None and all(m is basis for m in mounts)):
            mounts = (self.mount,) * n
        elif basis is not None:
            mounts = tuple(self.mount if m is basis else m for m in mounts)
        if len(mounts) != n:
            raise InputError(f"mounts has {len(mounts)} entries, expected one per camera ({n})")
        for i, m in enumerate(mounts):
            if not isinstance(m, Mount):
                raise InputError(f"mounts[{i}] must be a Mount, got {type(m).__name__}")
        if n == 1 and mounts[0] is not self.mount:
            if mounts[0] != self.mount:
                raise InputError("a project with one camera has one mount: mounts must be (mount,)")
            mounts = (self.mount,)
        object.__setattr__(self, "mounts", mounts)
        object.__setattr__(self, "_mount_basis", self.mount)

    def mount_of(self, camera_index: int) -> Mount:
        """The mount of camera ``camera_index`` (an index into ``cameras``, as ``Images.camera`` holds)."""
        return self.mounts[int(camera_index)]

    @property
    def has_camera_mounts(self) -> bool:
        """Whether some camera's mount differs from the top-level ``[mount]`` (then project.toml needs
        ``[cameras.mount]`` tables)."""
        return any(m is not self.mount and m != self.mount for m in self.mounts)

    @property
    def report_crs(self) -> str:
        """The CRS results are reported in: ``output_crs``, by default the points' CRS."""
        return self.output_crs or self.points_crs

    def camera_index(self, name: str) -> int:
        for i, cam in enumerate(self.cameras):
            if cam.name == name:
                return i
        raise InputError(f"unknown camera {name!r}; the project has {[c.name for c in self.cameras]}")


@dataclass(frozen=True)
class Images:
    """One row per image (images.csv), converted to the local frame.

    ``position_l``: GNSS/INS reference point in the local frame (m). ``lat_lon_h``: the same point, geodetic
    (deg, deg, m ellipsoidal). ``angles_deg``: the attitude angles as in the file, in the order of the project's
    attitude convention. ``R_b2l``: the body-to-local rotation they mean (for opk/pok, through the nominal mount
    of the row's camera: ``R_b^l = R_c^l M_c^T``). ``sigma_position_m``: east, north, up. ``sigma_attitude_deg``:
    per attitude column.

    ``exposure`` (N,) int64: the exposure (the GNSS/INS record) of each row, numbered 0, 1, ... in order of first
    appearance; the images of a multi-camera rig taken at one instant share it, and share one GNSS/INS record
    (their position and attitude values are that record's, repeated). Default ``arange(N)``: every image its own
    exposure. Checked here: one camera at most once per exposure, and the same ``time_s`` and ``strip`` within an
    exposure (the reader also checks that the positions and attitudes agree).
    """

    ids: np.ndarray
    time_s: np.ndarray
    strip: np.ndarray
    camera: np.ndarray
    position_l: np.ndarray
    lat_lon_h: np.ndarray
    angles_deg: np.ndarray
    R_b2l: np.ndarray
    sigma_position_m: np.ndarray
    sigma_attitude_deg: np.ndarray
    exposure: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.ids)
        object.__setattr__(self, "ids", _frozen_array(self.ids, dtype=object))
        object.__setattr__(self, "strip", _frozen_array(self.strip, dtype=object))
        object.__setattr__(self, "time_s", _frozen_array(self.time_s))
        object.__setattr__(self, "camera", _frozen_array(self.camera, dtype=np.int64))
        for name in ("position_l", "lat_lon_h", "angles_deg", "sigma_position_m", "sigma_attitude_deg"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), shape_tail=(3,), name=f"images.{name}"))
        object.__setattr__(self, "R_b2l", _frozen_array(self.R_b2l, shape_tail=(3, 3), name="images.R_b2l"))
        for name in ("time_s", "strip", "camera", "position_l", "lat_lon_h", "angles_deg", "R_b2l",
                     "sigma_position_m", "sigma_attitude_deg"):
            if len(getattr(self, name)) != n:
                raise InputError(f"images.{name} has {len(getattr(self, name))} rows, expected {n}")
        if len(set(self.ids.tolist())) != n:
            raise InputError("image ids must be unique")
        self._set_exposure(n)

    def _set_exposure(self, n: int):
        exposure = np.arange(n, dtype=np.int64) if self.exposure is None else np.asarray(self.exposure)
        if exposure.shape != (n,) or (n and not np.issubdtype(exposure.dtype, np.integer)):
            raise InputError(f"images.exposure must be {n} integers, got shape {exposure.shape} of {exposure.dtype}")
        exposure = _frozen_array(exposure, dtype=np.int64)
        object.__setattr__(self, "exposure", exposure)
        if n == 0:
            return
        values, first = np.unique(exposure, return_index=True)
        if values[0] != 0 or values[-1] != len(values) - 1 or np.any(np.diff(first) <= 0):
            raise InputError("images.exposure must number the exposures 0, 1, 2, ... in order of first appearance")
        ref = first[exposure]  # each row's exposure's first row
        order = np.lexsort((np.arange(n), self.camera, exposure))
        twice = (exposure[order][1:] == exposure[order][:-1]) & (self.camera[order][1:] == self.camera[order][:-1])
        if np.any(twice):
            row, other = int(order[1:][twice][0]), int(order[:-1][twice][0])
            raise InputError(f"images {self.ids[other]!r} and {self.ids[row]!r} are of the same camera and the same "
                             f"exposure; a camera takes one image per exposure")
        for name in ("time_s", "strip"):
            values = getattr(self, name)
            bad = values != values[ref]
            if np.any(bad):
                row = int(np.argmax(bad))
                raise InputError(f"image {self.ids[row]!r} has another {name} ({values[row]!r}) than image "
                                 f"{self.ids[ref[row]]!r} ({values[ref[row]]!r}) of the same exposure")

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def n_exposures(self) -> int:
        """Number of exposures (GNSS/INS records)."""
        return int(self.exposure.max()) + 1 if len(self.exposure) else 0

    @property
    def exposure_rows(self) -> np.ndarray:
        """(E,) int64: the reference row of each exposure, its first row. Its GNSS/INS values (position_l, R_b2l,
        sigma_*) stand for the exposure: one record serves all its images."""
        _, first = np.unique(self.exposure, return_index=True)
        return first.astype(np.int64)

    def index(self, image_id: str) -> int:
        hits = np.flatnonzero(self.ids == image_id)
        if len(hits) == 0:
            raise InputError(f"unknown image {image_id!r}")
        return int(hits[0])


@dataclass(frozen=True)
class Points:
    """Surveyed points (points.csv): GCPs and check points. ``xyz_l`` in the local frame; ``xyz_crs`` as in the
    file (``[points].crs``); ``sigma_m``: east, north, up survey σ."""

    ids: np.ndarray
    role: np.ndarray
    xyz_l: np.ndarray
    xyz_crs: np.ndarray
    sigma_m: np.ndarray

    def __post_init__(self):
        n = len(self.ids)
        object.__setattr__(self, "ids", _frozen_array(self.ids, dtype=object))
        object.__setattr__(self, "role", _frozen_array(self.role, dtype=object))
        for name in ("xyz_l", "xyz_crs", "sigma_m"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), shape_tail=(3,), name=f"points.{name}"))
        for name in ("role", "xyz_l", "xyz_crs", "sigma_m"):
            if len(getattr(self, name)) != n:
                raise InputError(f"points.{name} has {len(getattr(self, name))} rows, expected {n}")
        if len(set(self.ids.tolist())) != n:
            raise InputError("point ids must be unique")
        bad = [r for r in self.role.tolist() if r not in POINT_ROLES]
        if bad:
            raise InputError(f"point roles must be one of {POINT_ROLES}, got {bad[0]!r}")

    def __len__(self) -> int:
        return len(self.ids)

    def mask(self, role: str) -> np.ndarray:
        return self.role == role


@dataclass(frozen=True)
class Observations:
    """Image measurements (observations.csv). ``image_index`` into :class:`Images`; ``point_id`` as in the file
    (a surveyed point's id, or a tie point's); ``uv_px``: (col, row), (0, 0) at the centre of the top-left pixel,
    as the camera saw them (distorted); ``sigma_px`` per measurement."""

    image_index: np.ndarray
    point_id: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    #: The line of observations.csv each measurement was read from (None when not read from a file).
    line: np.ndarray | None = None

    def __post_init__(self):
        if self.line is not None:
            object.__setattr__(self, "line", _frozen_array(self.line, dtype=np.int64))
            if len(self.line) != len(self.image_index):
                raise InputError(f"observations.line has {len(self.line)} rows, expected {len(self.image_index)}")
        object.__setattr__(self, "image_index", _frozen_array(self.image_index, dtype=np.int64))
        object.__setattr__(self, "point_id", _frozen_array(self.point_id, dtype=object))
        object.__setattr__(self, "uv_px", _frozen_array(np.reshape(self.uv_px, (-1, 2)), shape_tail=(2,),
                                                         name="observations.uv_px"))
        object.__setattr__(self, "sigma_px", _frozen_array(self.sigma_px))
        n = len(self.image_index)
        for name in ("point_id", "uv_px", "sigma_px"):
            if len(getattr(self, name)) != n:
                raise InputError(f"observations.{name} has {len(getattr(self, name))} rows, expected {n}")

    def __len__(self) -> int:
        return len(self.image_index)

    def subset(self, keep, image_index=None) -> "Observations":
        """The measurements where ``keep`` (a bool mask or row indices), with their lines; ``image_index``: new
        image indices for them (when the images were renumbered), else their own."""
        return Observations(image_index=self.image_index[keep] if image_index is None else image_index,
                            point_id=self.point_id[keep], uv_px=self.uv_px[keep], sigma_px=self.sigma_px[keep],
                            line=None if self.line is None else self.line[keep])


@dataclass(frozen=True)
class Block:
    """A whole project in memory: its configuration, local frame, images, surveyed points and observations."""

    config: ProjectConfig
    frame: "LocalFrame"
    images: Images
    points: Points
    observations: Observations
    source: str | None = None  # the project folder it was read from, for messages

    def tie_point_ids(self) -> np.ndarray:
        """Ids observed in the images that are not surveyed points, sorted."""
        surveyed = set(self.points.ids.tolist())
        return np.array(sorted(set(self.observations.point_id.tolist()) - surveyed), dtype=object)

    def observation_role(self) -> np.ndarray:
        """Per observation: 'gcp', 'check' or 'tie'."""
        role_of = dict(zip(self.points.ids.tolist(), self.points.role.tolist()))
        return np.array([role_of.get(p, "tie") for p in self.observations.point_id.tolist()], dtype=object)

    def summary(self) -> dict:
        """Counts and frames, as ``iso validate`` prints them."""
        roles = self.observation_role()
        return {
            "name": self.config.name,
            "images": len(self.images),
            "strips": len(set(self.images.strip.tolist())),
            "cameras": [c.name for c in self.config.cameras],
            "gcps": int(self.points.mask("gcp").sum()),
            "check_points": int(self.points.mask("check").sum()),
            "tie_points": len(self.tie_point_ids()),
            "observations": len(self.observations),
            "observations_by_role": {r: int((roles == r).sum()) for r in ("gcp", "check", "tie")},
            "attitude": self.config.gnss_ins.attitude,
            "position_crs": self.config.gnss_ins.position_crs,
            "points_crs": self.config.points_crs,
            "output_crs": self.config.report_crs,
            "origin_lat_lon_h": [self.frame.lat0_deg, self.frame.lon0_deg, self.frame.h0_m],
            "attitude_bias": self.config.gnss_ins.attitude_bias,
        }

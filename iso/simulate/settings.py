"""The simulator's settings: a tree of frozen dataclasses, validated on construction.

Every leaf has a dotted key (``plan.strips``, ``gnss.sigma_m``) and a unit in its name; an impossible value is
an :class:`InputError` whose column is the dotted key. :mod:`iso.simulate.overrides` changes the tree by those
keys (``iso simulate --set``).

Errors are switched off by setting their sigma (or fraction) to 0; each uses its own random stream
(:mod:`iso.simulate.flight`), so switching one off leaves every other realisation unchanged.
"""

import dataclasses
import math
import re
from dataclasses import dataclass

from iso.errors import InputError

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]

ATTITUDE_CONVENTIONS = ("rph-ned", "opk", "pok")
DECLARED_BIAS_MODELS = ("auto", "none", "strip", "random-walk")
#: The named mounts (:data:`iso.simulate.plan.MOUNT_MATRICES`); other tilts are ``<forward|aft|left|right>-<deg>``.
MOUNTS = ("nadir", "nadir-top-aft", "nadir-x-forward", "forward-45", "aft-45", "left-45", "right-45")
MAX_BORESIGHT_DEG = 3.0
INS_ERROR_FORMS = ("body", "euler")
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


class _Section:
    """Validation helpers; ``_KEY`` is the section's dotted prefix."""

    _KEY = ""

    def _fail(self, name: str, message: str):
        key = f"{self._KEY}.{name}"
        raise InputError(f"{message}, got {getattr(self, name)!r}", column=key)

    def _check(self, name: str, ok) -> None:
        """``ok(value) -> str | None``: None if fine, else what the value must be."""
        value = getattr(self, name)
        values = value if isinstance(value, tuple) else (value,)
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            self._fail(name, "must be finite")
        problem = ok(value)
        if problem:
            self._fail(name, problem)


def _at_least(lo, strict=False):
    def ok(v):
        vs = v if isinstance(v, tuple) else (v,)
        bad = any(x <= lo for x in vs) if strict else any(x < lo for x in vs)
        return f"must be {'>' if strict else '>='} {lo}" if bad else None
    return ok


def _within(lo, hi, hi_open=True):
    def ok(v):
        vs = v if isinstance(v, tuple) else (v,)
        bad = any(x < lo or (x >= hi if hi_open else x > hi) for x in vs)
        return f"must be in [{lo}, {hi}{')' if hi_open else ']'}" if bad else None
    return ok


def _one_of(choices):
    return lambda v: None if v in choices else f"must be one of {', '.join(choices)}"


def _mount_name(v):
    from iso.simulate.plan import mount_problem

    return mount_problem(v)


def _crs(v):
    from iso.geometry.frames import parse_crs

    try:
        parse_crs(v)
    except InputError as err:
        return f"must be a CRS pyproj accepts ({err.message})"
    return None


@dataclass(frozen=True)
class SiteSettings(_Section):
    """Where the block lies: its centre (WGS84, deg), the mean ellipsoidal height of the ground, the CRSs."""

    _KEY = "site"
    lat_deg: float = 26.25
    lon_deg: float = 105.93
    ground_h_m: float = 1300.0
    points_crs: str = "EPSG:32648"
    output_crs: str = "EPSG:32648"

    def __post_init__(self):
        self._check("lat_deg", _within(-80.0, 80.0, hi_open=False))
        self._check("lon_deg", _within(-180.0, 180.0, hi_open=False))
        self._check("ground_h_m", _within(-500.0, 9000.0))
        self._check("points_crs", _crs)
        self._check("output_crs", _crs)


@dataclass(frozen=True)
class TerrainSettings(_Section):
    """A smooth random surface: ``relief_m`` peak to peak over the DEM, hills about ``wavelength_m`` across,
    a triangulated grid of ``spacing_m`` extending ``margin_m`` beyond every image footprint."""

    _KEY = "terrain"
    relief_m: float = 200.0
    wavelength_m: float = 1500.0
    spacing_m: float = 50.0
    margin_m: float = 300.0

    def __post_init__(self):
        self._check("relief_m", _at_least(0.0))
        self._check("wavelength_m", _at_least(0.0, strict=True))
        self._check("spacing_m", _at_least(0.0, strict=True))
        self._check("margin_m", _at_least(0.0))
        if self.spacing_m > self.wavelength_m / 2:
            self._fail("spacing_m", f"must be at most half of terrain.wavelength_m ({self.wavelength_m})")


@dataclass(frozen=True)
class PlanSettings(_Section):
    """The flight plan: parallel strips (alternating direction if ``alternate``), then the same strips at each of
    ``extra_heights_agl_m``, then ``cross_strips`` perpendicular ones. Exposures every ``exposure_interval_s`` or
    at ``forward_overlap_pct`` (exactly one of the two); strips ``side_overlap_pct`` apart. ``heading_deg`` is the
    track of strip 1 (clockwise from north at the block centre); ``speed_kmh`` the airspeed; turns at ``bank_deg``
    with a straight ``lead_in_m`` before each strip."""

    _KEY = "plan"
    strips: int = 4
    images_per_strip: int = 20
    height_agl_m: float = 1500.0
    speed_kmh: float = 170.0
    exposure_interval_s: float | None = 5.0
    forward_overlap_pct: float | None = None
    side_overlap_pct: float = 30.0
    heading_deg: float = 0.0
    alternate: bool = True
    cross_strips: int = 1
    cross_height_agl_m: float | None = None
    extra_heights_agl_m: tuple[float, ...] = ()
    bank_deg: float = 20.0
    lead_in_m: float = 1000.0
    climb_rate_m_s: float = 5.0
    start_time_s: float = 1000.0

    def __post_init__(self):
        self._check("strips", _at_least(1))
        self._check("images_per_strip", _at_least(2))
        self._check("height_agl_m", _at_least(0.0, strict=True))
        self._check("speed_kmh", _at_least(0.0, strict=True))
        if (self.exposure_interval_s is None) == (self.forward_overlap_pct is None):
            self._fail("exposure_interval_s", "exactly one of plan.exposure_interval_s and plan.forward_overlap_pct "
                       "must be set (the other none)")
        if self.exposure_interval_s is not None:
            self._check("exposure_interval_s", _at_least(0.0, strict=True))
        if self.forward_overlap_pct is not None:
            self._check("forward_overlap_pct", _within(0.0, 100.0))
        self._check("side_overlap_pct", _within(0.0, 100.0))
        self._check("heading_deg", _within(-360.0, 360.0, hi_open=False))
        self._check("cross_strips", _at_least(0))
        if self.cross_height_agl_m is not None:
            self._check("cross_height_agl_m", _at_least(0.0, strict=True))
        self._check("extra_heights_agl_m", _at_least(0.0, strict=True))
        self._check("bank_deg", _within(1.0, 60.0, hi_open=False))
        self._check("lead_in_m", _at_least(0.0))
        self._check("climb_rate_m_s", _at_least(0.0, strict=True))
        self._check("start_time_s", _at_least(0.0))


@dataclass(frozen=True)
class DynamicsSettings(_Section):
    """How the aircraft really flies the plan: a mean cruise ``pitch_deg``, a steady wind (``wind_m_s`` from
    ``wind_from_deg``, true) that makes it crab, and Gauss-Markov wander of attitude (roll, pitch, yaw) and
    position (east, north, up) with correlation time ``correlation_s``."""

    _KEY = "dynamics"
    pitch_deg: float = 0.0
    wind_m_s: float = 0.0
    wind_from_deg: float = 0.0
    attitude_sigma_deg: Vec3 = (0.5, 0.5, 0.5)
    position_sigma_m: Vec3 = (2.0, 2.0, 2.0)
    correlation_s: float = 10.0

    def __post_init__(self):
        self._check("pitch_deg", _within(-15.0, 15.0, hi_open=False))
        self._check("wind_m_s", _at_least(0.0))
        self._check("wind_from_deg", _within(-360.0, 360.0, hi_open=False))
        self._check("attitude_sigma_deg", _within(0.0, 10.0, hi_open=False))
        self._check("position_sigma_m", _at_least(0.0))
        self._check("correlation_s", _at_least(0.0, strict=True))


@dataclass(frozen=True)
class CameraSettings(_Section):
    """The camera: frame in pixels, focal length and pixel pitch in mm, principal point offset from the image
    centre in pixels, Brown/OpenCV distortion (:class:`iso.geometry.camera.Camera`)."""

    _KEY = "camera"
    width_px: int = 7216
    height_px: int = 5412
    focal_mm: float = 83.112
    pixel_mm: float = 0.0068
    cx_offset_px: float = 0.0
    cy_offset_px: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    def __post_init__(self):
        self._check("width_px", _at_least(1))
        self._check("height_px", _at_least(1))
        self._check("focal_mm", _at_least(0.0, strict=True))
        self._check("pixel_mm", _at_least(0.0, strict=True))
        self._check("cx_offset_px", _within(-self.width_px / 4, self.width_px / 4, hi_open=False))
        self._check("cy_offset_px", _within(-self.height_px / 4, self.height_px / 4, hi_open=False))
        for name in ("k1", "k2", "k3"):
            self._check(name, _within(-1.0, 1.0, hi_open=False))
        for name in ("p1", "p2"):
            self._check(name, _within(-0.01, 0.01, hi_open=False))


@dataclass(frozen=True)
class MountSettings(_Section):
    """The true boresight (paper convention, each angle within +-3 deg), the true lever arm (camera centre minus
    GNSS/INS reference point, body FRD axes), the nominal mount (a name of :data:`MOUNTS` or
    ``<forward|aft|left|right>-<tilt deg>``); and what project.toml declares: the lever arm as measured (true +
    ``lever_arm_error_m``) with ``lever_arm_sigma_m``, the a priori boresight with its σ. With a rig
    (:class:`RigSettings`) the declared part holds for every camera, and the true values are the defaults of the
    rig's per-camera ones."""

    _KEY = "mount"
    nominal: str = "nadir"
    boresight_deg: Vec3 = (0.0, 0.0, 0.0)
    lever_arm_m: Vec3 = (0.0, 0.0, 0.0)
    lever_arm_error_m: Vec3 = (0.0, 0.0, 0.0)
    lever_arm_sigma_m: float = 0.01
    boresight_prior_deg: Vec3 = (0.0, 0.0, 0.0)
    boresight_sigma_deg: float = 3.0

    def __post_init__(self):
        self._check("nominal", _mount_name)
        self._check("boresight_deg", _within(-MAX_BORESIGHT_DEG, MAX_BORESIGHT_DEG, hi_open=False))
        self._check("lever_arm_m", _within(-50.0, 50.0, hi_open=False))
        self._check("lever_arm_error_m", _within(-1.0, 1.0, hi_open=False))
        self._check("lever_arm_sigma_m", _at_least(0.0))
        self._check("boresight_prior_deg", _within(-MAX_BORESIGHT_DEG, MAX_BORESIGHT_DEG, hi_open=False))
        self._check("boresight_sigma_deg", _at_least(0.0))


@dataclass(frozen=True)
class RigSettings(_Section):
    """A multi-camera rig on one IMU: ``cameras`` the nominal mount of each camera (names as ``mount.nominal``;
    empty: the single camera of ``mount.*``, as without a rig). Per camera, each list empty or one entry per
    camera: ``names`` (default the mount names; letters, digits, ``_`` and ``-``), true ``boresights_deg`` (paper
    convention, each angle within +-3 deg; default ``mount.boresight_deg``), true ``lever_arms_m`` (camera centre
    minus GNSS/INS reference point, body axes; default ``mount.lever_arm_m``) and ``focal_mm`` (default
    ``camera.focal_mm``); the other intrinsics are ``camera.*``'s. The first camera is the reference: it flies
    the plan (its footprint spaces the strips; its centre follows the planned line)."""

    _KEY = "rig"
    cameras: tuple[str, ...] = ()
    names: tuple[str, ...] = ()
    boresights_deg: tuple[Vec3, ...] = ()
    lever_arms_m: tuple[Vec3, ...] = ()
    focal_mm: tuple[float, ...] = ()

    def __post_init__(self):
        for c in self.cameras:
            problem = _mount_name(c)
            if problem:
                self._fail("cameras", f"each camera's mount {problem}")
        n = len(self.cameras)
        for name in ("names", "boresights_deg", "lever_arms_m", "focal_mm"):
            value = getattr(self, name)
            if value and len(value) != n:
                self._fail(name, f"must be empty or hold one entry per camera of rig.cameras ({n})")
        if any(not isinstance(x, str) or not _NAME.match(x) for x in self.names):
            self._fail("names", "must be names of letters, digits, _ and -")
        names = self.camera_names
        if len(set(names)) != len(names):
            self._fail("names" if self.names else "cameras", "must be unique camera names (give rig.names when two "
                       "cameras have the same mount)")
        for name, lo, hi in (("boresights_deg", -MAX_BORESIGHT_DEG, MAX_BORESIGHT_DEG), ("lever_arms_m", -50.0, 50.0)):
            for v in getattr(self, name):
                if len(v) != 3 or not all(math.isfinite(x) and lo <= x <= hi for x in v):
                    self._fail(name, f"must be one list of 3 numbers in [{lo:g}, {hi:g}] per camera")
        if any(not (math.isfinite(f) and f > 0) for f in self.focal_mm):
            self._fail("focal_mm", "must be > 0")

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self.names) if self.names else tuple(self.cameras)


@dataclass(frozen=True)
class GnssSettings(_Section):
    """GNSS position errors (east, north, up, m): white noise, a constant ``offset_m`` for the whole flight (a
    datum or antenna-height error, as a flight without RTK has: 10-16 m in height), a constant offset per strip,
    a linear drift per strip (rate drawn per strip, time from the strip's middle). Positions are written in
    ``crs``."""

    _KEY = "gnss"
    crs: str = "EPSG:4979"
    sigma_m: Vec3 = (0.05, 0.05, 0.10)
    strip_offset_sigma_m: Vec3 = (0.0, 0.0, 0.0)
    drift_sigma_m_per_s: Vec3 = (0.0, 0.0, 0.0)
    offset_m: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self):
        self._check("crs", _crs)
        for name in ("sigma_m", "strip_offset_sigma_m", "drift_sigma_m_per_s"):
            self._check(name, _at_least(0.0))
        self._check("offset_m", _within(-1000.0, 1000.0, hi_open=False))


@dataclass(frozen=True)
class InsSettings(_Section):
    """INS attitude errors (x roll, y pitch, z heading): white noise, and a bias ``g`` = a random walk in time
    (start drawn with ``bias_sigma_deg``, strength ``bias_walk_deg_per_sqrt_s``, running through the turns) + a
    constant offset per strip. ``error_form`` says how they are applied: "body", a rotation vector in body axes
    (``R~_b^l = R_b^l Exp(g + n)``, the form the adjustment's INS factor assumes); "euler", added to the roll,
    pitch and heading angles themselves, as an INS reports them. ``attitude`` is the convention of images.csv;
    ``bias_model`` the model project.toml declares ("auto": from what is on)."""

    _KEY = "ins"
    attitude: str = "rph-ned"
    sigma_deg: Vec3 = (0.005, 0.005, 0.008)
    bias_sigma_deg: Vec3 = (0.0, 0.0, 0.0)
    bias_walk_deg_per_sqrt_s: Vec3 = (0.0, 0.0, 0.0)
    strip_offset_sigma_deg: Vec3 = (0.0, 0.0, 0.0)
    bias_model: str = "auto"
    error_form: str = "body"

    def __post_init__(self):
        self._check("attitude", _one_of(ATTITUDE_CONVENTIONS))
        self._check("error_form", _one_of(INS_ERROR_FORMS))
        self._check("sigma_deg", _within(0.0, 5.0, hi_open=False))
        self._check("bias_sigma_deg", _within(0.0, 5.0, hi_open=False))
        self._check("bias_walk_deg_per_sqrt_s", _within(0.0, 1.0, hi_open=False))
        self._check("strip_offset_sigma_deg", _within(0.0, 5.0, hi_open=False))
        self._check("bias_model", _one_of(DECLARED_BIAS_MODELS))


@dataclass(frozen=True)
class PointSettings(_Section):
    """Surveyed points and tie points. GCPs and check points are laid out as a surveyor would (corners,
    centre, edges, then spread); their survey σ (east, north, up) is declared in points.csv and, if
    ``survey_noise``, applied. ``tie_per_image`` is the mean number of tie-point observations per image; a tie
    point is kept if seen in ``tie_min_views`` images. Points are measured ``edge_margin_px`` inside the edge."""

    _KEY = "points"
    gcps: int = 10
    check_points: int = 10
    sigma_m: Vec3 = (0.02, 0.02, 0.03)
    survey_noise: bool = True
    tie_per_image: int = 100
    tie_min_views: int = 2
    edge_margin_px: float = 20.0

    def __post_init__(self):
        self._check("gcps", _at_least(0))
        self._check("check_points", _at_least(0))
        self._check("sigma_m", _at_least(0.0))
        self._check("tie_per_image", _at_least(0))
        self._check("tie_min_views", _at_least(2))
        self._check("edge_margin_px", _at_least(0.0))


@dataclass(frozen=True)
class ObservationSettings(_Section):
    """Image measurements: Gaussian noise ``sigma_px`` on col and row; a ``blunder_fraction`` of them moved
    by ``blunder_min_px`` to ``blunder_max_px`` in a random direction (kept inside the image)."""

    _KEY = "observations"
    sigma_px: float = 0.5
    blunder_fraction: float = 0.0
    blunder_min_px: float = 5.0
    blunder_max_px: float = 50.0

    def __post_init__(self):
        self._check("sigma_px", _within(0.0, 100.0))
        self._check("blunder_fraction", _within(0.0, 1.0))
        self._check("blunder_min_px", _at_least(0.0))
        self._check("blunder_max_px", _at_least(self.blunder_min_px))


@dataclass(frozen=True)
class ProductionSettings(_Section):
    """The matching production flight (``iso simulate --production``): same system, calibration, heights and
    error models; its own strips, centred ``offset_m`` (east, north) from the calibration block; no GCPs, only
    ``check_points``."""

    _KEY = "production"
    strips: int = 4
    images_per_strip: int = 24
    cross_strips: int = 0
    offset_m: Vec2 = (6000.0, 0.0)
    check_points: int = 10

    def __post_init__(self):
        self._check("strips", _at_least(1))
        self._check("images_per_strip", _at_least(2))
        self._check("cross_strips", _at_least(0))
        self._check("offset_m", _within(-1e5, 1e5, hi_open=False))
        self._check("check_points", _at_least(0))


@dataclass(frozen=True)
class Settings:
    """Everything the simulator needs, but the seed. Made by a preset (:mod:`iso.simulate.presets`)."""

    preset: str = "custom"
    site: SiteSettings = SiteSettings()
    terrain: TerrainSettings = TerrainSettings()
    plan: PlanSettings = PlanSettings()
    dynamics: DynamicsSettings = DynamicsSettings()
    camera: CameraSettings = CameraSettings()
    mount: MountSettings = MountSettings()
    rig: RigSettings = RigSettings()
    gnss: GnssSettings = GnssSettings()
    ins: InsSettings = InsSettings()
    points: PointSettings = PointSettings()
    observations: ObservationSettings = ObservationSettings()
    production: ProductionSettings = ProductionSettings()

    def __post_init__(self):
        airspeed = self.plan.speed_kmh / 3.6
        if self.dynamics.wind_m_s >= 0.8 * airspeed:
            raise InputError(f"must be below 80% of the airspeed ({0.8 * airspeed:.1f} "
                             f"m/s), got {self.dynamics.wind_m_s!r}", column="dynamics.wind_m_s")

    def to_dict(self, *, compact: bool = False) -> dict:
        """Nested plain dict (sections -> key -> value); optional values that are unset are left out. With
        ``compact``, so are the settings of :data:`LATER_DEFAULTS` while at those defaults (truth.toml)."""
        out: dict = {"preset": self.preset}
        for f in dataclasses.fields(self):
            if f.name == "preset":
                continue
            section = getattr(self, f.name)
            if compact and LATER_DEFAULTS.get(f.name, _NONE) == section:
                continue
            values = {k.name: getattr(section, k.name) for k in dataclasses.fields(section)}
            out[f.name] = {k: _plain(v) for k, v in values.items() if v is not None and not (
                compact and LATER_DEFAULTS.get(f"{f.name}.{k}", _NONE) == v)}
        return out


_NONE = object()
#: Settings added after simulated flights were first published (data/), with their defaults: a flight that
#: does not use them leaves them out of truth.toml, so that its truth stays as it was.
LATER_DEFAULTS = {"rig": RigSettings(), "gnss.offset_m": (0.0, 0.0, 0.0), "ins.error_form": "body"}


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, tuple) else v

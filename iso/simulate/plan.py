"""Flight plans: strips of exposures in the local frame l (ENU at the block centre, on the mean ground).

A plan is what the pilot (or autopilot) was asked to fly: straight strips at a height above the mean ground,
in the order flown, with exposure times. Strip ``k`` of a parallel block lies ``spacing`` to the right of
strip ``k - 1`` (right of the first strip's track); cross strips run at 90 deg to it, spread along it.

* Spacing across: ``(1 - side overlap) * footprint_across``; base along: ``ground speed * exposure interval``
  or ``(1 - forward overlap) * footprint_along``, footprints at the planned height above the mean ground.
* Airspeed and a steady wind give the ground speed on each track (so a time-triggered camera spaces its
  exposures differently up- and downwind) and the crab angle (heading minus track).
* Turns take ``(2 lead_in + R |turn angle| + distance) / airspeed`` with ``R = v^2 / (g tan(bank))``, or the
  climb time if longer: a simple model of a racetrack turn, good for the time gaps a drift process sees.
* Heights follow the ellipsoid, not the tangent plane: ``z_l = height - (x^2 + y^2) / (2 R_earth)``.

Tracks and headings are azimuths in l, clockwise from l's north (y), in radians inside, degrees at the boundary.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from iso.errors import InputError
from iso.simulate.settings import CameraSettings, PlanSettings

GRAVITY_M_S2 = 9.80665
#: Mean Earth radius for the curvature drop of the tangent plane (m); the drop at 5 km is 2 m, and this
#: radius differs from the local one by < 0.5%, i.e. < 1 cm there.
EARTH_RADIUS_M = 6371000.0
_NADIR = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: Oblique mounts: the nadir camera turned about a body axis, by the sign that tilts its optical axis (body +z,
#: down, for the nadir camera) towards the nose, the tail, the left or the right wing.
OBLIQUE_AXES = {"forward": (1, +1.0), "aft": (1, -1.0), "left": (0, +1.0), "right": (0, -1.0)}
#: Largest oblique tilt from nadir (deg): beyond it the upper image border nears the horizon.
MAX_OBLIQUE_TILT_DEG = 60.0
_OBLIQUE = re.compile(r"^(forward|aft|left|right)-(\d+(?:\.\d+)?)$")


def _body_axis_rotation(axis: int, angle_deg: float) -> np.ndarray:
    """Active right-handed rotation about body axis ``axis`` (0 forward x, 1 right y), exact at 45 deg."""
    t = math.radians(angle_deg)
    c, s = (math.sqrt(0.5), math.copysign(math.sqrt(0.5), t)) if abs(angle_deg) == 45.0 else (math.cos(t), math.sin(t))
    if axis == 0:
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def oblique_mount(direction: str, tilt_deg: float) -> np.ndarray:
    """``R_c^b`` of a camera tilted ``tilt_deg`` from nadir towards ``direction`` (forward, aft, left, right).

    The nadir mount (image top towards the nose) turned about the body's right axis (forward/aft: ``Ry(+-tilt)``)
    or forward axis (left/right: ``Rx(+-tilt)``), ``R_c^b = R_axis M_nadir``; the image axes turn with it. The
    optical axis (camera -z) in body axes is then (sin t, 0, cos t) forward, (-sin t, 0, cos t) aft,
    (0, -sin t, cos t) left and (0, sin t, cos t) right.
    """
    if direction not in OBLIQUE_AXES:
        raise InputError(f"oblique direction must be one of {', '.join(OBLIQUE_AXES)}, got {direction!r}")
    if not 0.0 <= tilt_deg <= MAX_OBLIQUE_TILT_DEG:
        raise InputError(f"oblique tilt must be in [0, {MAX_OBLIQUE_TILT_DEG:g}] deg, got {tilt_deg!r}")
    axis, sign = OBLIQUE_AXES[direction]
    return _body_axis_rotation(axis, sign * tilt_deg) @ _NADIR


#: The nominal mounts ``R_c^b`` by name (settings ``mount.nominal``, ``rig.cameras``): nadir with the image top
#: towards the nose (CONVENTIONS.md §2d), towards the tail, or with the image x axis forward (NovAtel's
#: "conventional" frame); and the 45 deg obliques of a five-camera rig (:func:`oblique_mount`). Any other tilt
#: is named ``<direction>-<degrees>`` (``forward-30``; :func:`mount_matrix`).
MOUNT_MATRICES = {
    "nadir": _NADIR.copy(),
    "nadir-top-aft": np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
    "nadir-x-forward": np.diag([1.0, -1.0, -1.0]),
    "forward-45": oblique_mount("forward", 45.0),
    "aft-45": oblique_mount("aft", 45.0),
    "left-45": oblique_mount("left", 45.0),
    "right-45": oblique_mount("right", 45.0),
}


def mount_problem(name) -> str | None:
    """None if ``name`` is a mount :func:`mount_matrix` knows, else what a mount name must be."""
    if name in MOUNT_MATRICES:
        return None
    found = _OBLIQUE.match(name) if isinstance(name, str) else None
    if found and 0.0 <= float(found.group(2)) <= MAX_OBLIQUE_TILT_DEG:
        return None
    return (f"must be one of {', '.join(MOUNT_MATRICES)}, or <forward|aft|left|right>-<tilt from nadir, deg, at "
            f"most {MAX_OBLIQUE_TILT_DEG:g}>")


def mount_matrix(name: str) -> np.ndarray:
    """``R_c^b`` of the mount ``name``: a name of :data:`MOUNT_MATRICES` or ``<direction>-<tilt_deg>``."""
    if name in MOUNT_MATRICES:
        return MOUNT_MATRICES[name].copy()
    problem = mount_problem(name)
    if problem:
        raise InputError(f"mount {problem}, got {name!r}")
    direction, tilt = _OBLIQUE.match(name).groups()
    return oblique_mount(direction, float(tilt))


@dataclass(frozen=True)
class Strip:
    """One flight line: name, kind ('parallel' or 'cross'), height above the mean ground, track azimuth in l,
    ground speed, airspeed, crab angle (heading - track), and the horizontal positions of its first and last
    exposure in l."""

    name: str
    kind: str
    height_agl_m: float
    track_deg: float
    ground_speed_m_s: float
    airspeed_m_s: float
    crab_deg: float
    first_xy: tuple[float, float]
    last_xy: tuple[float, float]


@dataclass(frozen=True)
class FlightPlan:
    """The exposures of a plan, in the order flown: time, strip index, planned camera centre in l (N, 3), and
    the planned heading of the body in l (track + crab, degrees)."""

    strips: tuple[Strip, ...]
    time_s: np.ndarray
    strip_index: np.ndarray
    position_l: np.ndarray
    heading_l_deg: np.ndarray

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def strip_names(self) -> np.ndarray:
        return np.array([s.name for s in self.strips], dtype=object)[self.strip_index]


def footprint_per_height(camera: CameraSettings, nominal: str) -> tuple[float, float]:
    """Ground footprint of a level nadir image per metre of height: (along track, across track).

    For a tilted mount, the footprint the camera would have looking straight down with its image axes as they are
    turned about the tilt axis (the plan of a rig comes from its first, usually nadir, camera; obliques see what
    they see)."""
    width_mm, height_mm = camera.width_px * camera.pixel_mm, camera.height_px * camera.pixel_mm
    image_x_along = abs(mount_matrix(nominal)[0, 0]) > 0.5  # the image x axis points (back or) forward
    along_mm, across_mm = (width_mm, height_mm) if image_x_along else (height_mm, width_mm)
    return along_mm / camera.focal_mm, across_mm / camera.focal_mm


def curvature_drop_m(xy) -> np.ndarray:
    """How far the ellipsoid lies below the tangent plane at horizontal l-coordinates ``xy`` (..., 2), m."""
    xy = np.asarray(xy, dtype=float)
    return (xy[..., 0] ** 2 + xy[..., 1] ** 2) / (2.0 * EARTH_RADIUS_M)


def wind_vector_en(wind_m_s: float, wind_from_deg: float) -> np.ndarray:
    """The velocity of the air (east, north), m/s, for a wind blowing from ``wind_from_deg``."""
    a = math.radians(wind_from_deg)
    return -wind_m_s * np.array([math.sin(a), math.cos(a)])


def ground_speed_and_crab(airspeed_m_s: float, track_rad: float, wind_en: np.ndarray) -> tuple[float, float]:
    """Ground speed (m/s) along ``track_rad`` and crab angle (heading - track, radians) for the airspeed.

    The aircraft's velocity over ground ``v_g d`` is its air velocity (speed ``airspeed`` along its heading)
    plus the wind: ``v_g = d.w + sqrt(V^2 - |w|^2 + (d.w)^2)``.
    """
    d = np.array([math.sin(track_rad), math.cos(track_rad)])
    dw = float(d @ wind_en)
    v_g = dw + math.sqrt(airspeed_m_s**2 - float(wind_en @ wind_en) + dw**2)
    air = v_g * d - wind_en
    heading = math.atan2(air[0], air[1])
    return v_g, math.remainder(heading - track_rad, 2.0 * math.pi)


def _direction(track_rad: float) -> np.ndarray:
    return np.array([math.sin(track_rad), math.cos(track_rad)])


def _along_positions(n: int, base_m: float) -> np.ndarray:
    return (np.arange(n) - (n - 1) / 2.0) * base_m


def _base_m(plan: PlanSettings, along_per_m: float, height_m: float, v_g: float) -> float:
    if plan.exposure_interval_s is not None:
        return v_g * plan.exposure_interval_s
    return (1.0 - plan.forward_overlap_pct / 100.0) * along_per_m * height_m


def _line(name, kind, height, track_rad, centre_xy, n_images, plan, along_per_m, airspeed, wind_en):
    """One strip centred on ``centre_xy``: (Strip, along-track offsets of its exposures)."""
    v_g, crab = ground_speed_and_crab(airspeed, track_rad, wind_en)
    s = _along_positions(n_images, _base_m(plan, along_per_m, height, v_g))
    d = _direction(track_rad)
    first, last = centre_xy + s[0] * d, centre_xy + s[-1] * d
    strip = Strip(name, kind, float(height), math.degrees(track_rad), v_g, airspeed, math.degrees(crab),
                  tuple(map(float, first)), tuple(map(float, last)))
    return strip, s


def make_plan(plan: PlanSettings, camera: CameraSettings, nominal: str, wind_en=(0.0, 0.0)) -> FlightPlan:
    """The exposures of ``plan`` for ``camera`` on mount ``nominal`` in a wind ``wind_en`` (air velocity, m/s)."""
    wind_en = np.asarray(wind_en, dtype=float)
    along_per_m, across_per_m = footprint_per_height(camera, nominal)
    airspeed = plan.speed_kmh / 3.6
    track0 = math.radians(plan.heading_deg)
    d0, right0 = _direction(track0), _direction(track0 + math.pi / 2.0)
    lines = []  # (strip, along offsets, centre_xy)

    def add(kind, height, track, centre, n):
        strip, s = _line(str(len(lines) + 1), kind, height, track, centre, n, plan, along_per_m, airspeed, wind_en)
        lines.append((strip, s, centre))

    flown = 0
    for repeat, height in enumerate((plan.height_agl_m,) + tuple(plan.extra_heights_agl_m)):
        spacing = (1.0 - plan.side_overlap_pct / 100.0) * across_per_m * height
        order = range(plan.strips) if repeat % 2 == 0 else range(plan.strips - 1, -1, -1)
        for k in order:
            track = track0 + (math.pi if plan.alternate and flown % 2 else 0.0)
            add("parallel", height, track, (k - (plan.strips - 1) / 2.0) * spacing * right0, plan.images_per_strip)
            flown += 1
    if plan.cross_strips:
        main = plan.height_agl_m
        spacing = (1.0 - plan.side_overlap_pct / 100.0) * across_per_m * main
        block_length = np.ptp(lines[0][1])
        cross_length = (plan.strips - 1) * spacing + across_per_m * main
        height = plan.cross_height_agl_m or main
        for k in range(plan.cross_strips):
            track = track0 + math.pi / 2.0 + (math.pi if plan.alternate and k % 2 else 0.0)
            v_g, _ = ground_speed_and_crab(airspeed, track, wind_en)
            n = int(math.ceil(cross_length / _base_m(plan, along_per_m, height, v_g))) + 1
            centre = ((k + 1) / (plan.cross_strips + 1) - 0.5) * block_length * d0
            add("cross", height, track, centre, max(n, 2))
    return _timed(plan, lines, airspeed)


def turn_time_s(plan: PlanSettings, previous: Strip, following: Strip) -> float:
    """Time from the last exposure of ``previous`` to the first of ``following`` (see the module docstring)."""
    airspeed = previous.airspeed_m_s
    radius = airspeed**2 / (GRAVITY_M_S2 * math.tan(math.radians(plan.bank_deg)))
    turn = abs(math.remainder(math.radians(following.track_deg - previous.track_deg), 2.0 * math.pi))
    distance = math.dist(previous.last_xy, following.first_xy)
    fly = (2.0 * plan.lead_in_m + radius * turn + distance) / airspeed
    climb = abs(following.height_agl_m - previous.height_agl_m) / plan.climb_rate_m_s
    return max(fly, climb)


def _timed(plan: PlanSettings, lines, airspeed) -> FlightPlan:
    times, index, xyz, heading = [], [], [], []
    t = plan.start_time_s
    for i, (strip, s, centre) in enumerate(lines):
        if i:
            t += turn_time_s(plan, lines[i - 1][0], strip)
        track = math.radians(strip.track_deg)
        xy = np.asarray(centre) + s[:, None] * _direction(track)
        dt = (s - s[0]) / strip.ground_speed_m_s
        times.append(t + dt)
        t = float(times[-1][-1])
        index.append(np.full(len(s), i))
        xyz.append(np.column_stack([xy, strip.height_agl_m - curvature_drop_m(xy)]))
        heading.append(np.full(len(s), strip.track_deg + strip.crab_deg))
    return FlightPlan(tuple(line[0] for line in lines), np.concatenate(times), np.concatenate(index),
                      np.concatenate(xyz), np.concatenate(heading))

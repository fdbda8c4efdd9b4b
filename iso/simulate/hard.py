"""Calibration flights unlike the presets, drawn per seed: what a user's first flight may be (the convergence
tests, scripts/monte_carlo.py).

Each flight starts from a preset and draws, from its own seed: the true boresight uniformly in ±2.5 deg per axis
(the a priori boresight stays 0 with σ 3 deg), the heading of the strips, the site (four UTM zones on both
hemispheres), a lever arm up to 0.5 m off its a priori value (declared with σ 0.3 m, so the prior is honest), and
either per-strip attitude drift (a constant INS offset per strip, declared as the 'strip' bias model) or the
preset's random walk (from an isotropic start, as the format declares one spread). INS errors are drawn as an INS
reports them, on the roll, pitch and heading angles (``ins.error_form = "euler"``), not in the body-axes form the
adjustment's INS factor assumes.
"""

from __future__ import annotations

import numpy as np

from iso.simulate.overrides import apply_overrides
from iso.simulate.presets import preset

#: (lat, lon, UTM EPSG of the points) of the sites: Guizhou, the Alps, Sydney (southern zone), southern Norway.
SITES = ((26.25, 105.93, "EPSG:32648"), (46.8, 8.2, "EPSG:32632"), (-33.8, 151.1, "EPSG:32756"),
         (60.4, 10.6, "EPSG:32632"))
#: Largest true boresight angle drawn (deg) and the lever-arm error (m) with the σ declared for it.
BORESIGHT_MAX_DEG = 2.5
LEVER_ARM_ERROR_MAX_M = 0.5
LEVER_ARM_SIGMA_M = 0.3
#: The INS grades: white noise per axis (deg) and how the bias is drawn.
GRADES = ("navigation", "mems")


def _vec(v) -> str:
    return "[" + ",".join(f"{x:.6f}" for x in v) + "]"


def hard_settings(seed: int, grade: str = "navigation", drift: str = "strip", base: str | None = None):
    """The settings of flight ``seed``: ``grade`` 'navigation' (the anshun system) or 'mems' (the uav-rtk drone
    with 0.5-1 deg of white attitude noise per axis); ``drift`` 'strip' (a constant INS offset per strip, 0.01 deg
    navigation / 0.2 deg MEMS, declared as the strip model) or 'walk' (the preset's random walk, declared)."""
    rng = np.random.default_rng(10_000 + seed)
    lat, lon, crs = SITES[int(rng.integers(len(SITES)))]
    boresight = rng.uniform(-BORESIGHT_MAX_DEG, BORESIGHT_MAX_DEG, 3)
    lever_error = rng.uniform(-LEVER_ARM_ERROR_MAX_M, LEVER_ARM_ERROR_MAX_M, 3)
    heading = float(rng.uniform(0.0, 180.0))
    name = base or ("anshun" if grade == "navigation" else "uav-rtk")
    overrides = [f"mount.boresight_deg={_vec(boresight)}", f"mount.lever_arm_error_m={_vec(lever_error)}",
                 f"mount.lever_arm_sigma_m={LEVER_ARM_SIGMA_M}", f"plan.heading_deg={heading:.3f}",
                 f"site.lat_deg={lat}", f"site.lon_deg={lon}", f"site.points_crs={crs}", f"site.output_crs={crs}",
                 "ins.error_form=euler"]
    if grade == "mems":
        overrides.append(f"ins.sigma_deg={_vec(rng.uniform(0.5, 1.0, 3))}")
    if drift == "strip":
        offset = 0.01 if grade == "navigation" else 0.2
        overrides += ["ins.bias_sigma_deg=0", "ins.bias_walk_deg_per_sqrt_s=0",
                      f"ins.strip_offset_sigma_deg={_vec([offset] * 3)}"]
    else:  # the format declares one start spread for the three axes: draw it isotropic, as declared
        start = 0.002 if grade == "navigation" else 0.05
        overrides.append(f"ins.bias_sigma_deg={_vec([start] * 3)}")
    return apply_overrides(preset(name), overrides)


def hard_flight(seed: int, grade: str = "navigation", drift: str = "strip", extra=()):
    """:func:`hard_settings` simulated (with further ``extra`` overrides) -> (settings, SimulatedFlight)."""
    settings = hard_settings(seed, grade, drift)
    if extra:
        settings = apply_overrides(settings, list(extra))
    from iso.simulate.flight import simulate

    return settings, simulate(settings, seed)

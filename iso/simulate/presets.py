"""Named simulator presets: realistic systems and calibration flights. Each docstring states its assumptions.

Numbers not given by a source are typical values, chosen to be plausible, and said to be so. Every preset
can be changed key by key (:func:`iso.simulate.overrides.apply_overrides`).
"""

from iso.errors import InputError
from iso.simulate.settings import (
    CameraSettings, DynamicsSettings, GnssSettings, InsSettings, MountSettings, ObservationSettings, PlanSettings,
    PointSettings, ProductionSettings, RigSettings, Settings, SiteSettings, TerrainSettings,
)

#: The boresight Zhao & Qi estimated for their Anshun flight (ax, ay, az), paper convention, degrees.
PAPER_BORESIGHT_DEG = (-0.2464, -0.5959, 0.4927)


def anshun() -> Settings:
    """The paper's flight (Zhao & Qi, Anshun, Guizhou, August 2005), small enough to bundle.

    From the paper: 1.5 km above ground, 170 km/h, one exposure every 5 s, f = 83.112 mm; the boresight it
    estimated, (-0.2464, -0.5959, +0.4927) deg, is the true one here. Assumed: a medium-format back of
    7216 x 5412 px at 6.8 um (49.1 x 36.8 mm, as a Leaf Aptus 75), image top towards the nose, so about 64%
    forward overlap; 30% side overlap; hilly karst terrain near 26.25 N 105.93 E, mean ellipsoidal height
    1300 m, 250 m relief; points in UTM 48N (EPSG:32648). Calibration flight: 4 strips of 20 images in
    alternating directions, north-south, and one east-west cross strip (92 images), over the block control a
    survey would lay out: 45 GCPs spread evenly (corners, centre, edges, then always the largest gap; about one
    every 380 m over the 3.8 x 1.7 km block), and 10 check points in the largest gaps between them; about 100 tie
    points per image. The ISO calibration ties every image together through the tie points and the GNSS, while
    the two-step direct method can use only the images that see 4 GCPs or more, each resected alone: about 12 of
    the 92 here, as the paper's direct method had its 10 images. Production flight: 4 strips of 24 images 6 km
    east, no GCPs, 20 check points.

    The INS is a 2005 navigation-grade POS (as an Applanix POS AV 510, post-processed: 0.005 deg roll and pitch,
    0.008 deg heading RMS), its errors split so that their total matches that specification: white noise
    0.003/0.003/0.005 deg (roll/pitch/heading), a start bias of 0.002 deg per axis and a slow drift, a random
    walk of 0.0001 deg/sqrt(s) (about 0.003 deg over the 15 minutes of a flight), running through the turns. No
    separate per-strip offsets: project.toml can declare only the random walk, and offsets redrawn after
    every turn jump by sqrt(2) sigma_strip, which the declared walk covers over a two-minute turn only if
    sigma_strip <= q sqrt(120 s / 2) ~ 0.001 deg; so the drift is all in the walk that the project declares.
    Differential GNSS: 0.10/0.10/0.20 m white noise only -- FORMAT.md has no declaration for per-strip GNSS
    offsets or drifts, and the ISO calibration (which uses the GNSS positions, unlike the direct method's
    resections) is pulled by undeclared ones; set ``gnss.strip_offset_sigma_m`` / ``gnss.drift_sigma_m_per_s``
    to study them, with the adjustment's per-strip GNSS shifts (``AdjustOptions.gnss_shift``). Lever arm
    (0.2, 0.0, 0.5) m; slight lens
    distortion; 0.5 px image noise. The aircraft pitches 2 deg nose-up in cruise, crabs in a 6 m/s wind and
    wanders 0.8/0.5/0.5 deg.
    """
    return Settings(
        preset="anshun",
        site=SiteSettings(lat_deg=26.25, lon_deg=105.93, ground_h_m=1300.0, points_crs="EPSG:32648",
                          output_crs="EPSG:32648"),
        terrain=TerrainSettings(relief_m=250.0, wavelength_m=1500.0, spacing_m=100.0, margin_m=300.0),
        plan=PlanSettings(strips=4, images_per_strip=20, height_agl_m=1500.0, speed_kmh=170.0,
                          exposure_interval_s=5.0, forward_overlap_pct=None, side_overlap_pct=30.0,
                          heading_deg=0.0, cross_strips=1, bank_deg=20.0, lead_in_m=1500.0),
        dynamics=DynamicsSettings(pitch_deg=2.0, wind_m_s=6.0, wind_from_deg=240.0,
                                  attitude_sigma_deg=(0.8, 0.5, 0.5), position_sigma_m=(3.0, 3.0, 2.0),
                                  correlation_s=15.0),
        camera=CameraSettings(width_px=7216, height_px=5412, focal_mm=83.112, pixel_mm=0.0068, cx_offset_px=6.3,
                              cy_offset_px=-4.1, k1=-0.012, k2=0.004, p1=2e-5, p2=-1e-5),
        mount=MountSettings(nominal="nadir", boresight_deg=PAPER_BORESIGHT_DEG, lever_arm_m=(0.2, 0.0, 0.5),
                            lever_arm_sigma_m=0.01),
        gnss=GnssSettings(crs="EPSG:4979", sigma_m=(0.10, 0.10, 0.20)),
        ins=InsSettings(attitude="rph-ned", sigma_deg=(0.003, 0.003, 0.005), bias_sigma_deg=(0.002, 0.002, 0.002),
                        bias_walk_deg_per_sqrt_s=(0.0001, 0.0001, 0.0001)),
        points=PointSettings(gcps=45, check_points=10, sigma_m=(0.02, 0.02, 0.03), tie_per_image=100),
        observations=ObservationSettings(sigma_px=0.5),
        production=ProductionSettings(strips=4, images_per_strip=24, cross_strips=0, offset_m=(6000.0, 0.0),
                                      check_points=20),
    )


def uav_rtk() -> Settings:
    """A current fixed-wing RTK survey drone (assumed: a WingtraOne-class VTOL with a Sony RX1R II).

    35 mm lens on a full-frame sensor, 7952 x 5304 px at 4.5 um, rigidly mounted, image top forward; 120 m
    above ground (1.5 cm ground pixel), 58 km/h, 80% forward and 70% side overlap; 8 east-west strips of
    25 images and 2 cross strips (250 images) over a calibration field of 60 GCP targets spread evenly (one
    every ~37 m over 350 x 230 m; 168 of the 250 images see 4 or more, as the direct method needs), 8 check points
    between them, 150 tie points per image. RTK/PPK GNSS: 2 cm horizontal, 3 cm vertical white noise (no
    strip offsets: FORMAT.md cannot declare them); MEMS-grade attitude: 0.05/0.05/0.15 deg white and a
    0.01 deg/sqrt(s) random walk from a 0.05/0.05/0.1 deg start, through the turns (no separate strip offsets:
    the project declares only the walk; see :func:`anshun`). A lens with strong barrel distortion (k1 =
    -0.03), a boresight of (0.8, -1.2, 1.5) deg, antenna 0.05 m behind and 0.12 m above the camera. Gentle
    terrain (25 m relief, hills 400 m across) near Anshun; wind 5 m/s; small-aircraft wander of 3/2/2 deg.
    """
    return Settings(
        preset="uav-rtk",
        site=SiteSettings(lat_deg=26.25, lon_deg=105.93, ground_h_m=1300.0, points_crs="EPSG:32648",
                          output_crs="EPSG:32648"),
        terrain=TerrainSettings(relief_m=25.0, wavelength_m=400.0, spacing_m=10.0, margin_m=40.0),
        plan=PlanSettings(strips=8, images_per_strip=25, height_agl_m=120.0, speed_kmh=58.0,
                          exposure_interval_s=None, forward_overlap_pct=80.0, side_overlap_pct=70.0,
                          heading_deg=90.0, cross_strips=2, bank_deg=30.0, lead_in_m=60.0, climb_rate_m_s=3.0),
        dynamics=DynamicsSettings(pitch_deg=3.0, wind_m_s=5.0, wind_from_deg=200.0,
                                  attitude_sigma_deg=(3.0, 2.0, 2.0), position_sigma_m=(1.0, 1.0, 0.5),
                                  correlation_s=5.0),
        camera=CameraSettings(width_px=7952, height_px=5304, focal_mm=35.0, pixel_mm=0.0045, cx_offset_px=-12.0,
                              cy_offset_px=8.5, k1=-0.03, k2=0.01, p1=1e-4, p2=-5e-5),
        mount=MountSettings(nominal="nadir", boresight_deg=(0.8, -1.2, 1.5), lever_arm_m=(0.05, 0.0, 0.12),
                            lever_arm_sigma_m=0.005),
        gnss=GnssSettings(crs="EPSG:4979", sigma_m=(0.02, 0.02, 0.03)),
        ins=InsSettings(attitude="rph-ned", sigma_deg=(0.05, 0.05, 0.15), bias_sigma_deg=(0.05, 0.05, 0.1),
                        bias_walk_deg_per_sqrt_s=(0.01, 0.01, 0.01)),
        points=PointSettings(gcps=60, check_points=8, sigma_m=(0.01, 0.01, 0.015), tie_per_image=150),
        observations=ObservationSettings(sigma_px=0.5),
        production=ProductionSettings(strips=10, images_per_strip=30, cross_strips=0, offset_m=(500.0, 0.0),
                                      check_points=8),
    )


def survey() -> Settings:
    """A manned survey system with a navigation-grade IMU (assumed: a PhaseOne iXM-RS150F-class camera).

    14204 x 10652 px at 3.76 um with a 90 mm lens, long side across the track, on a fixed mount; 2000 m above
    ground (8 cm ground pixel), 260 km/h, 60% forward and 30% side overlap; 6 strips of 15 images at 30 deg,
    and 2 cross strips, 12 GCPs and 12 check points, 150 tie points per image. Navigation-grade IMU:
    0.005/0.005/0.008 deg (roll/pitch/heading) white, a 0.0005 deg/sqrt(s) random walk from a 0.003 deg start,
    0.003 deg strip offsets; PPK GNSS 5/5/8 cm white, 3/3/5 cm strip offsets, 0.5 mm/s drifts. Boresight
    (-1.1, 0.4, 2.2) deg; lever arm (0.3, 0.05, 1.2) m from the antenna on the roof; a well-calibrated lens;
    0.3 px image noise. Rolling terrain (150 m relief, hills 3 km across) near Anshun; a stabilised ride:
    wander 0.3/0.3/0.3 deg. The stress case among the presets: project.toml cannot declare the GNSS strip offsets
    and drifts (FORMAT.md) nor the INS strip offsets; at 2 km they barely move the boresight (ISO boresight NEES
    over seeds 1-10: 2.83, and 2.95 with per-strip GNSS shifts estimated).
    """
    return Settings(
        preset="survey",
        site=SiteSettings(lat_deg=26.25, lon_deg=105.93, ground_h_m=1300.0, points_crs="EPSG:32648",
                          output_crs="EPSG:32648"),
        terrain=TerrainSettings(relief_m=150.0, wavelength_m=3000.0, spacing_m=100.0, margin_m=300.0),
        plan=PlanSettings(strips=6, images_per_strip=15, height_agl_m=2000.0, speed_kmh=260.0,
                          exposure_interval_s=None, forward_overlap_pct=60.0, side_overlap_pct=30.0,
                          heading_deg=30.0, cross_strips=2, bank_deg=25.0, lead_in_m=2000.0),
        dynamics=DynamicsSettings(pitch_deg=1.5, wind_m_s=8.0, wind_from_deg=300.0,
                                  attitude_sigma_deg=(0.3, 0.3, 0.3), position_sigma_m=(5.0, 5.0, 3.0),
                                  correlation_s=20.0),
        camera=CameraSettings(width_px=14204, height_px=10652, focal_mm=90.0, pixel_mm=0.00376, cx_offset_px=3.2,
                              cy_offset_px=-2.7, k1=-0.002, k2=0.0005),
        mount=MountSettings(nominal="nadir", boresight_deg=(-1.1, 0.4, 2.2), lever_arm_m=(0.3, 0.05, 1.2),
                            lever_arm_sigma_m=0.01),
        gnss=GnssSettings(crs="EPSG:4979", sigma_m=(0.05, 0.05, 0.08), strip_offset_sigma_m=(0.03, 0.03, 0.05),
                          drift_sigma_m_per_s=(0.0005, 0.0005, 0.0005)),
        ins=InsSettings(attitude="rph-ned", sigma_deg=(0.005, 0.005, 0.008), bias_sigma_deg=(0.003, 0.003, 0.003),
                        bias_walk_deg_per_sqrt_s=(0.0005, 0.0005, 0.0005),
                        strip_offset_sigma_deg=(0.003, 0.003, 0.003)),
        points=PointSettings(gcps=12, check_points=12, sigma_m=(0.02, 0.02, 0.03), tie_per_image=150),
        observations=ObservationSettings(sigma_px=0.3),
        production=ProductionSettings(strips=8, images_per_strip=20, cross_strips=0, offset_m=(12000.0, 0.0),
                                      check_points=12),
    )


#: The five cameras of :func:`oblique_rig`: name, mount, true boresight (paper convention, deg), true lever arm
#: (camera centre minus GNSS/INS reference point, body FRD axes, m), focal length (mm).
OBLIQUE_RIG_CAMERAS = (
    ("nadir", "nadir", (1.2, -1.5, 1.8), (0.05, 0.0, 0.10), 50.0),
    ("forward", "forward-45", (-1.6, 1.1, -1.3), (0.22, 0.0, 0.06), 80.0),
    ("aft", "aft-45", (1.9, 1.4, -1.1), (-0.12, 0.0, 0.06), 80.0),
    ("left", "left-45", (-1.3, -1.8, 1.5), (0.05, -0.17, 0.06), 80.0),
    ("right", "right-45", (1.5, 1.2, 1.9), (0.05, 0.17, 0.06), 80.0),
)


def oblique_rig() -> Settings:
    """A five-camera oblique rig on one navigation-grade INS (assumed: the class of the IGI Penta-DigiCAM, the
    Leica RCD30 Oblique or the SHARE rigs; the numbers are plausible, not a data sheet).

    Five heads with the same 8176 x 6132 px sensor at 6 um: a nadir camera with a 50 mm lens (image top towards
    the nose) and four obliques with 80 mm lenses tilted 45 deg from nadir towards the nose, the tail, the left
    and the right wing (``forward-45`` ... ``right-45``: the nadir mount turned about the body's right or forward
    axis, so their image axes turn with it). Each head has its own boresight of 1-2 deg per angle, different
    for every camera (nadir (1.2, -1.5, 1.8), forward (-1.6, 1.1, -1.3), aft (1.9, 1.4, -1.1), left (-1.3, -1.8,
    1.5), right (1.5, 1.2, 1.9) deg, paper convention), and its own lever arm of 11-23 cm from the GNSS/INS
    reference point (the IMU in the middle of the camera pod; the GNSS/INS solution referred to it), each
    declared with a 1 cm sigma and an a priori boresight of 0 +- 3 deg. One GNSS/INS record per exposure serves
    all five images: the cameras fire together. The nadir camera is the first, the reference: its centre flies
    the plan, its footprint spaces it, and project.toml's ``[mount]`` is its mount. The plan: 1000 m above ground
    (12 cm nadir ground pixel), 200 km/h, 60% forward and 30% side overlap; 3 east-west strips of 14 exposures in
    alternating directions and one north-south cross strip of 9 (51 exposures, 255 images), so that every oblique
    looks along and across the block in both senses. Navigation-grade INS, post-processed (as an Applanix POS AV
    610): 0.0025/0.0025/0.005 deg (roll/pitch/heading) white noise, a 0.002 deg start bias and a 0.0001
    deg/sqrt(s) random walk through the turns, no per-strip offsets (the project declares only the walk; see
    :func:`anshun`). PPK GNSS 5/5/10 cm white noise and no block offset (a flight without RTK has one of 10-16 m
    in height: ``--set gnss.offset_m=[0,0,10]``). 16 GCPs and 10 check points in the block; 80 tie-point
    observations per image on average (about 21,000 in all; a tie point seen by the nadir and an oblique camera
    is one point; the obliques, with larger footprints, see more of them); 0.5 px image noise; a lens with
    slight distortion, the same model in every head. Gentle terrain (60 m relief, hills 2 km across) near
    Anshun, so that the ground hidden by the terrain (which the simulator does not model) would be rare even in
    the obliques' far field (28-62 deg from nadir); wind 5 m/s, wander 0.5/0.4/0.4 deg. Production flight: 3
    strips of 16 exposures 5 km east, 10 check points.
    """
    names, mounts, boresights, levers, focals = zip(*OBLIQUE_RIG_CAMERAS)
    return Settings(
        preset="oblique-rig",
        site=SiteSettings(lat_deg=26.25, lon_deg=105.93, ground_h_m=1300.0, points_crs="EPSG:32648",
                          output_crs="EPSG:32648"),
        terrain=TerrainSettings(relief_m=60.0, wavelength_m=2000.0, spacing_m=50.0, margin_m=200.0),
        plan=PlanSettings(strips=3, images_per_strip=14, height_agl_m=1000.0, speed_kmh=200.0,
                          exposure_interval_s=None, forward_overlap_pct=60.0, side_overlap_pct=30.0,
                          heading_deg=90.0, cross_strips=1, bank_deg=25.0, lead_in_m=1000.0),
        dynamics=DynamicsSettings(pitch_deg=1.5, wind_m_s=5.0, wind_from_deg=250.0,
                                  attitude_sigma_deg=(0.5, 0.4, 0.4), position_sigma_m=(2.0, 2.0, 1.5),
                                  correlation_s=15.0),
        camera=CameraSettings(width_px=8176, height_px=6132, focal_mm=50.0, pixel_mm=0.006, cx_offset_px=4.0,
                              cy_offset_px=-3.0, k1=-0.005, k2=0.001),
        mount=MountSettings(nominal="nadir", boresight_deg=boresights[0], lever_arm_m=levers[0],
                            lever_arm_sigma_m=0.01),
        rig=RigSettings(cameras=mounts, names=names, boresights_deg=boresights, lever_arms_m=levers,
                        focal_mm=focals),
        gnss=GnssSettings(crs="EPSG:4979", sigma_m=(0.05, 0.05, 0.10)),
        ins=InsSettings(attitude="rph-ned", sigma_deg=(0.0025, 0.0025, 0.005), bias_sigma_deg=(0.002, 0.002, 0.002),
                        bias_walk_deg_per_sqrt_s=(0.0001, 0.0001, 0.0001)),
        points=PointSettings(gcps=16, check_points=10, sigma_m=(0.02, 0.02, 0.03), tie_per_image=80),
        observations=ObservationSettings(sigma_px=0.5),
        production=ProductionSettings(strips=3, images_per_strip=16, cross_strips=0, offset_m=(5000.0, 0.0),
                                      check_points=10),
    )


PRESETS = {"anshun": anshun, "uav-rtk": uav_rtk, "survey": survey, "oblique-rig": oblique_rig}


def preset(name: str) -> Settings:
    """The settings of a named preset; InputError naming the presets if unknown."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise InputError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)}", column="preset") from None

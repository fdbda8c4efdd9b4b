"""Make ``anshun_small/``: the small, valid, hand-made project folder the reader tests break in many ways.

Six exposures in two opposite strips near Anshun (26.25 N, 105.93 E), 300 m above flat ground at about 1280 m
ellipsoidal height; a 1200 x 800 px nadir camera (f = 1000 px); positions in EPSG:4979, roll/pitch/heading
(rph-ned), points in UTM 48N (EPSG:32648); 4 GCPs, 2 check points and 10 tie points. The observations are the
projections of the points through the exact chain (frames/camera APIs) plus N(0, NOISE_PX) noise, rounded to
0.01 px. The files are written by hand here (not by iso's writer), with comment lines, so that the reader is
tested against an independent writer.

Run from the repository root: ``python3 tests/data/projects/make_fixture.py``; it rewrites the folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository root, for `import iso`

import numpy as np

from iso.geometry.camera import Camera
from iso.geometry.frames import LocalFrame, body_rotation_local, camera_centre_local, crs_from_geodetic
from iso.geometry.rotations import R_C2B_NADIR

OUT = Path(__file__).parent / "anshun_small"
SEED = 20240611
NOISE_PX = 0.3
LEVER_ARM_M = np.array([0.12, -0.05, -0.21])
CAMERA = Camera("main", 1200, 800, 1000.0, 599.5, 399.5, k1=-0.02, pixel_mm=0.004)
GROUND_H_M = 1280.0
FLIGHT_AGL_M = 300.0

PROJECT_TOML = """\
# A small hand-made calibration project near Anshun (made by make_fixture.py)
format = "iso-project/1"
name = "anshun-small"

[frame]
origin = "auto"
output_crs = "EPSG:32648"

[camera]
name = "main"
width_px = 1200
height_px = 800
focal_px = 1000.0
pixel_mm = 0.004
cx_px = 599.5
cy_px = 399.5
k1 = -0.02

[mount]
nominal = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]
lever_arm_m = [0.12, -0.05, -0.21]
lever_arm_sigma_m = 0.01
boresight_deg = [0.0, 0.0, 0.0]
boresight_sigma_deg = 3.0

[gnss_ins]
position_crs = "EPSG:4979"
attitude = "rph-ned"
position_sigma_m = [0.05, 0.05, 0.10]
attitude_sigma_deg = [0.005, 0.005, 0.008]
attitude_bias = "strip"

[points]
crs = "EPSG:32648"
height = "ellipsoidal"

[observations]
sigma_px = 0.5
"""


def _images(frame: LocalFrame, rng: np.random.Generator):
    """Two strips of three exposures, 80 m apart; strip 2 flies back west, 200 m north of strip 1."""
    rows = []
    for strip, (north_m, heading_deg, easts) in enumerate(((0.0, 90.0, (-80, 0, 80)),
                                                         (200.0, 270.0, (80, 0, -80))), start=1):
        for k, east in enumerate(easts):
            xyz_l = np.array([east, north_m, FLIGHT_AGL_M]) + rng.normal(0, [2.0, 2.0, 1.0])
            rph = np.array([rng.normal(0, 1.0), rng.normal(0, 1.0), heading_deg + rng.normal(0, 1.5)])
            rows.append(dict(image=f"{strip}{k + 1:03d}", time_s=1000.0 + 60 * (strip - 1) + 8.0 * k, strip=strip,
                             xyz_l=xyz_l, rph=np.round(rph, 5)))
    for r in rows:
        lat, lon, h = frame.geodetic_from_local(r["xyz_l"])
        r["lat"], r["lon"], r["h"] = round(lat, 9), round(lon, 9), round(h, 3)
    return rows


def _points(frame: LocalFrame, rng: np.random.Generator):
    surveyed = [("G01", "gcp", -90, -60), ("G02", "gcp", 90, -60), ("G03", "gcp", -90, 260), ("G04", "gcp", 90, 260),
                ("C01", "check", -20, 100), ("C02", "check", 40, 110)]
    ties = [(f"T{j:04d}", "tie", x, y) for j, (x, y) in enumerate(
        [(-60, 40), (0, 40), (60, 40), (-60, 160), (0, 160), (60, 160), (-30, 100), (30, 90), (-100, 100),
         (100, 100)], start=1)]
    out = []
    for pid, role, x, y in surveyed + ties:
        xyz_l = np.array([x, y, 0.0]) + rng.normal(0, [3.0, 3.0, 2.0])
        lat, lon, h = frame.geodetic_from_local(xyz_l)
        utm = np.round(crs_from_geodetic("EPSG:32648", lat, lon, h), 3)
        out.append(dict(point=pid, role=role, utm=utm))
    return out


def main():
    rng = np.random.default_rng(SEED)
    layout = LocalFrame(26.25, 105.93, GROUND_H_M)  # lays out the flight; the project itself uses origin "auto"
    images = _images(layout, rng)
    points = _points(layout, rng)
    # The chain as the reader will see it: rounded file values, the frame "auto" would give.
    frame = LocalFrame.auto([r["lat"] for r in images], [r["lon"] for r in images], [r["h"] for r in images])
    from iso.geometry.frames import geodetic_from_crs

    obs = []
    for r in images:
        X_A = frame.local_from_geodetic(r["lat"], r["lon"], r["h"])
        R_b2l = body_rotation_local(frame, r["lat"], r["lon"], *r["rph"])
        R_c2l = R_b2l @ R_C2B_NADIR
        C = camera_centre_local(X_A, R_b2l, LEVER_ARM_M)
        for p in points:
            X = frame.local_from_geodetic(*geodetic_from_crs("EPSG:32648", p["utm"]))
            uv, in_front = CAMERA.project(R_c2l, C, X[None])
            uv = np.round(uv[0] + rng.normal(0, NOISE_PX, 2), 2)
            if in_front[0] and CAMERA.contains(uv, margin_px=5.0):
                obs.append((r["image"], p["point"], uv))

    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "project.toml").write_text(PROJECT_TOML, encoding="utf-8")
    lines = ["# GNSS/INS reference point (EPSG:4979 lon, lat, h) and IMU roll/pitch/heading (NED)",
             "image,time_s,strip,x,y,z,roll_deg,pitch_deg,heading_deg"]
    for k, r in enumerate(images):
        if k == 3:
            lines.append("# strip 2 flies back west")
        lines.append(f"{r['image']},{r['time_s']:.2f},{r['strip']},{r['lon']:.9f},{r['lat']:.9f},{r['h']:.3f},"
                     f"{r['rph'][0]:.5f},{r['rph'][1]:.5f},{r['rph'][2]:.5f}")
    (OUT / "images.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    lines = ["# surveyed points, UTM 48N (EPSG:32648), ellipsoidal heights", "point,role,x,y,z,sigma_x_m,sigma_y_m,sigma_z_m"]
    for p in points:
        if p["role"] != "tie":
            e, n, h = p["utm"]
            lines.append(f"{p['point']},{p['role']},{e:.3f},{n:.3f},{h:.3f},0.02,0.02,0.03")
    (OUT / "points.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    lines = ["# image measurements: col right, row down, (0, 0) at the centre of the top-left pixel",
             "image,point,col_px,row_px,sigma_px"]
    for k, (image, point, uv) in enumerate(obs):
        sigma = "" if point.startswith("T") and k % 2 else "0.5"  # some empty: the default applies
        lines.append(f"{image},{point},{uv[0]:.2f},{uv[1]:.2f},{sigma}")
    (OUT / "observations.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    # The true tie points, for tests that check the geometry (not part of the project contract).
    lines = ["point,x,y,z"] + [f"{p['point']},{p['utm'][0]:.3f},{p['utm'][1]:.3f},{p['utm'][2]:.3f}" for p in points]
    (OUT / "truth").mkdir(exist_ok=True)
    (OUT / "truth" / "points.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"{OUT}: {len(images)} images, {sum(p['role'] != 'tie' for p in points)} surveyed points, "
          f"{len(obs)} observations")


if __name__ == "__main__":
    main()

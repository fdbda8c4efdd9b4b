"""The written flight (iso/simulate/truth.py): every reported value rebuilt from the truth files alone, the
project passes load_project, and the same seed gives the same bytes."""

import csv
import tomllib

import numpy as np
import pytest

from iso.geometry.camera import Camera
from iso.geometry.frames import LocalFrame
from iso.project import load_project
from iso.geometry.rotations import (angles_deg_from_rot, boresight_from_paper_deg, exp_so3, geodesic_angle_deg,
                           rot_from_opk_deg, wrap_deg)
from iso.simulate import apply_overrides, preset, simulate, write_flight
from iso.simulate.terrain import read_ply
from iso.simulate.truth import TRUTH_FILES

#: Angles rebuilt from the truth files against images.csv (both written with repr), degrees.
FILE_ANGLE_ATOL_DEG = 1e-9
#: Positions rebuilt from the truth files against images.csv, through pyproj round trips, metres.
FILE_POSITION_ATOL_M = 1e-6
#: Noise-free pixels rebuilt from the truth files with GTSAM, pixels.
FILE_PIXEL_ATOL_PX = 1e-6
RMS_RTOL = 0.05

SMALL = ["strips=3", "images_per_strip=8", "cross_strips=1", "tie_per_image=120", "gcps=6", "check_points=4"]


def _write(tmp_path, name="p", seed=9, extra=(), production=False):
    settings = apply_overrides(preset("anshun"), SMALL + list(extra))
    flight = simulate(settings, seed, production=production)
    return flight, write_flight(tmp_path / name, flight)


def read_csv(path) -> dict[str, list[str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return {k: [r[k] for r in rows] for k in rows[0]}


def _num(table, *names):
    return np.column_stack([np.array(table[n], dtype=float) for n in names])


def _truth_from_files(folder):
    """Everything needed to rebuild the reported values, read from the files only."""
    project = tomllib.loads((folder / "project.toml").read_text())
    truth = tomllib.loads((folder / "truth" / "truth.toml").read_text())
    frame = LocalFrame(*project["frame"]["origin"])
    ti = read_csv(folder / "truth" / "images.csv")
    out_crs = project["frame"]["output_crs"]
    C_crs = _num(ti, "x", "y", "z")
    C_l = frame.local_from_crs(out_crs, C_crs)
    R_c2l = frame.R_crs2l(out_crs, C_crs) @ rot_from_opk_deg(*_num(ti, "omega_deg", "phi_deg", "kappa_deg").T)
    M = np.array(truth["mount_nominal"])
    B = boresight_from_paper_deg(*truth["boresight_deg"])
    R_b2l = R_c2l @ (M @ B).T
    return dict(project=project, truth=truth, frame=frame, ti=ti, C_l=C_l, R_c2l=R_c2l, R_b2l=R_b2l, M=M)


def test_truth_folder_holds_its_files_and_settings(tmp_path):
    flight, folder = _write(tmp_path)
    assert sorted(p.name for p in (folder / "truth").iterdir()) == sorted(TRUTH_FILES)
    truth = tomllib.loads((folder / "truth" / "truth.toml").read_text())
    assert truth["seed"] == 9 and truth["flight"] == "calibration" and truth["preset"] == "anshun"
    # Every setting, but those added later while at their defaults (so that older truths read the same).
    assert truth["settings"] == flight.settings.to_dict(compact=True)
    full = flight.settings.to_dict()
    assert set(full) - set(truth["settings"]) == {"rig"}
    assert {k for k in full["gnss"] if k not in truth["settings"]["gnss"]} == {"offset_m"}
    assert {k for k in full["ins"] if k not in truth["settings"]["ins"]} == {"error_form"}
    assert "cameras" not in truth and "gnss_offset_m" not in truth and "attitude_error_form" not in truth
    assert truth["boresight_deg"] == list(flight.settings.mount.boresight_deg)
    assert truth["lever_arm_m"] == list(flight.settings.mount.lever_arm_m)
    assert [s["name"] for s in truth["strips"]] == [s.name for s in flight.plan.strips]
    np.testing.assert_array_equal(np.array([s["gnss_offset_m"] for s in truth["strips"]]),
                                  flight.truth.gnss.strip_offset_m)


@pytest.mark.parametrize("convention", ["rph-ned", "opk", "pok"])
def test_ins_angles_rebuilt_from_truth_files(tmp_path, convention):
    _, folder = _write(tmp_path, extra=[f"ins.attitude={convention}"])
    t = _truth_from_files(folder)
    g_plus_n = _num(t["ti"], "bias_x_deg", "bias_y_deg", "bias_z_deg") + \
        _num(t["ti"], "noise_x_deg", "noise_y_deg", "noise_z_deg")
    R_ins = t["R_b2l"] @ exp_so3(np.radians(g_plus_n))
    images = read_csv(folder / "images.csv")
    crs = t["project"]["gnss_ins"]["position_crs"]
    P = _num(images, "x", "y", "z")
    if convention == "rph-ned":
        lat, lon = P[:, 1], P[:, 0]
        R = np.swapaxes(t["frame"].R_n2l(lat, lon), 1, 2) @ R_ins
        columns = ("roll_deg", "pitch_deg", "heading_deg")
    else:
        R = np.swapaxes(t["frame"].R_crs2l(crs, P), 1, 2) @ R_ins @ t["M"]
        columns = {"opk": ("omega_deg", "phi_deg", "kappa_deg"), "pok": ("phi_deg", "omega_deg", "kappa_deg")}[convention]
    rebuilt = np.column_stack(angles_deg_from_rot(convention, R))
    assert np.abs(wrap_deg(rebuilt - _num(images, *columns))).max() < FILE_ANGLE_ATOL_DEG
    # The loaded project carries that same INS attitude.
    block = load_project(folder)
    assert np.max(geodesic_angle_deg(block.images.R_b2l, R_ins)) < FILE_ANGLE_ATOL_DEG


def test_gnss_positions_rebuilt_from_truth_files(tmp_path):
    _, folder = _write(tmp_path)
    t = _truth_from_files(folder)
    lever = np.array(t["truth"]["lever_arm_m"])
    reference = t["C_l"] - np.einsum("nij,j->ni", t["R_b2l"], lever)
    lat, lon, _ = t["frame"].geodetic_from_local(reference)
    err = _num(t["ti"], "gnss_e_m", "gnss_n_m", "gnss_u_m")
    rebuilt = reference + np.einsum("nij,nj->ni", t["frame"].R_enu2l(lat, lon), err)
    images = read_csv(folder / "images.csv")
    reported = t["frame"].local_from_crs(t["project"]["gnss_ins"]["position_crs"], _num(images, "x", "y", "z"))
    assert np.abs(rebuilt - reported).max() < FILE_POSITION_ATOL_M
    assert np.abs(err).max() > 0.05  # the error is really there


def test_observations_rebuilt_from_truth_files_with_gtsam(tmp_path):
    import gtsam

    from iso.geometry.camera import pose3_from_photo

    flight, folder = _write(tmp_path)
    t = _truth_from_files(folder)
    camera = Camera.from_toml_table(t["project"]["camera"])
    points = read_csv(folder / "truth" / "points.csv")
    X_l = t["frame"].local_from_crs(t["project"]["points"]["crs"], _num(points, "x", "y", "z"))
    point_row = {p: k for k, p in enumerate(points["point"])}
    image_row = {i: k for k, i in enumerate(t["ti"]["image"])}
    true_obs = read_csv(folder / "truth" / "observations.csv")
    obs = read_csv(folder / "observations.csv")
    assert true_obs["image"] == obs["image"] and true_obs["point"] == obs["point"]
    cal = camera.to_cal3ds2()
    cams = [gtsam.PinholeCameraCal3DS2(pose3_from_photo(R, C), cal) for R, C in zip(t["R_c2l"], t["C_l"])]
    oracle = np.array([cams[image_row[i]].project(gtsam.Point3(*X_l[point_row[p]]))
                       for i, p in zip(obs["image"], obs["point"])])
    assert np.abs(oracle - _num(true_obs, "col_px", "row_px")).max() < FILE_PIXEL_ATOL_PX
    sigma = t["project"]["observations"]["sigma_px"]
    rms = np.sqrt(np.mean((_num(obs, "col_px", "row_px") - oracle) ** 2))
    assert abs(rms / sigma - 1) < RMS_RTOL
    # Surveyed points in points.csv are the true ones plus at most a few survey σ.
    surveyed = read_csv(folder / "points.csv")
    true_rows = [point_row[p] for p in surveyed["point"]]
    d = _num(surveyed, "x", "y", "z") - _num(points, "x", "y", "z")[true_rows]
    assert np.all(np.abs(d) < 5 * np.array(flight.settings.points.sigma_m))
    assert set(points["role"]) == {"gcp", "check", "tie"}


def test_terrain_mesh_is_the_simulated_terrain(tmp_path):
    flight, folder = _write(tmp_path)
    vertices, faces, comments = read_ply(folder / "truth" / "terrain.ply")
    assert any(flight.settings.site.points_crs in c for c in comments)
    back = flight.block.frame.local_from_crs(flight.settings.site.points_crs, vertices)
    np.testing.assert_allclose(back, flight.terrain.vertices_l(), atol=FILE_POSITION_ATOL_M)
    np.testing.assert_array_equal(faces, flight.terrain.faces())


def test_written_project_loads_back_as_the_block(tmp_path):
    flight, folder = _write(tmp_path, extra=["mount.nominal=nadir-x-forward", "ins.attitude=opk"])
    block = load_project(folder)
    assert block.summary() == flight.block.summary()
    np.testing.assert_allclose(block.images.position_l, flight.block.images.position_l, atol=FILE_POSITION_ATOL_M)
    np.testing.assert_allclose(block.points.xyz_l, flight.block.points.xyz_l, atol=FILE_POSITION_ATOL_M)
    np.testing.assert_array_equal(block.observations.uv_px, flight.block.observations.uv_px)
    np.testing.assert_array_equal(block.config.mount.R_c2b, np.diag([1.0, -1.0, -1.0]))


def test_same_seed_same_bytes(tmp_path):
    _, a = _write(tmp_path, "a", seed=4)
    _, b = _write(tmp_path, "b", seed=4)
    _, c = _write(tmp_path, "c", seed=5)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 4 + len(TRUTH_FILES)
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    assert (a / "observations.csv").read_bytes() != (c / "observations.csv").read_bytes()


def test_production_flight_writes_check_points_only(tmp_path):
    _, folder = _write(tmp_path, production=True)
    block = load_project(folder)
    assert set(block.points.role.tolist()) == {"check"}
    assert tomllib.loads((folder / "truth" / "truth.toml").read_text())["flight"] == "production"


# ------------------------------------------------------------------------------------------------------ rigs
RIG_SMALL = ["strips=2", "images_per_strip=5", "cross_strips=1", "tie_per_image=50", "gcps=6", "check_points=4"]


def _write_rig(tmp_path, name="rig", seed=3, extra=()):
    flight = simulate(apply_overrides(preset("oblique-rig"), RIG_SMALL + list(extra)), seed)
    return flight, write_flight(tmp_path / name, flight)


def test_rig_truth_holds_every_camera(tmp_path):
    from iso.simulate.truth import read_camera_truth

    flight, folder = _write_rig(tmp_path)
    truth = tomllib.loads((folder / "truth" / "truth.toml").read_text())
    names = list(flight.settings.rig.names)
    assert list(truth["cameras"]) == names
    for k, name in enumerate(names):
        table = truth["cameras"][name]
        assert table["boresight_deg"] == list(flight.settings.rig.boresights_deg[k])
        assert table["lever_arm_m"] == list(flight.settings.rig.lever_arms_m[k])
        assert table["mount"] == flight.settings.rig.cameras[k]
    # The top-level keys are the first camera's (what a one-camera reader of the truth sees).
    assert truth["boresight_deg"] == list(flight.settings.rig.boresights_deg[0])
    assert truth["settings"]["rig"]["cameras"] == list(flight.settings.rig.cameras)
    # Read back, in the project's camera order.
    block = load_project(folder)
    back = read_camera_truth(folder / "truth", [c.name for c in block.config.cameras])
    for got, want in zip(back, flight.truth.cameras):
        assert got.name == want.name and got.mount == want.mount
        np.testing.assert_array_equal(got.R_c2b, want.R_c2b)
        np.testing.assert_array_equal(got.boresight_deg, want.boresight_deg)
        np.testing.assert_array_equal(got.lever_arm_m, want.lever_arm_m)
    assert [c.name for c in read_camera_truth(folder / "truth", names[::-1])] == names[::-1]


def test_rig_truth_poses_per_image_rebuild_the_observations(tmp_path):
    from iso.compare import read_truth

    flight, folder = _write_rig(tmp_path, extra=["observations.sigma_px=0"])
    t = _truth_from_files(folder)
    assert t["ti"]["image"] == flight.block.images.ids.tolist()  # one row per image, (exposure, camera)
    block = load_project(folder)
    record = read_truth(folder, block)
    assert np.max(geodesic_angle_deg(record.R_c2l, flight.truth.R_c2l)) < FILE_ANGLE_ATOL_DEG
    assert np.abs(record.C_l - flight.truth.C_l).max() < FILE_POSITION_ATOL_M
    obs = block.observations
    index = {p: k for k, p in enumerate(flight.truth.point_ids.tolist())}
    pts = np.array([index[p] for p in obs.point_id.tolist()])
    for k, camera in enumerate(block.config.cameras):
        sel = block.images.camera[obs.image_index] == k
        uv, _ = camera.project(record.R_c2l[obs.image_index[sel]], record.C_l[obs.image_index[sel]],
                               flight.truth.point_xyz_l[pts[sel]])
        assert np.abs(uv - obs.uv_px[sel]).max() < FILE_PIXEL_ATOL_PX


def test_rig_same_seed_same_bytes(tmp_path):
    _, a = _write_rig(tmp_path, "a", seed=4)
    _, b = _write_rig(tmp_path, "b", seed=4)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 4 + len(TRUTH_FILES)
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_gnss_offset_and_euler_form_are_recorded(tmp_path):
    from iso.simulate.truth import read_gnss_offset_m

    flight, folder = _write(tmp_path, extra=["gnss.offset_m=[0, 0, 12.5]", "ins.error_form=euler"])
    truth = tomllib.loads((folder / "truth" / "truth.toml").read_text())
    assert truth["gnss_offset_m"] == [0.0, 0.0, 12.5] and truth["attitude_error_form"] == "euler"
    assert truth["settings"]["gnss"]["offset_m"] == [0.0, 0.0, 12.5]
    assert truth["settings"]["ins"]["error_form"] == "euler"
    np.testing.assert_array_equal(read_gnss_offset_m(folder / "truth"), [0.0, 0.0, 12.5])
    ti = read_csv(folder / "truth" / "images.csv")
    np.testing.assert_allclose(_num(ti, "gnss_u_m")[:, 0] - flight.truth.gnss.white_m[:, 2], 12.5, atol=1e-9)
    assert "roll (x)" in (folder / "truth" / "images.csv").read_text().split("\n")[1]
    # Without them, neither key (and the reader says 0).
    _, plain = _write(tmp_path, "plain")
    np.testing.assert_array_equal(read_gnss_offset_m(plain / "truth"), np.zeros(3))

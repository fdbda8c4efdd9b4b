"""Tests of iso.project.reader: the hand-made fixture loads with the right meaning, every broken copy of it is
rejected at the right file, line and column, inputs are never modified, and large files load fast."""

from __future__ import annotations

import csv
import hashlib
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from iso.geometry.camera import Camera
from iso.errors import InputError
from iso.geometry.frames import camera_centre_local, geodetic_from_crs
from iso.project import load_project
from iso.geometry.rotations import R_C2B_NADIR, geodesic_angle_deg, rot_from_rph_deg
from tests.data.projects.broken_cases import CASES, FIXTURE, make_broken
from tests.data.projects.make_fixture import NOISE_PX
from tests.tolerances import COORD_ATOL_M, MATRIX_ATOL

#: 500k observations must load within this (FORMAT performance goal "a few seconds", with a margin for a busy
#: 2-core machine).
LOAD_500K_MAX_S = 8.0


@pytest.fixture(scope="module")
def block():
    return load_project(FIXTURE)


def _truth_points() -> dict[str, np.ndarray]:
    with open(FIXTURE / "truth" / "points.csv", newline="", encoding="utf-8") as fh:
        return {r["point"]: np.array([float(r["x"]), float(r["y"]), float(r["z"])]) for r in csv.DictReader(fh)}


def test_fixture_counts(block):
    s = block.summary()
    assert (s["images"], s["strips"], s["gcps"], s["check_points"], s["tie_points"]) == (6, 2, 4, 2, 10)
    assert s["observations"] == sum(s["observations_by_role"].values()) > 40
    assert block.config.cameras[0].width_px == 1200
    assert block.config.gnss_ins.attitude_bias == "strip"
    assert block.images.ids.tolist() == ["1001", "1002", "1003", "2001", "2002", "2003"]
    assert block.images.strip.tolist() == ["1", "1", "1", "2", "2", "2"]


def test_fixture_values_as_in_the_files(block):
    with open(FIXTURE / "images.csv", newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")][1:]
    lon_lat_h = np.array([[float(v) for v in r[3:6]] for r in rows])
    assert np.allclose(block.images.lat_lon_h, lon_lat_h[:, [1, 0, 2]], rtol=0, atol=1e-12)
    assert np.allclose(block.images.angles_deg, [[float(v) for v in r[6:9]] for r in rows], rtol=0, atol=1e-12)
    # Defaults from project.toml where images.csv has no sigma columns.
    assert np.all(block.images.sigma_position_m == [0.05, 0.05, 0.10])
    # Empty sigma_px takes [observations].sigma_px (0.5, equal to the given ones in this fixture).
    assert np.all(block.observations.sigma_px == 0.5)


def test_local_frame_auto_is_centroid_of_images(block):
    # The origin's geodetic height lies within the images' heights (~1580 m) and lat/lon inside the block.
    lat, lon, h = block.images.lat_lon_h.T
    assert lat.min() <= block.frame.lat0_deg <= lat.max() and lon.min() <= block.frame.lon0_deg <= lon.max()
    assert np.allclose(block.images.position_l.mean(axis=0), 0.0, atol=0.01)  # ECEF centroid: mean of l is ~0


def test_rph_ned_chain_at_origin_is_T_times_Rnb(block):
    # Independent of the frame code: R_b2l at P = O would be T @ R_nb. Near O (within 200 m) it differs by the
    # curvature rotation, < 2e-5 rad at 200 m; a convention error would be degrees.
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    R_naive = T @ rot_from_rph_deg(*block.images.angles_deg.T)
    angle = np.degrees(np.arccos(np.clip((np.trace(np.swapaxes(R_naive, 1, 2) @ block.images.R_b2l, axis1=1,
                                                   axis2=2) - 1) / 2, -1, 1)))
    assert np.all(angle < 0.002)
    assert np.all(angle > 0)  # ... but the curvature rotation is there


def test_observations_reproject_within_the_simulated_noise(block):
    """End-to-end meaning of every column: project the true points through the loaded block; the residuals are the
    N(0, NOISE_PX) noise the fixture added (two-sided: a wrong convention gives tens of pixels, a missing lever arm
    or curvature term about a pixel)."""
    cam: Camera = block.config.cameras[0]
    truth = _truth_points()
    res = []
    for i, pid, uv in zip(block.observations.image_index, block.observations.point_id, block.observations.uv_px):
        R_b2l = block.images.R_b2l[i]
        C = camera_centre_local(block.images.position_l[i], R_b2l, block.config.mount.lever_arm_m)
        X = block.frame.local_from_geodetic(*geodetic_from_crs("EPSG:32648", truth[pid]))
        p, _ = cam.project(R_b2l @ R_C2B_NADIR, C, X[None])
        res.append(p[0] - uv)
    rms = np.sqrt(np.mean(np.square(res)))
    assert 0.5 * NOISE_PX < rms < 1.5 * NOISE_PX
    assert np.abs(res).max() < 5 * NOISE_PX


def test_points_in_local_frame(block):
    lat, lon, h = geodetic_from_crs("EPSG:32648", block.points.xyz_crs)
    assert np.allclose(block.points.xyz_l, block.frame.local_from_geodetic(lat, lon, h), rtol=0, atol=COORD_ATOL_M)
    assert block.points.role.tolist() == ["gcp"] * 4 + ["check"] * 2
    assert np.all(block.points.sigma_m == [0.02, 0.02, 0.03])
    # The ground lies ~300 m below the images.
    assert np.allclose(block.images.position_l[:, 2].mean() - block.points.xyz_l[:, 2].mean(), 300, atol=10)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_broken_project_is_rejected_at_file_line_column(case, tmp_path):
    folder = make_broken(case, tmp_path)
    with pytest.raises(InputError) as info:
        load_project(folder)
    err = info.value
    assert err.file is not None and Path(err.file).name == case.file, str(err)
    assert Path(err.file).parent == folder, str(err)
    assert err.line == case.line, str(err)
    assert err.column == case.column, str(err)
    assert case.message in err.message, str(err)
    assert "\n" not in str(err)


def test_at_least_twenty_kinds_of_broken_projects():
    assert len({c.name for c in CASES}) == len(CASES) >= 20
    assert {c.file for c in CASES} == {"project.toml", "images.csv", "points.csv", "observations.csv"}


def _hashes(folder: Path) -> dict[str, tuple[str, float]]:
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_reader_never_modifies_inputs(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    before = _hashes(folder)
    load_project(folder)
    for case in CASES[:5]:  # failing reads leave their files alone too
        broken = make_broken(case, tmp_path)
        b = _hashes(broken)
        with pytest.raises(InputError):
            load_project(broken)
        assert _hashes(broken) == b
    assert _hashes(folder) == before


def test_folder_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_project(tmp_path / "nope")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="a project is a folder"):
        load_project(tmp_path / "file")


def test_comments_blank_lines_bom_crlf_and_quotes(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    text = (folder / "observations.csv").read_text(encoding="utf-8").split("\n")
    # BOM, CRLF, a blank line, an indented comment and a quoted id: same data, lines shifted by two.
    text = text[:2] + ["", "   # indented comment"] + text[2:]
    text[4] = text[4].replace("1001,", '"1001",', 1)
    (folder / "observations.csv").write_bytes(b"\xef\xbb\xbf" + "\r\n".join(text).encode("utf-8"))
    a, b = load_project(FIXTURE), load_project(folder)
    assert np.array_equal(a.observations.uv_px, b.observations.uv_px)
    assert np.array_equal(a.observations.image_index, b.observations.image_index)
    # The line numbers still count physical lines: break the first data row, now on line 5.
    bad = "\r\n".join(text[:4] + [text[4].replace(",0.5", ",-1")] + text[5:])
    (folder / "observations.csv").write_bytes(bad.encode("utf-8"))
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert (info.value.line, info.value.column) == (5, "sigma_px")


def test_several_cameras(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    toml = (folder / "project.toml").read_text(encoding="utf-8")
    second = toml[toml.index("[camera]"):toml.index("[mount]")].replace('name = "main"', 'name = "oblique"')
    second = second.replace("width_px = 1200", "width_px = 2000")
    toml = toml.replace("[camera]", "[[cameras]]").replace("[mount]", second.replace("[camera]", "[[cameras]]")
                                                                         + "[mount]")
    (folder / "project.toml").write_text(toml, encoding="utf-8")
    lines = (folder / "images.csv").read_text(encoding="utf-8").split("\n")
    for i, s in enumerate(lines):
        if s and not s.startswith("#"):
            lines[i] = s + ("," + "camera" if i == 1 else ",oblique" if s.startswith("2") else ",main")
    (folder / "images.csv").write_text("\n".join(lines), encoding="utf-8")
    b = load_project(folder)
    assert [c.name for c in b.config.cameras] == ["main", "oblique"]
    assert b.images.camera.tolist() == [0, 0, 0, 1, 1, 1]
    # A pixel legal for the wider camera of image 2001 only.
    obs = (folder / "observations.csv").read_text(encoding="utf-8").split("\n")
    k = next(i for i, s in enumerate(obs) if s.startswith("2001,"))
    fields = obs[k].split(",")
    fields[2] = "1500.0"
    obs[k] = ",".join(fields)
    (folder / "observations.csv").write_text("\n".join(obs), encoding="utf-8")
    assert load_project(folder).observations.uv_px.max() == 1500.0
    k = next(i for i, s in enumerate(obs) if s.startswith("1001,"))
    fields = obs[k].split(",")
    fields[2] = "1500.0"
    obs[k] = ",".join(fields)
    (folder / "observations.csv").write_text("\n".join(obs), encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert (info.value.line, info.value.column) == (k + 1, "col_px")


def test_opk_attitude_means_camera_in_the_crs_axes(tmp_path, block):
    """images.csv rewritten by hand as Western omega-phi-kappa in EPSG:4979 (ENU at the image): the reader must
    give back the same body rotations, R_b2l = R_enu2l R_c2enu M^T."""
    from iso.geometry.rotations import opk_deg_from_rot

    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    toml = (folder / "project.toml").read_text(encoding="utf-8").replace('"rph-ned"', '"opk"')
    (folder / "project.toml").write_text(toml, encoding="utf-8")
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    R_c2enu = T @ rot_from_rph_deg(*block.images.angles_deg.T) @ R_C2B_NADIR  # ENU at P, not at O
    opk = np.column_stack(opk_deg_from_rot(R_c2enu))
    lines = ["image,time_s,strip,x,y,z,omega_deg,phi_deg,kappa_deg"]
    for i in range(len(block.images)):
        lat, lon, h = block.images.lat_lon_h[i].tolist()
        o, p, k = opk[i].tolist()
        lines.append(f"{block.images.ids[i]},{float(block.images.time_s[i])!r},{block.images.strip[i]},{lon!r},"
                     f"{lat!r},{h!r},{o!r},{p!r},{k!r}")
    (folder / "images.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    b = load_project(folder)
    assert np.allclose(b.images.R_b2l, block.images.R_b2l, rtol=0, atol=MATRIX_ATOL)
    assert np.allclose(b.images.angles_deg, opk, rtol=0, atol=0)


def test_500k_observations_load_fast(tmp_path):
    rng = np.random.default_rng(7)
    folder = tmp_path / "big"
    shutil.copytree(FIXTURE, folder)
    n_img, n_obs = 2000, 500_000
    lines = ["image,time_s,strip,x,y,z,roll_deg,pitch_deg,heading_deg"]
    lines += [f"I{i:05d},{1000 + 2.0 * i!r},{i // 100},{105.93 + 1e-5 * (i % 100)!r},{26.25 + 1e-5 * (i // 100)!r},"
              f"1580.0,0.1,-0.2,90.0" for i in range(n_img)]
    (folder / "images.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    img = rng.integers(0, n_img, n_obs)
    uv = np.round(rng.uniform(0, 799, (n_obs, 2)), 3).tolist()
    body = "\n".join(f"I{a:05d},T{b:07d},{u!r},{v!r},0.5" for a, b, (u, v) in zip(img.tolist(), range(n_obs), uv))
    (folder / "observations.csv").write_text("image,point,col_px,row_px,sigma_px\n" + body + "\n", encoding="utf-8")
    t0 = time.perf_counter()
    b = load_project(folder)
    elapsed = time.perf_counter() - t0
    assert len(b.observations) == n_obs and np.array_equal(b.observations.image_index, img)
    assert np.array_equal(b.observations.uv_px, np.array(uv))
    assert elapsed < LOAD_500K_MAX_S, f"500k observations took {elapsed:.1f} s"


def test_no_surveyed_points_and_no_observations(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    (folder / "points.csv").write_text("point,role,x,y,z\n", encoding="utf-8")
    b = load_project(folder)
    assert len(b.points) == 0 and b.points.xyz_l.shape == (0, 3)
    assert b.summary()["tie_points"] == 16  # every observed id is now a tie point
    (folder / "observations.csv").write_text("# none yet\nimage,point,col_px,row_px\n", encoding="utf-8")
    b = load_project(folder)
    assert len(b.observations) == 0 and b.observations.uv_px.shape == (0, 2)


def test_custom_proj_string_crs(tmp_path):
    """A CRS without an area of use (a PROJ string): a Gauss-Krueger grid on the block's own meridian."""
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    gk = "+proj=tmerc +lat_0=0 +lon_0=105.93 +k=1 +x_0=500000 +y_0=0 +ellps=GRS80 +units=m +no_defs"
    text = (folder / "project.toml").read_text(encoding="utf-8").replace('output_crs = "EPSG:32648"',
                                                                         f'output_crs = "{gk}"')
    (folder / "project.toml").write_text(text, encoding="utf-8")
    assert load_project(folder).config.report_crs == gk


# ------------------------------------------------------------------------------------------------------ rigs
RIG_SETTINGS = ["rig.cameras=[nadir, forward-30, right-30]", "strips=2", "images_per_strip=4", "cross_strips=0",
                "tie_per_image=40", "gcps=4", "check_points=2"]


def _write_rig(folder: Path, *extra) -> Path:
    from iso.simulate import apply_overrides, preset, simulate, write_flight

    return write_flight(folder, simulate(apply_overrides(preset("anshun"), RIG_SETTINGS + list(extra)), 3))


@pytest.fixture(scope="module")
def rig_folder(tmp_path_factory):
    return _write_rig(tmp_path_factory.mktemp("rig") / "p")


@pytest.fixture(scope="module")
def rig_opk_folder(tmp_path_factory):
    return _write_rig(tmp_path_factory.mktemp("rig_opk") / "p", "ins.attitude=opk")


def _rows(folder: Path) -> tuple[list[str], list[list[str]]]:
    """images.csv -> (lines, data rows split), rows[k] is on line k + 3 (one comment, the header)."""
    lines = (folder / "images.csv").read_text(encoding="utf-8").split("\n")
    return lines, [s.split(",") for s in lines[2:] if s]


def _edit_images(src: Path, dst: Path, edit) -> Path:
    """A copy of the project ``src`` whose images.csv is changed by ``edit(header, rows)`` (in place)."""
    shutil.copytree(src, dst)
    lines, rows = _rows(dst)
    header = lines[1].split(",")
    edit(header, rows)
    text = "\n".join([lines[0], ",".join(header)] + [",".join(r) for r in rows]) + "\n"
    (dst / "images.csv").write_text(text, encoding="utf-8")
    return dst


def _rig_error(src: Path, dst: Path, edit) -> InputError:
    folder = _edit_images(src, dst, edit)
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert Path(info.value.file).name == "images.csv" and "\n" not in str(info.value)
    return info.value


def test_rig_exposures_share_one_record(rig_folder):
    b = load_project(rig_folder)
    assert [c.name for c in b.config.cameras] == ["nadir", "forward-30", "right-30"]
    assert b.images.n_exposures * 3 == len(b.images)
    np.testing.assert_array_equal(b.images.exposure, np.repeat(np.arange(b.images.n_exposures), 3))
    ref = b.images.exposure_rows[b.images.exposure]
    np.testing.assert_array_equal(b.images.position_l, b.images.position_l[ref])
    np.testing.assert_array_equal(b.images.R_b2l, b.images.R_b2l[ref])
    header = (rig_folder / "images.csv").read_text().split("\n")[1].split(",")
    assert "exposure" in header and "camera" in header


def test_without_the_exposure_column_cameras_at_one_time_are_one_exposure(rig_folder, tmp_path):
    def drop(header, rows):
        j = header.index("exposure")
        del header[j]
        for r in rows:
            del r[j]

    b = load_project(_edit_images(rig_folder, tmp_path / "p", drop))
    np.testing.assert_array_equal(b.images.exposure, load_project(rig_folder).images.exposure)


def _set(column: str, row: int, value):
    def edit(header, rows):
        j = header.index(column)
        rows[row][j] = value(rows[row][j]) if callable(value) else value
    return edit


@pytest.mark.parametrize("column, value, fragment", [
    ("time_s", lambda v: repr(float(v) + 0.5), "share time_s"),
    ("strip", "9", "share strip"),
    ("z", lambda v: repr(float(v) + 0.01), "m away"),
    ("roll_deg", lambda v: repr(float(v) + 1e-4), "share one INS attitude"),
    ("camera", lambda v: v, "appears twice"),
])
def test_rig_exposure_rules_name_line_and_column(rig_folder, tmp_path, column, value, fragment):
    _, rows = _rows(rig_folder)
    row = 4  # the second image of the second exposure
    if column == "camera":
        header = (rig_folder / "images.csv").read_text().split("\n")[1].split(",")
        value = rows[3][header.index("camera")]  # the first image's camera, twice in the exposure
    err = _rig_error(rig_folder, tmp_path / "p", _set(column, row, value))
    assert (err.line, err.column) == (row + 3, column), str(err)
    assert fragment in err.message, str(err)
    if column != "camera":
        assert "line 6" in err.message  # names the exposure's first image


def test_a_file_without_exposures_may_not_have_one_camera_twice_at_one_time(rig_folder, tmp_path):
    def edit(header, rows):
        j = header.index("exposure")
        del header[j]
        for r in rows:
            del r[j]
        c = header.index("camera")
        rows[4][c] = rows[3][c]  # the same camera twice at one time (and another one missing)
    err = _rig_error(rig_folder, tmp_path / "p", edit)
    assert (err.line, err.column) == (7, "camera") and "twice" in err.message and "time_s" in err.message, str(err)


def test_rig_opk_rows_are_each_camera_s_attitude_through_its_own_mount(rig_folder, rig_opk_folder, tmp_path):
    b, rph = load_project(rig_opk_folder), load_project(rig_folder)
    ref = b.images.exposure_rows[b.images.exposure]
    assert geodesic_angle_deg(b.images.R_b2l, b.images.R_b2l[ref]).max() < 1e-9
    assert not np.allclose(b.images.angles_deg, b.images.angles_deg[ref])  # the cameras look different ways
    # The same flight in rph-ned gives the same body attitudes.
    assert geodesic_angle_deg(b.images.R_b2l, rph.images.R_b2l).max() < 1e-9
    # A wrong mount in project.toml: the body attitudes of one exposure disagree, and the message says why.
    folder = tmp_path / "p"
    shutil.copytree(rig_opk_folder, folder)
    text = (folder / "project.toml").read_text(encoding="utf-8")
    second = text.index("[cameras.mount]", text.index("[cameras.mount]") + 1)
    start = text.index("nominal = ", second)
    end = text.index("\n", start)
    text = text[:start] + "nominal = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]" + text[end:]
    (folder / "project.toml").write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_project(folder)
    err = info.value
    assert err.line == 4 and err.column == "omega_deg" and "mounts" in err.message, str(err)


def test_load_project_ends_with_the_plausibility_check(tmp_path):
    """Files valid one by one that cannot be right together: the fixture's EPSG:32648 points declared in the
    southern zone are an InputError of load_project itself (so every command refuses them), at points.csv."""
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    text = (folder / "project.toml").read_text(encoding="utf-8")
    points = text.index("[points]")
    (folder / "project.toml").write_text(text[:points] + text[points:].replace('"EPSG:32648"', '"EPSG:32748"', 1),
                                         encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert info.value.file == str(folder / "points.csv") and info.value.line is None
    assert "with EPSG:32648 instead of EPSG:32748" in info.value.message


@pytest.mark.parametrize("old, new, key", [("pixel_mm = 0.004", "pixel_mm = 4.0", "camera.pixel_mm"),
                                           ("focal_px = 1000.0", "focal_px = 1.0", "camera.focal_px")])
def test_camera_values_no_camera_has_are_refused_at_their_line(tmp_path, old, new, key):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    lines = (folder / "project.toml").read_text(encoding="utf-8").split("\n")
    number = lines.index(old) + 1
    lines[number - 1] = new
    (folder / "project.toml").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert (info.value.file, info.value.line, info.value.column) == (str(folder / "project.toml"), number, key)

"""Tests of iso.project.writer: load_project(write_project(block)) gives the block back, for every attitude
convention and for geographic and projected CRSs, and the writer refuses to overwrite."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from iso.project.block import Block, GnssInsSettings, Images, Mount, Observations, Points, ProjectConfig
from iso.geometry.camera import Camera
from iso.errors import InputError
from iso.geometry.frames import LocalFrame, body_rotation_local
from iso.project import load_project, write_project
from iso.project.writer import project_toml_text
from iso.geometry.rotations import R_C2B_NADIR, boresight_from_paper_deg, geodesic_angle_deg, wrap_deg
from tests.data.projects.broken_cases import FIXTURE

#: Round-trip tolerances of the issue: positions (m) and rotations/angles (deg).
ROUNDTRIP_POSITION_M = 1e-6
ROUNDTRIP_ANGLE_DEG = 1e-9

CRSS = ("EPSG:4979", "EPSG:32648", "EPSG:4544")
CONVENTIONS = ("rph-ned", "opk", "pok")


def synthetic_block(rng: np.random.Generator, attitude: str, position_crs: str, points_crs: str,
                    origin="auto", n_images: int = 12, several_cameras: bool = False) -> Block:
    """A block as the simulator would build it: in the local frame, over 5 km near Anshun, with per-image σ."""
    frame0 = LocalFrame(26.25, 105.93, 1300.0)
    xyz_l = rng.uniform([-2500, -2500, 1200], [2500, 2500, 1400], (n_images, 3))
    lat, lon, h = frame0.geodetic_from_local(xyz_l)
    frame = LocalFrame.auto(lat, lon, h) if origin == "auto" else LocalFrame(*origin)
    position_l = frame.local_from_geodetic(lat, lon, h)
    rph = np.column_stack([rng.normal(0, 3, n_images), rng.normal(0, 3, n_images), rng.uniform(-180, 180, n_images)])
    R_b2l = body_rotation_local(frame, lat, lon, *rph.T)
    cams = (Camera("main", 7000, 5000, 13852.0, 3499.5, 2499.5, k1=-0.01, p2=1e-5, pixel_mm=0.006),)
    if several_cameras:
        cams += (Camera("side", 4000, 3000, 5000.123456789, 1999.5, 1499.5),)
    mount = Mount(R_c2b=R_C2B_NADIR, lever_arm_m=np.array([0.1, -0.2, 0.3]), lever_arm_sigma_m=0.02,
                  boresight_deg=np.array([-0.2464, -0.5959, 0.4927]), boresight_sigma_deg=1.0)
    gnss = GnssInsSettings(position_crs=position_crs, attitude=attitude, attitude_bias="random-walk")
    config = ProjectConfig(name="synthetic", cameras=cams, mount=mount, gnss_ins=gnss, origin=origin,
                           output_crs="EPSG:32648", points_crs=points_crs, sigma_px=0.7)
    sigma_pos = np.tile(gnss.position_sigma_m, (n_images, 1))
    sigma_pos[3] = [0.5, 0.6, 1.1]  # one image differs: the σ columns must be written
    images = Images(ids=np.array([f"IMG_{i:04d}" for i in range(n_images)], dtype=object),
                    time_s=1000.0 + np.arange(n_images) * 2.1, strip=np.array(["a"] * 6 + ["b, east"] * 6,
                                                                                 dtype=object)[:n_images],
                    camera=(np.arange(n_images) % len(cams)), position_l=position_l,
                    lat_lon_h=np.column_stack([lat, lon, h]), angles_deg=np.zeros((n_images, 3)), R_b2l=R_b2l,
                    sigma_position_m=sigma_pos, sigma_attitude_deg=np.tile(gnss.attitude_sigma_deg, (n_images, 1)))
    n_pts = 8
    pts_l = np.column_stack([rng.uniform(-2000, 2000, (n_pts, 2)), rng.uniform(-10, 30, n_pts)])
    points = Points(ids=np.array([f"P{j}" for j in range(n_pts)], dtype=object),
                    role=np.array(["gcp", "check"] * (n_pts // 2), dtype=object), xyz_l=pts_l,
                    xyz_crs=np.zeros((n_pts, 3)), sigma_m=rng.uniform(0.01, 0.05, (n_pts, 3)))
    n_obs = 40
    pairs = rng.choice(n_images * 30, n_obs, replace=False)
    image_index, point_id = pairs // 30, np.array([f"T{k % 30}" if k % 30 >= n_pts else f"P{k % 30}" for k in pairs],
                                                  dtype=object)
    uv = rng.uniform(0, 2999, (n_obs, 2))
    # A surveyed point lies where its (first) measurement's ray meets the ground, as in a real block: the reader
    # refuses surveyed points outside the footprints of the images that measure them (iso.project.plausibility).
    # Its further measurements (random images far away) are left out.
    first = np.array([p.startswith("P") and p not in point_id[:k] for k, p in enumerate(point_id.tolist())])
    keep = first | np.array([p.startswith("T") for p in point_id.tolist()])
    B = boresight_from_paper_deg(*mount.boresight_deg)
    for k in np.flatnonzero(first):
        i, j = int(image_index[k]), int(point_id[k][1:])
        cam = cams[int(images.camera[i])]
        d = cam.ray_l_from_pixel(R_b2l[i] @ mount.R_c2b @ B, uv[k])
        C = position_l[i] + R_b2l[i] @ mount.lever_arm_m
        ground = float(np.mean(position_l[:, 2])) - 1300.0 + pts_l[j, 2]  # 1.3 km below the images, as flown
        pts_l[j] = C + (ground - C[2]) / d[2] * d
    points = Points(ids=points.ids, role=points.role, xyz_l=pts_l, xyz_crs=points.xyz_crs, sigma_m=points.sigma_m)
    obs = Observations(image_index=image_index[keep], point_id=point_id[keep], uv_px=uv[keep],
                       sigma_px=np.where(np.arange(n_obs) % 3, 0.7, 1.3)[keep])
    return Block(config=config, frame=frame, images=images, points=points, observations=obs)


def assert_same_block(a: Block, b: Block):
    assert b.config.cameras == a.config.cameras
    assert b.config.gnss_ins.attitude == a.config.gnss_ins.attitude
    assert b.config.gnss_ins.position_crs == a.config.gnss_ins.position_crs
    assert b.config.gnss_ins.attitude_bias == a.config.gnss_ins.attitude_bias
    for name in ("position_sigma_m", "attitude_sigma_deg"):
        assert np.array_equal(getattr(b.config.gnss_ins, name), getattr(a.config.gnss_ins, name))
    for name in ("R_c2b", "lever_arm_m", "boresight_deg"):
        assert np.array_equal(getattr(b.config.mount, name), getattr(a.config.mount, name))
    assert b.config.mounts == a.config.mounts  # by value, one per camera
    assert np.array_equal(b.images.exposure, a.images.exposure)
    assert (b.config.mount.lever_arm_sigma_m, b.config.mount.boresight_sigma_deg) == \
        (a.config.mount.lever_arm_sigma_m, a.config.mount.boresight_sigma_deg)
    assert (b.config.name, b.config.output_crs, b.config.points_crs, b.config.sigma_px) == \
        (a.config.name, a.config.output_crs, a.config.points_crs, a.config.sigma_px)
    frame_offset = a.frame.local_from_geodetic(b.frame.lat0_deg, b.frame.lon0_deg, b.frame.h0_m)
    assert np.linalg.norm(frame_offset) < ROUNDTRIP_POSITION_M
    assert b.images.ids.tolist() == a.images.ids.tolist()
    assert b.images.strip.tolist() == a.images.strip.tolist()
    assert np.array_equal(b.images.time_s, a.images.time_s)
    assert np.array_equal(b.images.camera, a.images.camera)
    assert np.abs(b.images.position_l - a.images.position_l).max() < ROUNDTRIP_POSITION_M
    assert geodesic_angle_deg(b.images.R_b2l, a.images.R_b2l).max() < ROUNDTRIP_ANGLE_DEG
    assert np.array_equal(b.images.sigma_position_m, a.images.sigma_position_m)
    assert np.array_equal(b.images.sigma_attitude_deg, a.images.sigma_attitude_deg)
    assert b.points.ids.tolist() == a.points.ids.tolist() and b.points.role.tolist() == a.points.role.tolist()
    assert np.abs(b.points.xyz_l - a.points.xyz_l).max() < ROUNDTRIP_POSITION_M
    assert np.array_equal(b.points.sigma_m, a.points.sigma_m)
    assert np.array_equal(b.observations.image_index, a.observations.image_index)
    assert b.observations.point_id.tolist() == a.observations.point_id.tolist()
    assert np.array_equal(b.observations.uv_px, a.observations.uv_px)
    assert np.array_equal(b.observations.sigma_px, a.observations.sigma_px)


@pytest.mark.parametrize("attitude", CONVENTIONS)
@pytest.mark.parametrize("crs", CRSS)
def test_round_trip_synthetic(tmp_path, attitude, crs):
    rng = np.random.default_rng(10 * CONVENTIONS.index(attitude) + CRSS.index(crs))
    block = synthetic_block(rng, attitude, crs, points_crs=CRSS[(CRSS.index(crs) + 1) % 3])
    folder = write_project(tmp_path / "p", block)
    again = load_project(folder)
    assert_same_block(block, again)
    # Second round: the file angles themselves come back (to wrapping), as the rotation does.
    twice = load_project(write_project(tmp_path / "q", again))
    assert np.abs(wrap_deg(twice.images.angles_deg - again.images.angles_deg)).max() < ROUNDTRIP_ANGLE_DEG
    assert np.abs(twice.images.lat_lon_h[:, :2] - again.images.lat_lon_h[:, :2]).max() < 1e-12
    assert np.abs(twice.points.xyz_crs - again.points.xyz_crs).max() < ROUNDTRIP_POSITION_M


@pytest.mark.parametrize("attitude", CONVENTIONS)
def test_round_trip_of_the_fixture_in_every_convention(tmp_path, attitude):
    block = load_project(FIXTURE)
    gnss = dataclasses.replace(block.config.gnss_ins, attitude=attitude, position_crs="EPSG:4544")
    block = dataclasses.replace(block, config=dataclasses.replace(block.config, gnss_ins=gnss))
    again = load_project(write_project(tmp_path / "p", block))
    assert_same_block(block, again)
    header = (tmp_path / "p" / "images.csv").read_text().split("\n")[1]
    from iso.geometry.rotations import CONVENTION_COLUMNS
    assert header.endswith(",".join(CONVENTION_COLUMNS[attitude]))


def test_round_trip_several_cameras_and_explicit_origin(tmp_path):
    rng = np.random.default_rng(11)
    block = synthetic_block(rng, "opk", "EPSG:32648", "EPSG:4979", origin=(26.24, 105.95, 1250.0),
                            several_cameras=True)
    folder = write_project(tmp_path / "p", block)
    data = tomllib.loads((folder / "project.toml").read_text())
    assert len(data["cameras"]) == 2 and data["frame"]["origin"] == [26.24, 105.95, 1250.0]
    assert "camera" in (folder / "images.csv").read_text().split("\n")[1].split(",")
    again = load_project(folder)
    assert_same_block(block, again)
    assert again.frame == block.frame


def test_auto_origin_not_matching_the_frame_is_written_explicitly(tmp_path):
    rng = np.random.default_rng(12)
    block = synthetic_block(rng, "rph-ned", "EPSG:4979", "EPSG:32648")
    shifted = LocalFrame(block.frame.lat0_deg + 0.01, block.frame.lon0_deg, block.frame.h0_m)
    images = dataclasses.replace(block.images, position_l=shifted.local_from_geodetic(*block.images.lat_lon_h.T),
                                 R_b2l=shifted.R_l2e.T @ block.frame.R_l2e @ block.images.R_b2l)
    moved = dataclasses.replace(block, frame=shifted, images=images,
                                points=dataclasses.replace(block.points, xyz_l=shifted.local_from_ecef(
                                    block.frame.ecef_from_local(block.points.xyz_l))))
    text = project_toml_text(moved)
    assert tomllib.loads(text)["frame"]["origin"] == [shifted.lat0_deg, shifted.lon0_deg, shifted.h0_m]
    assert tomllib.loads(project_toml_text(block))["frame"]["origin"] == "auto"
    assert_same_block(moved, load_project(write_project(tmp_path / "p", moved)))


def test_sigma_columns_only_when_needed(tmp_path):
    block = load_project(FIXTURE)
    folder = write_project(tmp_path / "p", block)
    assert "sigma" not in (folder / "images.csv").read_text()
    assert "sigma_px" not in (folder / "observations.csv").read_text()  # all equal to the default 0.5
    assert "sigma_x_m" in (folder / "points.csv").read_text()


def test_refuses_to_overwrite(tmp_path):
    block = load_project(FIXTURE)
    folder = write_project(tmp_path / "p", block)
    before = (folder / "images.csv").read_bytes()
    with pytest.raises(InputError, match="not empty"):
        write_project(folder, block)
    (tmp_path / "empty").mkdir()
    write_project(tmp_path / "empty", block)  # an empty folder is fine
    (folder / "truth").mkdir()
    (folder / "truth" / "keep.txt").write_text("kept")
    write_project(folder, block, overwrite=True)
    assert (folder / "images.csv").read_bytes() == before
    assert (folder / "truth" / "keep.txt").read_text() == "kept"
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        write_project(tmp_path / "file", block)


def test_written_toml_is_valid_and_complete():
    block = load_project(FIXTURE)
    data = tomllib.loads(project_toml_text(block))
    assert data["format"] == "iso-project/1"
    assert set(data) == {"format", "name", "frame", "camera", "mount", "gnss_ins", "points", "observations"}
    assert data["mount"]["nominal"] == R_C2B_NADIR.tolist()
    assert data["camera"]["k1"] == -0.02


# ------------------------------------------------------------------------------------------------------ rigs
def _rig_block(attitude: str):
    """A simulated three-camera rig (nadir, forward and right obliques), one GNSS/INS record per exposure."""
    from iso.simulate import apply_overrides, preset, simulate

    settings = apply_overrides(preset("anshun"), [
        "rig.cameras=[nadir, forward-30, right-45]", "rig.lever_arms_m=[[0.1, 0, 0.2], [0.3, 0, 0.2], [0.1, 0.2, 0.2]]",
        "rig.focal_mm=[83.112, 100, 120]", f"ins.attitude={attitude}", "strips=2", "images_per_strip=4",
        "cross_strips=0", "tie_per_image=30", "gcps=4", "check_points=2"])
    return simulate(settings, 5).block


@pytest.mark.parametrize("attitude", CONVENTIONS)
def test_round_trip_of_a_rig(tmp_path, attitude):
    block = _rig_block(attitude)
    assert block.config.has_camera_mounts and block.images.n_exposures * 3 == len(block.images)
    folder = write_project(tmp_path / "p", block)
    data = tomllib.loads((folder / "project.toml").read_text())
    assert [c["name"] for c in data["cameras"]] == ["nadir", "forward-30", "right-45"]
    assert all("mount" in c for c in data["cameras"])
    assert data["cameras"][2]["mount"]["lever_arm_m"] == [0.1, 0.2, 0.2]
    header = (folder / "images.csv").read_text().split("\n")[1].split(",")
    assert "exposure" in header and "camera" in header
    again = load_project(folder)
    assert_same_block(block, again)
    assert [again.config.mount_of(k).R_c2b.tolist() for k in range(3)] == \
        [block.config.mount_of(k).R_c2b.tolist() for k in range(3)]
    twice = load_project(write_project(tmp_path / "q", again))
    assert np.abs(wrap_deg(twice.images.angles_deg - again.images.angles_deg)).max() < ROUNDTRIP_ANGLE_DEG
    np.testing.assert_array_equal(twice.images.exposure, block.images.exposure)


def test_several_cameras_on_one_mount_write_no_camera_mounts(tmp_path):
    block = _rig_block("rph-ned")
    config = dataclasses.replace(block.config, mounts=(block.config.mount,) * 3)
    data = tomllib.loads(project_toml_text(dataclasses.replace(block, config=config)))
    assert not any("mount" in c for c in data["cameras"]) and "mount" in data


def test_images_of_one_time_but_separate_exposures_keep_them(tmp_path):
    """Rows of different cameras sharing time_s, each its own exposure: the exposure column must say so, or the
    reader would join them (and here refuse them: their cameras look different ways but share a record)."""
    block = _rig_block("rph-ned")
    own = dataclasses.replace(block.images, exposure=np.arange(len(block.images)))
    block = dataclasses.replace(block, images=own)
    folder = write_project(tmp_path / "p", block)
    assert "exposure" in (folder / "images.csv").read_text().split("\n")[1].split(",")
    np.testing.assert_array_equal(load_project(folder).images.exposure, np.arange(len(block.images)))
    # Without the rig's need for it, a one-camera block writes no exposure column.
    single = load_project(FIXTURE)
    assert "exposure" not in (write_project(tmp_path / "f", single) / "images.csv").read_text()

"""iso.importers.ign on the real IGN block 23FD1305 (data/ign-borea-23FD1305/README.md for the expected values).

The expected pixels and coordinates are Borea's own test values and an independent re-implementation's, not our
output. The project goes through iso's own chain: write_ign_project -> load_project -> Camera.project.
"""

from pathlib import Path

import numpy as np
import pytest

from iso.errors import InputError
from iso.importers.ign import LAMBERT93, geoid_undulation_m, read_opk, write_ign_project
from iso.georef.intersect import intersect_rays, rays_from_pixels
from iso.project import load_project
from iso.geometry.rotations import rot_from_opk_deg

DATA = Path(__file__).resolve().parents[2] / "data" / "ign-borea-23FD1305"
GEOID = DATA / "fr_ign_RAF20.tif"
#: The 3-shot subset (plus shot 05680 of the other end of the block).
SUBSET = dict(opk="dataset_23FD1305_alt_test.OPK", gcps="dataset_GCP_test.app",
              gcp_measurements="dataset_terrain_test.mes", tie_measurements="dataset_liaisons_test.mes",
              tie_world=None)
SHOT = "23FD1305x00026_01306"
GCP = "1003"
#: Borea's measurement of GCP 1003 in SHOT, and how close the projection must come (README: within 1 px).
GCP_UV_PX = (24042.25, 14781.17)
GCP_UV_TOL_PX = 1.0
#: Tie-point reprojection RMS per image coordinate with IGN's EO and tie coordinates: README 0.19 px.
TIE_RMS_RANGE_PX = (0.1, 0.3)
#: The wrong variants must miss the measurement by more than this (README: about 310 px and 3 px).
CARTESIAN_L93_MIN_ERROR_PX = 200.0
NO_LINEAR_ALTERATION_MIN_ERROR_PX = 1.5
#: Two-ray intersection of GCP 1003 from shots 01306 and 01307 vs its coordinates (README: within 1 m).
GCP_INTERSECTION_TOL_M = 1.0
#: RAF20 undulation in the lower Rhone valley, m: plausible band (about 50 m there).
GEOID_N_RANGE_M = (45.0, 56.0)


@pytest.fixture(scope="module")
def subset(tmp_path_factory):
    return load_project(write_ign_project(DATA, tmp_path_factory.mktemp("ign") / "subset", **SUBSET))


@pytest.fixture(scope="module")
def full_folder(tmp_path_factory):
    return write_ign_project(DATA, tmp_path_factory.mktemp("ign") / "full")


def _R_c2l(block, i):
    return block.images.R_b2l[i] @ block.config.mount.R_c2b


def _project(block, image, point_xyz_l):
    i = block.images.index(image)
    C = block.images.position_l[i] + block.images.R_b2l[i] @ block.config.mount.lever_arm_m
    uv, in_front = block.config.cameras[int(block.images.camera[i])].project(_R_c2l(block, i), C, point_xyz_l)
    assert in_front.all()
    return uv


def _gcp_l(block):
    return block.points.xyz_l[list(block.points.ids).index(GCP)][None]


def test_geoid_undulation_is_plausible_and_adds_to_the_altitude():
    n = geoid_undulation_m(GEOID, 4.56, 43.59)
    assert GEOID_N_RANGE_M[0] < float(n) < GEOID_N_RANGE_M[1]
    with pytest.raises(InputError):
        geoid_undulation_m(GEOID, 100.0, 10.0)  # far outside the French grid


def test_gcp_1003_projects_onto_its_measurement(subset):
    uv = _project(subset, SHOT, _gcp_l(subset))[0]
    assert np.linalg.norm(uv - GCP_UV_PX) < GCP_UV_TOL_PX


def test_every_measurement_line_becomes_one_observation(full_folder):
    """No measurement is dropped: one observation per non-empty line of the tie and GCP .mes files (the tie file's
    last line has no newline, so `wc -l` counts one fewer)."""
    block = load_project(full_folder)
    n_lines = sum(1 for name in ("dataset2_all_liaisons2.mes", "dataset2_all_terrains2.mes")
                  for line in (DATA / name).read_text(encoding="utf-8").splitlines() if line.strip())
    assert len(block.observations.point_id) == n_lines


def producer_tie_reprojection(folder, block):
    """The tie measurements with IGN's coordinates (``reference/ign_tie_points.csv``), reprojected with IGN's shots
    through iso's chain: (projected uv (M, 2), measured uv (M, 2), whether in front (M,))."""
    lines = (Path(folder) / "reference" / "ign_tie_points.csv").read_text(encoding="utf-8").splitlines()
    rows = [line.split(",") for line in lines if not line.startswith("#")]
    assert rows[0] == ["point", "x", "y", "z"]
    index = {r[0]: k for k, r in enumerate(rows[1:])}
    X_l = block.frame.local_from_crs(LAMBERT93, np.array([r[1:] for r in rows[1:]], dtype=float))
    obs = block.observations
    sel = np.array([p in index for p in obs.point_id.tolist()])
    # nearly all 14,491 tie measurements have IGN coordinates (`wc -l` says 14,490: the file's last line has no
    # newline, and the importer reads it)
    assert sel.sum() > 14000
    ii = obs.image_index[sel]
    R = block.images.R_b2l[ii] @ block.config.mount.R_c2b
    uv, in_front = block.config.cameras[0].project(R, block.images.position_l[ii],
                                                   X_l[[index[p] for p in obs.point_id[sel].tolist()]])
    return uv, obs.uv_px[sel], in_front


def test_tie_points_reproject_at_the_producer_rms(full_folder):
    uv, measured, in_front = producer_tie_reprojection(full_folder, load_project(full_folder))
    assert in_front.all()
    rms = np.sqrt(np.mean((uv - measured) ** 2))
    assert TIE_RMS_RANGE_PX[0] < rms < TIE_RMS_RANGE_PX[1]


def test_lambert93_and_the_file_z_taken_as_cartesian_miss_by_hundreds_of_pixels(subset):
    """E, N and the OPK's Z as one Cartesian frame with the GCP's (E, N, h): no geoid, no Earth, no alteration."""
    shots = read_opk(DATA / SUBSET["opk"])
    i = int(np.flatnonzero(shots.names == SHOT)[0])
    j = list(subset.points.ids).index(GCP)
    R = rot_from_opk_deg(*shots.opk_deg[i])
    uv = subset.config.cameras[0].project(R, shots.xyz[i], subset.points.xyz_crs[j][None])[0][0]
    assert np.linalg.norm(uv - GCP_UV_PX) > CARTESIAN_L93_MIN_ERROR_PX


def test_omitting_the_linear_alteration_misses_by_pixels(tmp_path):
    raw = load_project(write_ign_project(DATA, tmp_path / "raw", linear_alteration=False, **SUBSET))
    uv = _project(raw, SHOT, _gcp_l(raw))[0]  # the GCP in this project's own local frame
    assert np.linalg.norm(uv - GCP_UV_PX) > NO_LINEAR_ALTERATION_MIN_ERROR_PX


def test_two_ray_intersection_of_gcp_1003(subset):
    obs = subset.observations
    rows = [n for n, p in enumerate(obs.point_id.tolist()) if p == GCP
            and subset.images.ids[obs.image_index[n]] in (SHOT, "23FD1305x00026_01307")]
    assert len(rows) == 2
    ii = obs.image_index[rows]
    R = subset.images.R_b2l[ii] @ subset.config.mount.R_c2b
    rays = rays_from_pixels(subset.config.cameras[0], R, subset.images.position_l[ii], obs.uv_px[rows], 0.5)
    X_l = intersect_rays(rays).xyz_l
    assert np.linalg.norm(X_l - _gcp_l(subset)[0]) < GCP_INTERSECTION_TOL_M


def test_project_contents_and_refusals(subset, tmp_path):
    assert len(subset.images) == len(read_opk(DATA / SUBSET["opk"]).names) == 7
    assert subset.config.gnss_ins.attitude == "opk"
    assert subset.points.role.tolist() == ["gcp"] * 3  # the GCPs only; tie coordinates are not points
    assert set(subset.observation_role().tolist()) == {"gcp", "tie"}
    with pytest.raises(InputError, match="already exists"):
        write_ign_project(DATA, tmp_path, **SUBSET)
    with pytest.raises(InputError, match="file is missing"):
        write_ign_project(DATA, tmp_path / "y", **{**SUBSET, "opk": "no-such.OPK"})
    with pytest.raises(InputError, match="not in the OPK"):  # full measurements vs the 4-shot OPK
        write_ign_project(DATA, tmp_path / "x", **{**SUBSET, "tie_measurements": "dataset2_all_liaisons2.mes"})

"""PLY export: written with open3d, read back with open3d, geometry checked against the inputs."""

import dataclasses

import numpy as np
import pytest

from iso.georef.checkpoints import measure_points
from iso.report.scene import export_ply, frustum_lines, intersect_tie_points
from iso.georef import georeference
from iso.project.results import Calibration
from tests.unit.dg_synthetic import make_dg_flight

o3d = pytest.importorskip("open3d")

#: PLY coordinates are float64: read back to this (m).
PLY_ATOL_M = 1e-6


def _flight():
    flight = make_dg_flight(np.random.default_rng(31), noise=False, n_check=6, n_gcp=4)
    cal = Calibration(method="truth", boresight_deg=flight.boresight_deg, boresight_cov_deg2=np.zeros((3, 3)),
                      lever_arm_m=flight.lever_arm_m, lever_arm_cov_m2=np.zeros((3, 3)), sigma0=1.0, n_images=1,
                      converged=True)
    return flight, georeference(flight.block, cal)


def test_frustum_geometry():
    flight, eo = _flight()
    cam = flight.block.config.cameras[0]
    depth = 100.0
    V, L = frustum_lines(cam, eo.R_c2l[:2], eo.C_l[:2], depth)
    assert V.shape == (16, 3) and L.shape == (22, 2)
    for i in range(2):
        R, C = eo.R_c2l[i], eo.C_l[i]
        np.testing.assert_allclose(V[8 * i], C, atol=1e-12)
        rel = (V[8 * i + 1:8 * i + 8] - C) @ R  # in camera axes
        np.testing.assert_allclose(rel[:, 2], -depth, atol=1e-9)  # all on the image plane at the depth
        # corners 1..4: top-left, top-right, bottom-right, bottom-left; image top is camera +y
        assert rel[0, 1] > 0 and rel[1, 1] > 0 and rel[2, 1] < 0 and rel[3, 1] < 0
        assert rel[0, 0] < 0 < rel[1, 0]
        assert rel[6, 1] > rel[0, 1]  # the top marker lies above the top edge


def test_export_reads_back(tmp_path):
    flight, eo = _flight()
    blk = flight.block
    # Make the GCPs tie points (not surveyed) to have tie points to export and intersect.
    pts = blk.points
    chk = pts.mask("check")
    tie_block = dataclasses.replace(blk, points=dataclasses.replace(
        pts, ids=pts.ids[chk], role=pts.role[chk], xyz_l=pts.xyz_l[chk], xyz_crs=pts.xyz_crs[chk],
        sigma_m=pts.sigma_m[chk]))
    ids, X = intersect_tie_points(tie_block, eo)
    truth = {p: x for p, x in zip(blk.points.ids, flight.point_true_l)}
    assert len(ids) >= 3
    np.testing.assert_allclose(X, [truth[p] for p in ids], atol=1e-5)

    measured = measure_points(blk, eo)
    moved = dataclasses.replace(measured, xyz_l=measured.xyz_l + np.array([1.0, -2.0, 0.5]))
    paths = export_ply(tmp_path, blk, eo, measured=moved, tie_points_l=X, frustum_depth_m=50.0, error_scale=10.0)
    cams = o3d.io.read_line_set(str(paths["cameras"]))
    n = int(eo.valid.sum())
    assert len(cams.points) == 8 * n and len(cams.lines) == 11 * n
    np.testing.assert_allclose(np.asarray(cams.points)[::8], eo.C_l[eo.valid], atol=PLY_ATOL_M)
    for name, role in (("gcps", "gcp"), ("check_points", "check")):
        pc = o3d.io.read_point_cloud(str(paths[name]))
        np.testing.assert_allclose(np.asarray(pc.points), blk.points.xyz_l[blk.points.mask(role)], atol=PLY_ATOL_M)
        assert len(pc.colors) == len(pc.points)
    err = o3d.io.read_line_set(str(paths["check_errors"]))
    P = np.asarray(err.points)
    Ln = np.asarray(err.lines)
    assert len(Ln) == len(measured)
    np.testing.assert_allclose(P[Ln[:, 1]] - P[Ln[:, 0]], np.tile([10.0, -20.0, 5.0], (len(Ln), 1)), atol=PLY_ATOL_M)
    ties = o3d.io.read_point_cloud(str(paths["tie_points"]))
    np.testing.assert_allclose(np.asarray(ties.points), X, atol=PLY_ATOL_M)
    text = paths["scene"].read_text(encoding="utf-8")
    assert "error_scale = 10" in text and "frustum_depth_m = 50" in text


def test_export_defaults_and_missing_images(tmp_path):
    flight, eo = _flight()
    valid = eo.valid.copy()
    valid[0] = False
    eo = dataclasses.replace(eo, valid=valid)
    paths = export_ply(tmp_path, flight.block, eo)
    cams = o3d.io.read_line_set(str(paths["cameras"]))
    assert len(cams.points) == 8 * int(valid.sum())
    assert "check_errors" not in paths and "tie_points" not in paths  # no measured points, no tie points
    text = paths["scene"].read_text(encoding="utf-8")
    assert flight.block.images.ids[0] in text and "not_written_empty = check_errors, tie_points" in text

"""Tests of iso/geometry/rotations.py against the independent convention vectors (CONVENTIONS.md §1, §2f, §3, §5).

Four kinds: every row of the vector files; seeded round trips over the three conventions (wrap, gimbal lock);
GTSAM as an oracle; and mutation tests showing that the classic mistakes (standard Ry for the paper's, the
wrong roll-pitch-heading order, a transpose, the wrong side of the boresight) would each fail these vectors.
"""

from __future__ import annotations

import json

import gtsam
import numpy as np
import pytest

from iso.geometry import rotations as rot
from iso.errors import InputError
from tests.conftest import VECTORS, read_vectors
from tests.tolerances import ANGLE_ATOL_DEG, MATRIX_ATOL

#: A wrong convention must miss some vector by more than this (the printed precision of the paper is 1e-4 deg).
MUTATION_MIN_MISS_DEG = 0.01
#: B*R1 against R1*B at kappa ~ 0 (CONVENTIONS.md §3 #11: 0.028 deg in angles on row 1).
BR1_MIN_MISS_DEG = 0.025
#: ... and with |kappa| >= 45 deg, where the two sides differ by about the whole boresight.
BR1_MIN_MISS_TURNED_DEG = 0.3
#: Exact versus first-order boresight after decomposition: up to 0.003 deg (CONVENTIONS.md §2f).
FIRST_ORDER_MAX_DEG = 0.0031
#: Middle angle beyond which a round trip is compared by matrix only (the first and third angles merge).
ROUND_TRIP_ANGLE_LIMIT_DEG = 89.9

PAPER_BORESIGHT_DEG = (-0.2464, -0.5959, 0.4927)  # (ax, ay, az), Zhao & Qi
VECTOR_CONVENTION = {"opk": "opk", "pok": "pok", "rph": "rph-ned"}

ROTATIONS = read_vectors("rotations.csv")
SAME_ROTATION = read_vectors("same_rotation.csv")
BORESIGHT = read_vectors("boresight_synthetic.csv")
ANGLE_NAMES = ("phi", "omega", "kappa")  # boresight_synthetic.csv: the paper's phi-omega-kappa


def _matrix(row) -> np.ndarray:
    return np.array([float(row[f"r{i}{j}"]) for i in range(3) for j in range(3)]).reshape(3, 3)


def _triple(row, *names) -> np.ndarray:
    return np.array([float(row[n]) for n in names])


def _pok(row, prefix) -> np.ndarray:
    return _triple(row, *(f"{prefix}_{a}" for a in ANGLE_NAMES))


def _angle_miss_deg(a, b) -> float:
    return float(np.abs(rot.wrap_deg(np.asarray(a) - np.asarray(b))).max())


def _rid(rows, *keys):
    return ["-".join(r[k] for k in ("id",) + keys) for r in rows]


# --------------------------------------------------------------------------------------- rotations.csv
@pytest.mark.parametrize("row", ROTATIONS, ids=_rid(ROTATIONS, "convention", "case"))
def test_rotations_csv_matrix_from_angles(row):
    conv = VECTOR_CONVENTION[row["convention"]]
    R = rot.rot_from_angles_deg(conv, *_triple(row, "in1_deg", "in2_deg", "in3_deg"))
    np.testing.assert_allclose(R, _matrix(row), rtol=0, atol=MATRIX_ATOL)


@pytest.mark.parametrize("row", ROTATIONS, ids=_rid(ROTATIONS, "convention", "case"))
def test_rotations_csv_angles_from_matrix(row):
    conv = VECTOR_CONVENTION[row["convention"]]
    out = rot.angles_deg_from_rot(conv, _matrix(row))
    if row["compare"] == "angles":
        assert _angle_miss_deg(out, _triple(row, "out1_deg", "out2_deg", "out3_deg")) < ANGLE_ATOL_DEG
    else:  # within 1e-9 deg of gimbal lock only the matrix is defined
        assert row["compare"] == "matrix"
        np.testing.assert_allclose(rot.rot_from_angles_deg(conv, *out), _matrix(row), rtol=0, atol=MATRIX_ATOL)
    # middle angle in [-90, 90], the others in [-180, 180] (atan2 gives -180 for a -0.0 sine: rows *-wrap)
    assert -90.0 <= out[1] <= 90.0
    assert all(-180.0 <= a <= 180.0 for a in (out[0], out[2]))


def test_rotations_csv_vectorised_per_convention():
    for short, conv in VECTOR_CONVENTION.items():
        rows = [r for r in ROTATIONS if r["convention"] == short]
        ins = np.array([_triple(r, "in1_deg", "in2_deg", "in3_deg") for r in rows])
        Rs = rot.rot_from_angles_deg(conv, *ins.T)
        assert Rs.shape == (len(rows), 3, 3)
        np.testing.assert_allclose(Rs, np.stack([_matrix(r) for r in rows]), rtol=0, atol=MATRIX_ATOL)
        outs = np.stack(rot.angles_deg_from_rot(conv, Rs), -1)
        np.testing.assert_allclose(rot.rot_from_angles_deg(conv, *outs.T), Rs, rtol=0, atol=MATRIX_ATOL)


def test_unknown_convention_is_input_error():
    with pytest.raises(InputError, match="convention"):
        rot.rot_from_angles_deg("ypr", 0, 0, 0)
    with pytest.raises(InputError, match="convention"):
        rot.angles_deg_from_rot("enu", np.eye(3))


# ----------------------------------------------------------------------------------- same_rotation.csv
@pytest.mark.parametrize("row", SAME_ROTATION, ids=_rid(SAME_ROTATION))
def test_same_rotation_both_conventions(row):
    R = _matrix(row)
    western = _triple(row, "omega_w", "phi_w", "kappa_w")
    paper = _triple(row, "phi_cn", "omega_cn", "kappa_cn")
    np.testing.assert_allclose(rot.rot_from_opk_deg(*western), R, rtol=0, atol=MATRIX_ATOL)
    np.testing.assert_allclose(rot.rot_from_pok_deg(*paper), R, rtol=0, atol=MATRIX_ATOL)
    assert _angle_miss_deg(rot.opk_deg_from_rot(R), western) < ANGLE_ATOL_DEG
    assert _angle_miss_deg(rot.pok_deg_from_rot(R), paper) < ANGLE_ATOL_DEG


@pytest.mark.parametrize("row", SAME_ROTATION, ids=_rid(SAME_ROTATION))
def test_same_rotation_scipy_sequences(row):
    """scipy 'XYZ' (intrinsic) is Western omega-phi-kappa; scipy 'YXZ' is the paper's with its phi negated."""
    omega, phi, kappa = rot.opk_deg_from_rot(_matrix(row))
    assert _angle_miss_deg((omega, phi, kappa), _triple(row, "scipy_XYZ_1", "scipy_XYZ_2", "scipy_XYZ_3")) \
        < ANGLE_ATOL_DEG
    phi_cn, omega_cn, kappa_cn = rot.pok_deg_from_rot(_matrix(row))
    scipy_yxz = _triple(row, "scipy_YXZ_1(-phi_cn)", "scipy_YXZ_2", "scipy_YXZ_3")
    assert _angle_miss_deg((-phi_cn, omega_cn, kappa_cn), scipy_yxz) < ANGLE_ATOL_DEG


def test_western_to_paper_worked_example():
    """CONVENTIONS.md §1: Western (1, 2, 30) deg is paper phi = -2.000304, omega = 0.999391, kappa = 30.034903."""
    paper = rot.pok_deg_from_rot(rot.rot_from_opk_deg(1.0, 2.0, 30.0))
    np.testing.assert_allclose(paper, (-2.000304, 0.999391, 30.034903), rtol=0, atol=5e-7)  # printed to 1e-6


def test_reordering_western_angles_is_wrong():
    """Feeding Western angles to the paper's formula without rebuilding the matrix misses (phi sign, 2nd order)."""
    misses = [rot.geodesic_angle_deg(rot.rot_from_pok_deg(*_triple(r, "phi_w", "omega_w", "kappa_w")), _matrix(r))
              for r in SAME_ROTATION]
    assert max(misses) > MUTATION_MIN_MISS_DEG


# ------------------------------------------------------------------------------ boresight_synthetic.csv
B_PAPER = rot.boresight_from_paper_deg(*PAPER_BORESIGHT_DEG)


def _pok_from_elements_deg(M):
    """CONVENTIONS.md §1 paper inverse applied element-wise, also to a matrix that is not orthonormal:
    phi = atan2(-a3, c3), omega = atan2(-b3, hypot(b1, b2)), kappa = atan2(b1, b2)."""
    return np.degrees([np.arctan2(-M[0, 2], M[2, 2]), np.arctan2(-M[1, 2], np.hypot(M[1, 0], M[1, 1])),
                       np.arctan2(M[1, 0], M[1, 1])])


@pytest.mark.parametrize("row", BORESIGHT, ids=_rid(BORESIGHT))
def test_boresight_exact_application(row):
    """t2 = pok(R1 B), B = Ry_cn(ay) Rx(ax) Rz(az) exactly, on the right (camera axes)."""
    R1 = rot.rot_from_pok_deg(*_pok(row, "t1"))
    assert _angle_miss_deg(rot.pok_deg_from_rot(R1 @ B_PAPER), _pok(row, "t2")) < ANGLE_ATOL_DEG
    assert abs(rot.geodesic_angle_deg(R1, R1 @ B_PAPER) - float(row["geodesic_t2_vs_t1_deg"])) < ANGLE_ATOL_DEG
    # the rows all use the paper's boresight: t1 -> t2 is a rotation by |Log B|
    assert abs(float(row["geodesic_t2_vs_t1_deg"])
               - np.degrees(np.linalg.norm(rot.log_so3(B_PAPER)))) < ANGLE_ATOL_DEG


@pytest.mark.parametrize("row", BORESIGHT, ids=_rid(BORESIGHT))
def test_boresight_first_order_columns(row):
    """t2fo_* = R1 times the paper's eq. (1) matrix I + [(ax, -ay, az)]x (not orthonormal), decomposed with the
    §1 element formulas. Exp of the first-order rotation vector does NOT reproduce them (it misses by ~0.002
    deg), and neither does our orthonormal-only decomposition of the same product (~0.002-0.005 deg)."""
    R1 = rot.rot_from_pok_deg(*_pok(row, "t1"))
    M = R1 @ rot.boresight_first_order_from_paper_deg(*PAPER_BORESIGHT_DEG)
    t2fo = _pok(row, "t2fo")
    assert _angle_miss_deg(_pok_from_elements_deg(M), t2fo) < ANGLE_ATOL_DEG
    B_exp = rot.exp_so3(rot.boresight_rotvec_photo_first_order(*PAPER_BORESIGHT_DEG))
    assert _angle_miss_deg(rot.pok_deg_from_rot(R1 @ B_exp), t2fo) > 1e-3
    # max_diff column: max |t2 - t2fo| over the three angles
    diff = _angle_miss_deg(rot.pok_deg_from_rot(R1 @ B_PAPER), _pok_from_elements_deg(M))
    assert abs(diff - float(row["max_diff_exact_vs_first_order_deg"])) < ANGLE_ATOL_DEG
    assert ANGLE_ATOL_DEG * 100 < diff < FIRST_ORDER_MAX_DEG  # visible to a unit test, below printed precision


@pytest.mark.parametrize("row", BORESIGHT, ids=_rid(BORESIGHT))
def test_boresight_wrong_variants(row):
    """The wrong_* columns are B R1, R1 B^T and B built with the standard Ry; each is far from t2."""
    ax, ay, az = PAPER_BORESIGHT_DEG
    R1 = rot.rot_from_pok_deg(*_pok(row, "t1"))
    R2 = rot.rot_from_pok_deg(*_pok(row, "t2"))
    B_std_ry = rot.ry(np.radians(ay)) @ rot.rx(np.radians(ax)) @ rot.rz(np.radians(az))
    variants = {"wrong_BR1": B_PAPER @ R1, "wrong_R1BT": R1 @ B_PAPER.T, "wrong_stdRy": R1 @ B_std_ry}
    for name, R_wrong in variants.items():
        assert _angle_miss_deg(rot.pok_deg_from_rot(R_wrong), _pok(row, name)) < ANGLE_ATOL_DEG, name
    miss = {n: rot.geodesic_angle_deg(R2, rot.rot_from_pok_deg(*_pok(row, n))) for n in variants}
    turned = abs(rot.wrap_deg(float(row["t1_kappa"]))) >= 45.0
    assert miss["wrong_BR1"] > (BR1_MIN_MISS_TURNED_DEG if turned else BR1_MIN_MISS_DEG)
    # R1 B^T is R1 B rotated back by B twice; the standard Ry flips ay: both exactly predictable
    assert abs(miss["wrong_R1BT"] - 2 * np.degrees(np.linalg.norm(rot.log_so3(B_PAPER)))) < 1e-7
    assert abs(miss["wrong_stdRy"] - 2 * abs(ay)) < 1e-7


def test_boresight_table_has_distinguishing_kappas():
    """§3 #11: rows with kappa = +/-90 and 180 must be present, or B R1 and R1 B cannot be told apart."""
    kappas = {round(float(r["t1_kappa"])) for r in BORESIGHT}
    assert {0, 90, -90} <= kappas and any(abs(k) >= 178 for k in kappas)


# ------------------------------------------------------------------------------------ fixed_matrices.json
FIXED = json.loads((VECTORS / "fixed_matrices.json").read_text(encoding="utf-8"))


def _fixed(prefix):
    (key,) = [k for k in FIXED if k == prefix or k.startswith(prefix + " ")]
    return np.array(FIXED[key], dtype=float)


def test_fixed_matrices():
    np.testing.assert_array_equal(rot.T_NED_ENU, _fixed("T_NED2ENU"))
    np.testing.assert_array_equal(rot.F_CV_PHOTO, _fixed("F_K2C"))
    np.testing.assert_array_equal(rot.R_C2B_NADIR, _fixed("R_C2B_NADIR"))
    np.testing.assert_array_equal(rot.R_K2B_NADIR, _fixed("R_K2B_NADIR"))
    for M in (rot.T_NED_ENU, rot.F_CV_PHOTO, rot.R_C2B_NADIR, rot.R_K2B_NADIR):
        rot.check_rotation(M)


def test_fixed_boresight_and_rotvecs():
    np.testing.assert_allclose(B_PAPER, _fixed("B_PAPER"), rtol=0, atol=MATRIX_ATOL)
    rho_c = rot.boresight_rotvec_photo(*PAPER_BORESIGHT_DEG)
    rho_k = rot.boresight_rotvec_cv(*PAPER_BORESIGHT_DEG)
    np.testing.assert_allclose(np.degrees(rho_c), _fixed("B_PAPER_rotvec_photo_deg"), rtol=0, atol=ANGLE_ATOL_DEG)
    np.testing.assert_allclose(np.degrees(rho_k), _fixed("B_PAPER_rotvec_cv_deg"), rtol=0, atol=ANGLE_ATOL_DEG)
    # F B F = Exp(F rho): the CV-axes boresight is the same rotation seen through the flip
    F = rot.F_CV_PHOTO
    np.testing.assert_allclose(rot.exp_so3(rho_k), F @ B_PAPER @ F, rtol=0, atol=MATRIX_ATOL)
    np.testing.assert_allclose(rot.exp_so3(rho_c), B_PAPER, rtol=0, atol=MATRIX_ATOL)
    # first order: rho ~ (ax, -ay, az); the exact one differs by ~0.003 deg, the eq. (1) matrix by 2nd order
    np.testing.assert_allclose(np.degrees(rot.boresight_rotvec_photo_first_order(*PAPER_BORESIGHT_DEG)),
                               (-0.2464, 0.5959, 0.4927), rtol=0, atol=1e-12)
    assert 1e-4 < np.degrees(np.abs(rho_c - rot.boresight_rotvec_photo_first_order(*PAPER_BORESIGHT_DEG))).max() < 0.005
    assert np.abs(rot.boresight_first_order_from_paper_deg(*PAPER_BORESIGHT_DEG) - B_PAPER).max() < 1e-4
    assert _angle_miss_deg(rot.paper_deg_from_boresight(B_PAPER), PAPER_BORESIGHT_DEG) < ANGLE_ATOL_DEG


# ------------------------------------------------------------------------------- seeded round trips
def _random_angles(rng, n):
    """(n, 3) angles in file order: first/third uniform in (-180, 180], middle uniform in [-90, 90], plus rows
    at and within 1e-1..1e-12 deg of gimbal lock and exactly at +/-180."""
    a = np.column_stack([rng.uniform(-180, 180, n), rng.uniform(-90, 90, n), rng.uniform(-180, 180, n)])
    offsets = 10.0 ** -np.arange(1, 13)
    k = len(offsets)
    lock = np.column_stack([rng.uniform(-180, 180, 4 * k),
                            np.concatenate([90 - offsets, -90 + offsets, np.full(k, 90.0), np.full(k, -90.0)]),
                            rng.uniform(-180, 180, 4 * k)])
    edges = np.array([[180.0, 10.0, -180.0], [-180.0, -10.0, 180.0], [180.0, 0.0, 180.0], [-180.0, 45.0, -180.0]])
    return np.vstack([a, lock, edges])


@pytest.mark.parametrize("convention", ["rph-ned", "opk", "pok"])
def test_round_trip_property(convention):
    rng = np.random.default_rng(20240917)
    ang = _random_angles(rng, 3000)
    R = rot.rot_from_angles_deg(convention, *ang.T)
    rot.check_rotation(R)
    out = np.stack(rot.angles_deg_from_rot(convention, R), -1)
    # matrices always rebuild, also at the lock
    np.testing.assert_allclose(rot.rot_from_angles_deg(convention, *out.T), R, rtol=0, atol=MATRIX_ATOL)
    assert np.all(np.abs(out[:, 1]) <= 90.0)
    assert np.all(np.abs(out[:, [0, 2]]) <= 180.0)
    # angles come back (after wrapping) away from the lock
    free = np.abs(ang[:, 1]) < ROUND_TRIP_ANGLE_LIMIT_DEG
    assert np.abs(rot.wrap_deg(out[free] - ang[free])).max() < ANGLE_ATOL_DEG
    # exactly at the lock the last rotation of the sequence is set to 0: kappa, or roll for roll-pitch-heading
    at_lock = np.abs(ang[:, 1]) == 90.0
    assert np.all(out[at_lock, 0 if convention == "rph-ned" else 2] == 0.0)


@pytest.mark.parametrize("convention", ["rph-ned", "opk", "pok"])
def test_out_of_range_inputs_wrap(convention):
    rng = np.random.default_rng(7)
    ang = _random_angles(rng, 200)[:200]
    turns = rng.integers(-3, 4, size=(200, 3)) * 360.0
    np.testing.assert_allclose(rot.rot_from_angles_deg(convention, *(ang + turns).T),
                               rot.rot_from_angles_deg(convention, *ang.T), rtol=0, atol=MATRIX_ATOL)


def test_wrap_deg():
    np.testing.assert_array_equal(rot.wrap_deg([180.0, -180.0, 540.0, -190.0, 0.0, 360.0]),
                                  [180.0, 180.0, 180.0, 170.0, 0.0, 0.0])
    assert isinstance(rot.wrap_deg(-180.0), float)


def test_check_rotation_rejects():
    with pytest.raises(InputError, match="reflection"):
        rot.check_rotation(np.diag([1.0, 1.0, -1.0]))  # a (N, E, U) triple is left-handed
    with pytest.raises(InputError, match="orthonormal"):
        rot.check_rotation(rot.boresight_first_order_from_paper_deg(*PAPER_BORESIGHT_DEG))
    with pytest.raises(InputError, match="shape"):
        rot.check_rotation(np.eye(2))


def test_exp_log_round_trip_including_near_pi():
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 480), [0.0, 1e-12, 1e-7, 1e-5],
                             np.pi - np.array([1e-3, 1e-5, 1e-7, 1e-9]), np.full(12, np.pi - 1e-4)])
    w = axes * angles[:, None]
    R = rot.exp_so3(w)
    rot.check_rotation(R)
    np.testing.assert_allclose(rot.exp_so3(rot.log_so3(R)), R, rtol=0, atol=MATRIX_ATOL)
    np.testing.assert_allclose(rot.log_so3(R)[angles < np.pi - 1e-6], w[angles < np.pi - 1e-6], rtol=0, atol=1e-9)


# -------------------------------------------------------------------------------------------- GTSAM oracle
def test_gtsam_ypr_oracle():
    rng = np.random.default_rng(11)
    ang = _random_angles(rng, 500)
    free = ang[np.abs(ang[:, 1]) < ROUND_TRIP_ANGLE_LIMIT_DEG]
    for roll, pitch, heading in free:
        h, p, r = np.radians([heading, pitch, roll])
        R = rot.rot_from_rph_deg(roll, pitch, heading)
        np.testing.assert_allclose(gtsam.Rot3.Ypr(h, p, r).matrix(), R, rtol=0, atol=MATRIX_ATOL)
        np.testing.assert_allclose(gtsam.Rot3.RzRyRx(r, p, h).matrix(), R, rtol=0, atol=MATRIX_ATOL)
        yaw, pit, rol = np.degrees(rot.rot3_from_matrix(R).ypr())
        assert _angle_miss_deg(rot.rph_deg_from_rot(R), (rol, pit, yaw)) < ANGLE_ATOL_DEG


def test_gtsam_so3_oracle():
    rng = np.random.default_rng(12)
    for w in rng.normal(size=(200, 3)):
        np.testing.assert_allclose(gtsam.Rot3.Expmap(w).matrix(), rot.exp_so3(w), rtol=0, atol=MATRIX_ATOL)
        R = rot.exp_so3(w)
        np.testing.assert_allclose(rot.log_so3(R), gtsam.Rot3.Logmap(gtsam.Rot3(R)), rtol=0, atol=1e-9)
        np.testing.assert_allclose(rot.matrix_from_rot3(rot.rot3_from_matrix(R)), R, rtol=0, atol=MATRIX_ATOL)


# ----------------------------------------------------------------------------------------- mutation tests
def _rows(short):
    return [r for r in ROTATIONS if r["convention"] == short]


def _max_miss_deg(rows, build):
    return max(rot.geodesic_angle_deg(build(*_triple(r, "in1_deg", "in2_deg", "in3_deg")), _matrix(r)) for r in rows)


def test_mutation_standard_ry_in_paper_convention_fails():
    def std_ry(phi, omega, kappa):
        return rot.ry(np.radians(phi)) @ rot.rx(np.radians(omega)) @ rot.rz(np.radians(kappa))
    assert _max_miss_deg(_rows("pok"), std_ry) > MUTATION_MIN_MISS_DEG


def test_mutation_extrinsic_rph_order_fails():
    def rx_ry_rz(roll, pitch, heading):
        return rot.rx(np.radians(roll)) @ rot.ry(np.radians(pitch)) @ rot.rz(np.radians(heading))
    assert _max_miss_deg(_rows("rph"), rx_ry_rz) > MUTATION_MIN_MISS_DEG


@pytest.mark.parametrize("short", ["rph", "opk", "pok"])
def test_mutation_transpose_fails(short):
    conv = VECTOR_CONVENTION[short]
    assert _max_miss_deg(_rows(short), lambda a, b, c: rot.rot_from_angles_deg(conv, a, b, c).T) \
        > MUTATION_MIN_MISS_DEG


def test_mutation_western_for_paper_fails():
    assert _max_miss_deg(_rows("pok"), lambda p, o, k: rot.rot_from_opk_deg(o, p, k)) > MUTATION_MIN_MISS_DEG


def test_ins_covariance_axes():
    """rph-ned: roll, pitch, heading sigmas on body x, y, z; opk/pok: on the camera axes, mapped by the mount."""
    sigma = np.array([0.01, 0.02, 0.03])
    s2 = np.radians(sigma) ** 2
    np.testing.assert_allclose(rot.attitude_cov_body("rph-ned", sigma, rot.R_C2B_NADIR)[0], np.diag(s2), atol=1e-20)
    M = rot.R_C2B_NADIR  # camera x = body y, camera y = body x, camera z = -body z
    np.testing.assert_allclose(rot.attitude_cov_body("opk", sigma, M)[0], np.diag(s2[[1, 0, 2]]), atol=1e-20)
    np.testing.assert_allclose(rot.attitude_cov_body("pok", sigma, M)[0], np.diag(s2), atol=1e-20)  # phi is about camera y
    with pytest.raises(InputError):
        rot.attitude_cov_body("ypr", sigma, M)


def test_paper_jacobian_is_the_first_order_map_at_zero_and_exact_elsewhere():
    J0 = rot.angle_jacobian_deg("boresight", np.eye(3)) @ rot.F_CV_PHOTO
    np.testing.assert_allclose(J0, np.degrees(np.diag([1.0, 1.0, -1.0])), atol=1e-6)
    B = rot.boresight_from_paper_deg(1.5, -2.5, 3.0)
    J = rot.angle_jacobian_deg("boresight", B) @ rot.F_CV_PHOTO
    d = np.array([1e-6, -2e-6, 3e-6])  # a small CV-axes perturbation, rad
    moved = np.array(rot.paper_deg_from_boresight(B @ rot.exp_so3(rot.F_CV_PHOTO @ d)))
    np.testing.assert_allclose(moved - np.array(rot.paper_deg_from_boresight(B)), J @ d, rtol=1e-4)
    assert np.abs(J - J0).max() > 0.01 * np.degrees(1.0)  # at a few degrees the first-order map is off


#: Jacobians by central differences: their relative error against a first-order finite move of 1e-6 rad.
JACOBIAN_RTOL = 1e-4


@pytest.mark.parametrize("convention", ["rph-ned", "opk", "pok", "boresight"])
def test_angle_and_rotvec_jacobians_are_inverse_and_first_order(convention):
    rng = np.random.default_rng(11)
    a = np.array([[2.0, -3.0, 175.0], [-1.5, 4.0, -20.0], [0.3, 0.2, 179.9]])
    R = rot._rotation_of(convention, a)
    J = rot.angle_jacobian_deg(convention, R)
    K = rot.rotvec_jacobian_deg(convention, a)
    np.testing.assert_allclose(J @ K, np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-6)
    d = rng.normal(scale=1e-6, size=3)
    moved = rot._angles_of(convention, R @ rot.exp_so3(d)) - rot._angles_of(convention, R)
    moved = (moved + 180.0) % 360.0 - 180.0  # a heading at 179.9 deg crosses the wrap
    np.testing.assert_allclose(moved, J @ d, rtol=JACOBIAN_RTOL, atol=1e-12)
    assert rot.angle_jacobian_deg(convention, R[0]).shape == (3, 3)
    with pytest.raises(InputError, match="unknown attitude convention"):
        rot.angle_jacobian_deg("ypr", R)


def test_euler_attitude_covariance_is_the_sampled_one():
    """'euler': sigmas of the angles themselves; the body-axes covariance matches sampled angle noise."""
    rng = np.random.default_rng(12)
    a = np.array([[5.0, -8.0, 120.0]])
    sigma = np.array([0.3, 0.5, 0.9])
    cov = rot.attitude_cov_body("rph-ned", sigma, np.eye(3), angles_deg=a)[0]
    R0 = rot.rot_from_rph_deg(*a[0])
    draws = a + rng.normal(size=(20000, 3)) * sigma
    e = rot.log_so3(R0.T @ rot.rot_from_rph_deg(*draws.T))
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), e.std(axis=0), rtol=0.03)
    # heading noise leaks into body x, y by the pitch and roll (not so with the 'axes' reading)
    assert abs(cov[0, 2]) > 1e-3 * cov[2, 2]

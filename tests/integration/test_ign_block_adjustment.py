"""``iso adjust`` on the real IGN block 23FD1305 (data/ign-borea-23FD1305): DESIGN.md's "on real blocks, image
residuals match what the producer reports".

The producer's solution (IGN's adjusted shots and tie-point coordinates) is the reference: reprojected through
iso's chain it leaves 0.197 px RMS on the tie measurements. Our adjustment takes IGN's shots as the GNSS/INS
records (with the format's default σ), the two GCPs and every measurement, and must (1) fit the measurements at
least as well as the producer's solution does, since that solution is a feasible point of our least squares, (2)
stay within the declared σ of IGN's shots, and (3) find no boresight: IGN's attitudes are camera attitudes.
"""

from pathlib import Path

import numpy as np
import pytest

from iso.adjust import AdjustOptions, adjust_block
from iso.cli import main
from iso.importers.ign import write_ign_project
from iso.project import load_project
from iso.geometry.rotations import geodesic_angle_deg
from tests.unit.test_import_ign import producer_tie_reprojection

DATA = Path(__file__).resolve().parents[2] / "data" / "ign-borea-23FD1305"
pytestmark = pytest.mark.skipif(not (DATA / "dataset2_23FD1305_alt_2.OPK").is_file(),
                                reason="the IGN block data/ign-borea-23FD1305 is not in this tree")
#: An estimate farther than this many of its own σ from what it must be is a failure.
K_SIGMA = 3.0
#: The two GCPs' image residuals, px: the producer's GCP 1003 reprojects within 0.36 px of its measurement.
GCP_RESIDUAL_MAX_PX = 1.0


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_ign_project(DATA, tmp_path_factory.mktemp("ign") / "block")


@pytest.fixture(scope="module")
def block(folder):
    return load_project(folder)


@pytest.fixture(scope="module")
def result(block):
    return adjust_block(block, options=AdjustOptions(quiet=True))


def _producer_tie_rms_px(folder, block) -> float:
    """Per-coordinate RMS of the tie measurements reprojected with IGN's shots and IGN's tie coordinates."""
    uv, measured, _ = producer_tie_reprojection(folder, block)
    return float(np.sqrt(np.mean((uv - measured) ** 2)))


def test_adjustment_fits_the_measurements_at_least_as_well_as_the_producer(folder, block, result):
    assert result.converged
    producer = _producer_tie_rms_px(folder, block)
    ties = result.residuals["projection_tie"]
    print(f"tie residual RMS per coordinate: ours {ties.rms_total:.3f} px, producer's solution {producer:.3f} px; "
          f"sigma0 {result.sigma0:.3f}")
    assert ties.n > 14000
    assert ties.rms_total <= producer
    # the declared 0.5 px is pessimistic for these measurements, never optimistic
    assert result.sigma0 < 1.0
    gcps = result.residuals["projection_gcp"]
    assert gcps.n == 20 and gcps.max_abs < GCP_RESIDUAL_MAX_PX


def test_adjusted_shots_stay_within_the_declared_sigma_of_the_producers(block, result):
    imgs, gi = block.images, block.config.gnss_ins
    R_in = imgs.R_b2l @ block.config.mount.R_c2b
    moved_m = np.abs(result.C_l - imgs.position_l)
    turned_deg = geodesic_angle_deg(R_in, result.R_c2l)
    assert np.all(moved_m <= K_SIGMA * np.asarray(gi.position_sigma_m))
    assert np.all(turned_deg <= K_SIGMA * np.linalg.norm(gi.attitude_sigma_deg))


def test_no_boresight_between_the_producers_camera_attitudes_and_the_images(result):
    m = result.mounts[0]
    err = np.asarray(m.boresight_deg)
    sigma = np.sqrt(np.diag(m.boresight_cov_deg2))
    assert np.all(np.abs(err) <= K_SIGMA * sigma), (err, sigma)


def test_iso_adjust_command_on_the_imported_block(folder, tmp_path, capsys):
    import json

    out = tmp_path / "adj"
    assert main(["adjust", str(folder), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    # the declared 0.5 px is pessimistic here (sigma0 0.37): the summary says so, and --a-posteriori scales
    assert "covariances are pessimistic" in printed and "--a-posteriori" in printed
    assert main(["adjust", str(folder), "--out", str(tmp_path / "post"), "--quiet", "--a-posteriori"]) == 0
    prior = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    post = json.loads((tmp_path / "post" / "calibration.json").read_text(encoding="utf-8"))
    assert post["covariance"].startswith("a-posteriori") and prior["covariance"].startswith("a-priori")
    np.testing.assert_allclose(np.array(post["boresight_cov_deg2"]),
                               np.array(prior["boresight_cov_deg2"]) * prior["sigma0"] ** 2, rtol=1e-9)
    assert (out / "eo.csv").is_file() and (out / "calibration.json").is_file()
    assert len((out / "eo.csv").read_text(encoding="utf-8").splitlines()) > 805

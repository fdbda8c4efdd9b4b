"""report.html renders in headless Chromium (Debian's ``chromium``) without errors, with every section and figure.

The page records, once loaded, how many of its figures decoded (``data-figures-loaded`` on <body>) and how many
script or resource errors occurred (``data-errors`` on <html>); ``--dump-dom`` gives the DOM after load, so
Chromium itself says whether each embedded PNG decoded. A screenshot must be a valid, non-blank PNG.
Skipped, with the reason, when no Chromium is installed (``apt-get install -y chromium``).
"""

import re
import shutil
import struct
import subprocess
import zlib

import numpy as np
import pytest

from iso.compare import TruthRecord, compare_methods
from iso.report import comparison_report, write_report
from iso.report.data import mark_misfit
from iso.report.render import SECTIONS
from tests.unit.dg_synthetic import make_dg_flight

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (Debian: apt-get install -y chromium)")
#: Seconds Chromium may take for one page.
TIMEOUT_S = 120
WINDOW = "1200,2400"


def _chromium(tmp_path, *args):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={tmp_path / 'chromium-profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)


def _report(tmp_path):
    flight = make_dg_flight(np.random.default_rng(51), noise=True, n_check=8)
    truth = TruthRecord(flight.boresight_deg, flight.lever_arm_m, flight.R_c2l_true, flight.C_true,
                        bias_deg=np.zeros((len(flight.C_true), 3)))
    comp = compare_methods(flight.block, calibration_truth=truth, methods=("raw", "truth"), quiet=True)
    data = comparison_report(comp)
    # Give the report adjustment-like extras too, so that every figure is drawn.
    data["residuals"] = {"iso": {"projection": {"n": 100, "rms_normalized": 1.0, "edges": np.linspace(-5, 5, 11),
                                                "counts": [0, 1, 5, 14, 30, 30, 14, 5, 1, 0]}}}
    data["flagged"] = [{"method": "iso", "kind": "projection", "image": "1001", "point": "T1", "normalized": 5.2,
                        "reason": "test"}]
    data["bias"]["iso"] = {"time_s": [0.0, 10.0, 20.0], "bias_deg": [[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]],
                           "sigma_deg": [[0.01] * 3] * 3}
    # ... and an adjustment's solve: per-strip GNSS shifts (their figure), the data start, a warning, and a misfit
    unit = {"t0_s": 0.0, "offset_m": [0.1, 0.0, 9.9], "sigma_m": [0.05, 0.05, 0.08]}
    data["adjustments"] = {"iso": {"sigma0": 6.2, "chi2": 3844.0, "dof": 100, "robust": None, "chi2_gaussian": None,
                                   "gnss_shift": {"mode": "strip", "units": {"1": unit, "2": unit}},
                                   "start": {"rounds": 3, "ray_misfit_arcsec": [300.0, 20.0]},
                                   "warnings": ["the GNSS positions disagree with the GCPs"]}}
    mark_misfit(data, "refused", [{"source": "the ISO adjustment", "method": "iso", "sigma0": 6.2, "limit": 5.0,
                                   "diagnosis": "mostly projection_gcp"}], "Rerun with --accept-misfit.")
    return write_report(tmp_path / "result", data)


def _png_pixels_vary(path) -> bool:
    """Decode an 8-bit RGB(A) PNG (no filtering assumptions beyond the standard ones) and check it is not blank."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, width, height, channels = 8, b"", 0, 0, 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6)
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * channels + 1
    assert len(raw) == stride * height
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride)
    # Unfiltered rows (filter type 0) differ between text and background; the filter bytes alone tell little,
    # so look at the raw bytes of the rows: a blank page gives (nearly) one value.
    return len(np.unique(rows[:, 1:])) > 8


def test_html_renders_with_every_section_and_figure(tmp_path):
    paths = _report(tmp_path)
    figures = [k.split(":", 1)[1] for k in paths if k.startswith("figure:")]
    assert len(figures) == 10  # every figure of the report
    result = _chromium(tmp_path, "--dump-dom", paths["html"].as_uri())
    assert result.returncode == 0, result.stderr[-2000:]
    dom = result.stdout
    for sid, heading in SECTIONS:
        assert f'<section id="{sid}">' in dom, f"section {sid} missing from the rendered page"
    for fid in figures:
        assert f'id="figure-{fid}"' in dom
    assert 'id="misfit"' in dom and "REFUSED" in dom
    loaded = re.search(r'data-figures-loaded="(\d+)/(\d+)"', dom)
    assert loaded, "the page's load script did not run"
    assert loaded.group(1) == loaded.group(2) == str(len(figures)), "Chromium could not decode every figure"
    errors = re.search(r'data-errors="(\d+)"', dom)
    assert errors and errors.group(1) == "0", "script or resource errors while rendering"


def test_html_screenshot_is_not_blank(tmp_path):
    paths = _report(tmp_path)
    shot = tmp_path / "shot.png"
    result = _chromium(tmp_path, f"--screenshot={shot}", f"--window-size={WINDOW}", paths["html"].as_uri())
    assert result.returncode == 0 and shot.is_file(), result.stderr[-2000:]
    assert _png_pixels_vary(shot)

"""scripts/monte_carlo.py, the consistency harness of issue 12 (part 5).

Default suite: the script run as a user runs it on 6 small flights (3 seeds of the anshun preset and of the
survey preset, both methods; the direct method cannot resect any survey image, so those 3 flights fail for real)
on a 2-worker Dask cluster: the files it streams, the summary it prints, the failures it records and its exit code;
then ``--resume`` (nothing computed again, an unfinished last line repaired, more flights added, failures retried)
and the refusals. Its per-flight function and its statistics are called directly, without Dask.

Slow suite (``-m slow``): 3000 anshun flights calibrated by ISO, the issue's "Done when": the 3σ coverage of
each boresight axis between 98.5 % and 99.9 %, and the mean boresight NEES in the chi²(3) band. Why 3000 and not
200: with honest covariances 0.27 % of the errors lie beyond 3σ, so of 200 flights none does with probability
0.9973^200 = 58 %, and the coverage is then 100 % > 99.9 %: a 200-flight test of that band fails 93 % of the time
over the three axes with perfect covariances. With 3000 flights it passes 96 % of the time (each axis needs 3 to
45 flights beyond 3σ, 8.1 expected). About 30 minutes on the project's 2-core machine.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "monte_carlo.py"

sys.path.insert(0, str(ROOT / "scripts"))
try:
    import monte_carlo as mc
finally:
    sys.path.remove(str(ROOT / "scripts"))

#: The default run: seeds 0-2 of two presets, both methods (6 flights, 12 records).
PRESETS = ("anshun", "survey")
SEEDS = 3
ARGS = ("--preset", ",".join(PRESETS), "--flights", str(SEEDS), "--method", "both", "--workers", "2")
#: Components recorded per flight: the boresight (ax, ay, az) and the lever arm (x, y, z; σ 1 cm in both presets).
COMPONENTS = 6
#: The slow test: flights, and the issue's band of the 3σ coverage per boresight axis.
SLOW_FLIGHTS = 3000
COVERAGE_3SIGMA = (0.985, 0.999)


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, cwd="/",
                          timeout=timeout)


def _jsonl(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / mc.FLIGHTS_FILE).read_text().splitlines()]


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    pytest.importorskip("dask.distributed")
    out = tmp_path_factory.mktemp("mc") / "run"
    proc = _run(*ARGS, "--out", out)
    return out, proc


def test_the_run_writes_every_flight_and_its_summary(run):
    out, proc = run
    assert proc.returncode == 1, proc.stderr  # the survey flights' direct method failed
    records = _jsonl(out)
    keys = {(r["scenario"], r["method"], r["seed"]) for r in records}
    assert len(records) == len(keys) == 2 * 2 * SEEDS
    ok = [r for r in records if r["status"] == "ok"]
    assert {(r["scenario"], r["method"]) for r in ok} == {("anshun", "iso"), ("anshun", "direct"), ("survey", "iso")}
    for r in ok:
        for q in r["quantities"]:
            e, t, cov = np.array(q["estimate"]), np.array(q["truth"]), np.array(q["cov"])
            np.testing.assert_allclose(q["error"], e - t, atol=1e-15)
            np.testing.assert_allclose(q["sigma"], np.sqrt(np.diag(cov)))
            assert math.isclose(q["nees"], (e - t) @ np.linalg.solve(cov, e - t), rel_tol=1e-9)
        bore = next(q for q in r["quantities"] if q["name"] == "main:boresight")
        from iso.simulate import preset

        np.testing.assert_allclose(bore["truth"], preset(r["scenario"]).mount.boresight_deg)
        assert np.all(np.abs(bore["error"]) < 5 * np.array(bore["sigma"]))
    rows = _csv(out / mc.ERRORS_FILE)
    assert len(rows) == COMPONENTS * len(ok)
    assert {(r["scenario"], r["method"], int(r["seed"])) for r in rows} == \
        {(r["scenario"], r["method"], r["seed"]) for r in ok}
    summary = json.loads((out / mc.SUMMARY_JSON).read_text())["summary"]
    iso = next(s for s in summary if (s["scenario"], s["method"]) == ("anshun", "iso"))
    assert iso["n_ok"] == SEEDS and iso["n_failed"] == 0
    labels = [f"{q['quantity']} {c['component']}" for q in iso["quantities"] for c in q["components"]]
    assert labels[:3] == ["main:boresight ax", "main:boresight ay", "main:boresight az"]
    cov3 = iso["quantities"][0]["components"][0]["coverage"]["3"]
    assert cov3["expected"] == pytest.approx(0.9973, abs=1e-4) and 0 <= cov3["fraction"] <= 1
    text = proc.stdout
    assert "== anshun / iso: 3 flights, 3 ok, 0 failed" in text and "68.27 / 95.45 / 99.73" in text
    assert "NEES (3 dof)" in text and "binomial band for 3 flights" in text
    assert text.rstrip("\n") == (out / mc.SUMMARY_TXT).read_text().rstrip("\n")
    assert f"{2 * SEEDS}/{2 * SEEDS} (100%)" in proc.stderr and "Dask" in proc.stderr


def test_a_failing_flight_is_recorded_counted_and_sets_the_exit_code(run):
    out, proc = run
    failed = [r for r in _jsonl(out) if r["status"] != "ok"]
    assert [(r["scenario"], r["method"]) for r in failed] == [("survey", "direct")] * SEEDS
    for r in failed:
        assert "could be resected" in r["error"] and r["traceback"] and r["quantities"] == []
    rows = _csv(out / mc.FAILURES_FILE)
    assert sorted(int(r["seed"]) for r in rows) == list(range(SEEDS))
    assert all("could be resected" in r["error"] for r in rows)
    assert f"== survey / direct: {SEEDS} flights, 0 ok, {SEEDS} failed" in proc.stdout
    assert "FAILED seed 0: NumericalError: no image of camera 'main' could be resected" in proc.stdout
    assert f"{SEEDS} flight(s) failed" in proc.stderr


def test_resume(run, tmp_path):
    """--resume on a finished run computes nothing (and starts no cluster); an unfinished last line (a killed run)
    is cut off and its flight is done again; more flights are only the new ones; --retry-failed redoes failures."""
    src, _ = run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    before = {name: (out / name).read_bytes() for name in (mc.FLIGHTS_FILE, mc.ERRORS_FILE, mc.FAILURES_FILE)}
    again = _run(*ARGS, "--out", out, "--resume")
    assert again.returncode == 1  # the recorded failures still count
    assert "12 record(s) already in" in again.stderr and "0 flight(s) to compute" in again.stderr
    assert "Dask" not in again.stderr
    assert {name: (out / name).read_bytes() for name in before} == before
    assert _run(*ARGS, "--out", out, "--resume", "--allow-failures").returncode == 0

    # a run killed while writing the record of anshun/iso seed 2: its unfinished line is dropped, the flight redone
    lines = before[mc.FLIGHTS_FILE].decode().splitlines(keepends=True)
    last = next(i for i, line in enumerate(lines)
                if json.loads(line)["method"] == "iso" and json.loads(line)["scenario"] == "anshun"
                and json.loads(line)["seed"] == 2)
    kept = lines[:last] + lines[last + 1:]
    (out / mc.FLIGHTS_FILE).write_text("".join(kept) + lines[last][:40])
    more = _run("--preset", "anshun", "--flights", SEEDS + 1, "--method", "iso", "--workers", 0, "--out", out,
                "--resume")
    assert more.returncode == 0, more.stderr
    assert "2 record(s) already in" in more.stderr and "2 flight(s) to compute" in more.stderr  # seeds 2 and 3
    records = _jsonl(out)  # every line whole again
    assert len(records) == len(kept) + 2
    assert sorted(r["seed"] for r in records if (r["scenario"], r["method"]) == ("anshun", "iso")) == [0, 1, 2, 3]
    errors = _csv(out / mc.ERRORS_FILE)
    assert len(errors) == COMPONENTS * sum(r["status"] == "ok" for r in records)  # rebuilt, then appended

    retry = _run("--preset", "survey", "--flights", 1, "--method", "direct", "--workers", 0, "--out", out,
                 "--resume", "--retry-failed")
    assert retry.returncode == 1 and "1 flight(s) to compute" in retry.stderr
    assert len(_jsonl(out)) == len(records) + 1
    assert len(_csv(out / mc.FAILURES_FILE)) == SEEDS  # the latest record of each flight


def test_a_used_folder_or_other_settings_are_refused(run, tmp_path):
    src, _ = run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    proc = _run(*ARGS, "--out", out)
    assert proc.returncode == 2 and "--resume" in proc.stderr
    proc = _run(*ARGS, "--out", out, "--resume", "--set", "observations.sigma_px=0.7")
    assert proc.returncode == 2 and "other settings" in proc.stderr
    assert _run("--preset", "nowhere", "--flights", 1, "--workers", 0).returncode == 2
    assert _run("--preset", "anshun", "--iso", "no_such_option=1", "--workers", 0).returncode == 2


def test_run_flight_without_dask_estimates_the_gnss_offset():
    """One hard flight (a 2.5 deg-class boresight from an a priori 0, a lever arm 0.5 m off, a 10 m GNSS height
    offset estimated as a block shift), computed in this process: every quantity within 4 sigma of the truth."""
    (rec,) = mc.run_flight({"scenario": "hard-nav-offset", "seed": 0, "methods": ["iso"]})
    assert rec["status"] == "ok", rec["error"]
    q = {x["name"]: x for x in rec["quantities"]}
    assert set(q) == {"main:boresight", "main:lever_arm", "gnss_shift[block]"}
    np.testing.assert_allclose(q["gnss_shift[block]"]["truth"], mc.HARD_GNSS_OFFSET_M, atol=0.02)
    for x in q.values():
        assert np.all(np.abs(x["error"]) < 4 * np.array(x["sigma"])), x


def test_run_flight_records_a_failure_instead_of_raising():
    (rec,) = mc.run_flight({"scenario": "anshun", "seed": 0, "methods": ["iso"],
                            "set": ["observations.sigma_px=-1"]})
    assert rec["status"] == "failed" and "sigma_px" in rec["error"] and rec["quantities"] == []


@pytest.mark.parametrize("grade, drift", [("navigation", "strip"), ("navigation", "walk"), ("mems", "strip"),
                                          ("mems", "walk")])
def test_hard_flights_are_those_of_the_convergence_tests(grade, drift):
    from iso.simulate.hard import hard_settings

    for seed in (0, 1, 7):
        assert mc.hard_settings(seed, grade, drift) == hard_settings(seed, grade, drift)


def test_draw_priors_declares_the_lever_arm_with_an_error_of_its_sigma():
    """The presets declare the true lever arm (so its NEES is ~0.2, not 3); --draw-priors draws the declared one."""
    plain = mc.scenario_settings("anshun", 5)
    drawn = [mc.scenario_settings("anshun", seed, draw_priors=True).mount for seed in range(400)]
    assert plain.mount.lever_arm_error_m == (0.0, 0.0, 0.0)
    err = np.array([m.lever_arm_error_m for m in drawn]) / plain.mount.lever_arm_sigma_m
    assert np.all(np.abs(err.mean(axis=0)) < 0.2) and np.all(np.abs(err.std(axis=0) - 1) < 0.1)
    assert all(m.lever_arm_m == plain.mount.lever_arm_m for m in drawn)  # the truth stays


def test_bands():
    # the exact binomial band against a brute-force count; chi² band against the normal approximation
    n, p = 200, mc.EXPECTED_COVERAGE[3]
    lo, hi = mc.binomial_band(n, p)
    assert (lo, hi) == (0.99, 1.0)  # 0-2 flights beyond 3 sigma: P(>= 3) = 1.8 % < 2.5 %
    pmf = [math.comb(n, k) * p ** k * (1 - p) ** (n - k) for k in range(n + 1)]
    assert sum(pmf[:int(round(lo * n))]) <= 0.025 and sum(pmf[int(round(hi * n)) + 1:]) <= 0.025
    lo, hi = mc.nees_band(200, 3)
    assert lo == pytest.approx(3 - 1.96 * math.sqrt(6 / 200), abs=0.02)
    assert hi == pytest.approx(3 + 1.96 * math.sqrt(6 / 200), abs=0.02)


def test_summary_statistics():
    """Synthetic records: errors z sigma with known z, so coverage and NEES are exact."""
    z = np.array([0.5, -1.5, 2.5, 3.5, 0.0])
    sigma = np.array([2.0, 2.0, 2.0])
    recs = [{"scenario": "s", "method": "iso", "seed": i, "status": "ok", "error": None, "info": {},
             "time_s": {"method": 1.0}, "quantities": [mc._quantity("b", "deg", "xyz", z[i] * sigma, np.zeros(3),
                                                                    np.diag(sigma ** 2))]}
            for i in range(len(z))]
    recs.append({"scenario": "s", "method": "iso", "seed": 9, "status": "failed", "error": "boom",
                 "info": {}, "time_s": {}, "quantities": []})
    (s,) = mc.summarize(recs)
    assert (s["n_flights"], s["n_ok"], s["n_failed"]) == (6, 5, 1) and s["failures"] == [{"seed": 9, "error": "boom"}]
    (q,) = s["quantities"]
    c = q["components"][0]
    assert c["mean_error"] == pytest.approx(2.0 * z.mean()) and c["mean_sigma"] == 2.0
    assert c["rms_error"] == pytest.approx(2.0 * np.sqrt(np.mean(z ** 2)))
    assert c["mean_nees"] == pytest.approx(np.mean(z ** 2))
    assert [c["coverage"][k]["fraction"] for k in "123"] == [0.4, 0.6, 0.8]
    assert q["mean_nees"] == pytest.approx(3 * np.mean(z ** 2)) and q["dof"] == 3
    assert "FAILED seed 9: boom" in mc.format_summary([s])


@pytest.mark.slow
def test_boresight_coverage_and_nees_over_3000_flights(tmp_path):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "mc"
    proc = _run("--preset", "anshun", "--flights", SLOW_FLIGHTS, "--method", "iso", "--workers", 2, "--out", out,
                "--quiet", timeout=4 * 3600)
    assert proc.returncode == 0, proc.stderr
    (s,) = json.loads((out / mc.SUMMARY_JSON).read_text())["summary"]
    assert s["n_ok"] == SLOW_FLIGHTS
    bore = next(q for q in s["quantities"] if q["quantity"] == "main:boresight")
    coverage = {c["component"]: c["coverage"]["3"]["fraction"] for c in bore["components"]}
    assert all(COVERAGE_3SIGMA[0] <= v <= COVERAGE_3SIGMA[1] for v in coverage.values()), (coverage, proc.stdout)
    lo, hi = bore["nees_band"]
    assert lo <= bore["mean_nees"] <= hi, (bore["mean_nees"], (lo, hi), proc.stdout)

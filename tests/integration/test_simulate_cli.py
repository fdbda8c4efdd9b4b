"""``iso simulate`` as a user runs it: projects that ``iso validate`` accepts, byte-identical reruns, the
production flight, and clear exit-2 errors for a broken ``--set``."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from iso.cli import main
from iso.project import load_project
from iso.simulate.presets import PRESETS, preset

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--set", "strips=3", "--set", "images_per_strip=8", "--set", "tie_per_image=60"]


def _iso(*args) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "iso", *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


def test_simulate_then_validate_in_subprocesses(tmp_path):
    out = tmp_path / "cal"
    run = _iso("simulate", "--preset", "anshun", "--seed", "2", *SMALL, "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert "calibration flight" in run.stdout and "GCPs" in run.stdout
    check = _iso("validate", str(out))
    assert check.returncode == 0, check.stderr
    assert "valid" in check.stdout


def test_broken_set_is_one_clear_line_and_exit_2_in_a_subprocess(tmp_path):
    run = _iso("simulate", "--preset", "anshun", "--set", "plan.height_agl_m=-100", "--out", str(tmp_path / "x"))
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "plan.height_agl_m" in lines[0] and "Traceback" not in run.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("item, key", [
    ("plan.side_overlap_pct=100", "plan.side_overlap_pct"),
    ("plan.forward_overlap_pct=120", "plan.forward_overlap_pct"),
    ("mount.boresight_deg=[0, 4, 0]", "mount.boresight_deg"),
    ("gnss.sigma_metres=0.02", "gnss.sigma_metres"),
    ("strips=-1", "plan.strips"),
    ("strips", "strips"),
    ("terrain.relief_m=2000", "terrain.relief_m"),
])
def test_broken_set_exits_2_naming_the_key(tmp_path, capsys, item, key):
    rc = main(["simulate", "--preset", "anshun", "--set", item, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and key in err and len(err.strip().splitlines()) == 1


def test_bad_seed_preset_and_missing_out_exit_2(tmp_path, capsys):
    assert main(["simulate", "--preset", "anshun", "--seed", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "seed" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--preset", "paper", "--out", str(tmp_path / "x")])
    assert exit_.value.code == 2
    capsys.readouterr()
    assert main(["simulate", "--preset", "anshun"]) == 2
    assert "--out" in capsys.readouterr().err


def test_same_seed_same_bytes_and_an_existing_folder_is_refused(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        assert main(["simulate", "--preset", "uav-rtk", "--seed", "7", *SMALL, "--out", str(folder)]) == 0
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 9
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    capsys.readouterr()
    assert main(["simulate", "--preset", "uav-rtk", "--seed", "8", *SMALL, "--out", str(a)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["simulate", "--preset", "uav-rtk", "--seed", "8", *SMALL, "--out", str(a), "--overwrite"]) == 0
    assert (a / "observations.csv").read_bytes() != (b / "observations.csv").read_bytes()
    assert tomllib.loads((a / "truth" / "truth.toml").read_text())["seed"] == 8


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_calibration_and_production_pass_validation(tmp_path, capsys, name):
    for production in (False, True):
        out = tmp_path / f"{name}-{production}"
        args = ["simulate", "--preset", name, *SMALL, "--out", str(out)] + (["--production"] if production else [])
        assert main(args) == 0
        block = load_project(out)
        roles = set(block.points.role.tolist())
        assert roles == ({"check"} if production else {"gcp", "check"})
        assert main(["validate", str(out)]) == 0


def test_print_settings_is_the_toml_of_every_key(capsys):
    assert main(["simulate", "--preset", "survey", "--set", "gnss.sigma_m=0.03", "--print-settings"]) == 0
    printed = tomllib.loads(capsys.readouterr().out)
    expected = preset("survey").to_dict()
    expected["gnss"]["sigma_m"] = [0.03, 0.03, 0.03]
    assert printed == expected


#: Bundled data against a fresh run: every number to this absolute tolerance (m, deg, px), so that last-digit
#: differences between PROJ versions do not matter but any change of the simulator does.
BUNDLED_ATOL = 1e-6
BUNDLED = {"anshun-calibration": [], "anshun-production": ["--production"]}


def _csv_columns(path: Path) -> dict[str, list[str]]:
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(line for line in fh if not line.startswith("#")))
    return {name: [r[k] for r in rows[1:]] for k, name in enumerate(rows[0])}


def _same_numbers(a, b) -> bool:
    import numpy as np

    try:
        return np.allclose(np.array(a, dtype=float), np.array(b, dtype=float), rtol=0.0, atol=BUNDLED_ATOL)
    except ValueError:
        return list(a) == list(b)


def _same_toml(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same_toml(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_same_toml(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return isinstance(b, (int, float)) and abs(a - b) <= BUNDLED_ATOL
    return a == b


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_data_is_what_its_command_makes(tmp_path, name):
    import numpy as np

    from iso.simulate.terrain import read_ply

    bundled = ROOT / "data" / name
    assert main(["simulate", "--preset", "anshun", "--seed", "2005", *BUNDLED[name], "--out", str(tmp_path)]) == 0
    made = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert made == sorted(p.relative_to(bundled) for p in bundled.rglob("*") if p.is_file() and p.name != "README.md")
    for rel in made:
        if rel.suffix == ".csv":
            a, b = _csv_columns(tmp_path / rel), _csv_columns(bundled / rel)
            assert a.keys() == b.keys(), rel
            assert all(_same_numbers(a[k], b[k]) for k in a), rel
        elif rel.suffix == ".toml":
            assert _same_toml(tomllib.loads((tmp_path / rel).read_text()), tomllib.loads((bundled / rel).read_text()))
        else:
            (va, fa, _), (vb, fb, _) = read_ply(tmp_path / rel), read_ply(bundled / rel)
            assert np.array_equal(fa, fb) and np.allclose(va, vb, rtol=0.0, atol=BUNDLED_ATOL)
    assert load_project(bundled).summary()["images"] > 60


def test_oblique_rig_simulates_validates_and_repeats_byte_for_byte(tmp_path, capsys):
    """The whole oblique-rig preset (five cameras, one GNSS/INS record per exposure), as issue 10 uses it."""
    import time

    a, b = tmp_path / "a", tmp_path / "b"
    t0 = time.perf_counter()
    assert main(["simulate", "--preset", "oblique-rig", "--seed", "3", "--out", str(a)]) == 0
    elapsed = time.perf_counter() - t0
    assert "oblique-rig" in capsys.readouterr().out
    assert main(["validate", str(a)]) == 0
    assert "camera(s) nadir, forward, aft, left, right" in capsys.readouterr().out
    block = load_project(a)
    assert 200 <= len(block.images) <= 300 and block.images.n_exposures * 5 == len(block.images)
    assert 50 <= len(block.observations) / len(block.images) <= 100
    assert elapsed < 20.0  # a few seconds on this 2-core machine
    data = tomllib.loads((a / "project.toml").read_text())
    assert [c["name"] for c in data["cameras"]] == ["nadir", "forward", "aft", "left", "right"]
    assert all("mount" in c for c in data["cameras"])
    assert set(tomllib.loads((a / "truth" / "truth.toml").read_text())["cameras"]) == {c["name"] for c in
                                                                                      data["cameras"]}
    assert main(["simulate", "--preset", "oblique-rig", "--seed", "3", "--out", str(b)]) == 0
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 9 and all((a / f).read_bytes() == (b / f).read_bytes() for f in files)


def test_rig_and_error_settings_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["simulate", "--preset", "anshun", *SMALL, "--set", "rig.cameras=[nadir, left-45]",
                 "--set", "rig.boresights_deg=[[0.5, -0.5, 1], [1, 1, -1]]", "--set", "gnss.offset_m=[0, 0, 10]",
                 "--set", "ins.error_form=euler", "--out", str(out)]) == 0
    assert main(["validate", str(out)]) == 0
    capsys.readouterr()
    rc = main(["simulate", "--preset", "anshun", "--set", "rig.cameras=[nadir, up-45]", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "rig.cameras" in err and len(err.strip().splitlines()) == 1

"""Atomic output (issue 12, part 4): every file iso writes appears whole or not at all.

:func:`iso.textio.atomic_output` writes to a temporary file beside the target, fsyncs it and renames it over the
target. Tested here: an exception in the middle of writing (a column that raises after half its rows, a failing
fsync, a failing rename) leaves the earlier file byte-identical and no temporary file behind, for every writer of
iso/project, iso/simulate and iso/importers; a child process killed (SIGKILL) in the middle of writing a large
results file leaves the earlier file intact; an importer that fails leaves no output folder; and no module of those
packages opens a file for writing other than through iso.textio (an AST scan of the source).
"""

from __future__ import annotations

import ast
import hashlib
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import iso.textio as textio
from iso.errors import InputError
from iso.project.csvtable import read_csv_table, write_csv
from iso.project.results import read_calibration
from iso.textio import atomic_folder, atomic_output, atomic_write_bytes, atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "data" / "projects" / "anshun_small"
#: The packages whose every write must go through iso.textio.
ATOMIC_PACKAGES = ("project", "simulate", "importers")
#: Rows of the "large" results file: big enough that the writer has flushed part of it before it fails.
LARGE_ROWS = 200_000
#: Seconds the killed child may take to start writing (importing iso on a busy 2-core machine).
CHILD_START_TIMEOUT_S = 120.0


class Boom(RuntimeError):
    pass


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(textio.TEMP_SUFFIX))


class _RaisingColumn(list):
    """A column that yields its first ``after`` values, then raises: a writer failing in the middle."""

    def __init__(self, values, after: int, folder: Path, seen: list):
        super().__init__(values)
        self.after, self.folder, self.seen = after, folder, seen

    def __iter__(self):
        for i, v in enumerate(list.__iter__(self)):
            if i == self.after:
                # the writer is mid-file: its temporary file exists (and holds the rows flushed so far)
                self.seen.extend((p.name, p.stat().st_size) for p in self.folder.iterdir()
                                 if p.name.endswith(textio.TEMP_SUFFIX))
                raise Boom("the data source failed half-way")
            yield v


# --------------------------------------------------------------------------------------- the primitive
def test_atomic_write_text_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "first\n")
    atomic_write_text(path, "second\n")
    assert path.read_text(encoding="utf-8") == "second\n"
    assert _temp_files(tmp_path) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    atomic_write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"


def test_atomic_output_gives_the_permissions_open_would(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    new = tmp_path / "new.txt"
    atomic_write_text(new, "x")
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask
    old = tmp_path / "old.txt"
    old.write_text("x")
    os.chmod(old, 0o640)
    atomic_write_text(old, "y")
    assert stat.S_IMODE(old.stat().st_mode) == 0o640


def test_atomic_output_writes_through_a_symbolic_link(tmp_path):
    target = tmp_path / "target.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


@pytest.mark.parametrize("where", ["body", "fsync", "replace"])
def test_an_exception_leaves_the_earlier_file_and_no_temporary(tmp_path, monkeypatch, where):
    path = tmp_path / "results.txt"
    path.write_bytes(b"earlier results\n")
    before = _sha(path)
    if where == "fsync":
        monkeypatch.setattr(textio.os, "fsync", _raise(OSError(28, "No space left on device")))
    if where == "replace":
        monkeypatch.setattr(textio.os, "replace", _raise(OSError(13, "Permission denied")))
    with pytest.raises((Boom, OSError)):
        with atomic_output(path) as fh:
            fh.write("half of the new results\n" * 1000)
            if where == "body":
                raise Boom()
    assert _sha(path) == before and _temp_files(tmp_path) == []


def test_keyboard_interrupt_mid_write_leaves_the_earlier_file(tmp_path):
    path = tmp_path / "results.txt"
    path.write_text("earlier\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(path) as fh:
            fh.write("new")
            raise KeyboardInterrupt
    assert path.read_text() == "earlier\n" and _temp_files(tmp_path) == []


def test_atomic_output_refuses_append_and_read_modes(tmp_path):
    for mode in ("a", "r+", "x"):
        with pytest.raises(ValueError):
            with atomic_output(tmp_path / "f", mode):
                pass


def _raise(exc):
    def f(*args, **kwargs):
        raise exc
    return f


# --------------------------------------------------------------------------------------- the writers
def test_a_column_raising_half_way_leaves_the_earlier_csv_byte_identical(tmp_path):
    path = tmp_path / "eo.csv"
    ids = [f"{i:06d}" for i in range(LARGE_ROWS)]
    write_csv(path, ["image", "x"], [ids, ["1.0"] * LARGE_ROWS])
    before = _sha(path)
    seen: list = []
    with pytest.raises(Boom):
        write_csv(path, ["image", "x"], [ids, _RaisingColumn(["2.0"] * LARGE_ROWS, LARGE_ROWS // 2, tmp_path, seen)])
    assert seen and seen[0][1] > 0, "the writer was not in the middle of the file when it failed"
    assert _sha(path) == before and _temp_files(tmp_path) == []
    assert len(read_csv_table(path, ["image", "x"])) == LARGE_ROWS


def _calibration():
    from iso.project.results import Calibration

    return Calibration("iso", [0.001, -0.002, 0.0005], np.eye(3) * 1e-6, [0.1, 0.0, -0.2], np.eye(3) * 1e-4, 1.02,
                       12, True, extra={"camera": "main"})


def _writers(tmp_path):
    """(name, function writing its files into a folder, the files it writes) for every writer of project,
    simulate and importers."""
    from iso.importers.ign import write_ign_project
    from iso.project import load_project, write_project
    from iso.project.attitudes import read_attitude_table, write_attitude_table
    from iso.project.results import write_calibration, write_check_points_csv, write_eo_csv
    from iso.simulate.terrain import write_ply
    from iso.simulate.truth import write_truth

    block = load_project(FIXTURE)
    table = read_attitude_table(_attitude_csv(tmp_path), "opk", "EPSG:32648")
    return [
        ("write_project", lambda f: write_project(f, block, overwrite=True), None),
        ("write_calibration", lambda f: write_calibration(f / "calibration.json", _calibration()),
         ["calibration.json"]),
        ("write_eo_csv", lambda f: write_eo_csv(f / "eo.csv", ["a", "b"], np.ones((2, 3)), np.zeros((2, 3)),
                                                np.ones((2, 3)), np.ones((2, 3))), ["eo.csv"]),
        ("write_check_points_csv", lambda f: write_check_points_csv(f / "check_points.csv", [dict(
            point="C1", method="iso", d_east_m=0.1, d_north_m=0.2, d_up_m=0.3)]), ["check_points.csv"]),
        ("write_attitude_table", lambda f: write_attitude_table(f / "att.csv", table), ["att.csv"]),
        ("write_ply", lambda f: write_ply(f / "t.ply", np.zeros((3, 3)), np.array([[0, 1, 2]])), ["t.ply"]),
        ("write_truth", lambda f: write_truth(f / "truth", _small_flight()), None),
        ("write_ign_project", lambda f: write_ign_project(ROOT / "data" / "ign-borea-23FD1305", f / "ign",
                                                          **IGN_SUBSET), None),
    ]


IGN_SUBSET = dict(opk="dataset_23FD1305_alt_test.OPK", gcps="dataset_GCP_test.app",
                  gcp_measurements="dataset_terrain_test.mes", tie_measurements="dataset_liaisons_test.mes",
                  tie_world=None)


def _attitude_csv(tmp_path: Path) -> Path:
    path = tmp_path / "attitudes_in.csv"
    path.write_text("image,x,y,z,omega_deg,phi_deg,kappa_deg\n1,592800.0,2903600.0,1580.0,0.5,-0.3,91.0\n",
                    encoding="utf-8")
    return path


_FLIGHT = []


def _small_flight():
    if not _FLIGHT:
        from iso.simulate import apply_overrides, preset, simulate

        _FLIGHT.append(simulate(apply_overrides(preset("anshun"), ["plan.strips=1", "plan.images_per_strip=3",
                                                                  "plan.cross_strips=0", "points.tie_per_image=5"]), 1))
    return _FLIGHT[0]


def _all_files(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _sha(p) for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("index", range(8))
def test_every_writer_keeps_the_earlier_files_when_writing_fails(tmp_path, monkeypatch, index):
    """Each writer, run once to make the "earlier results", then again with fsync failing (as on a full disk):
    every earlier file is byte-identical afterwards and no temporary file or folder is left anywhere."""
    name, write, _ = _writers(tmp_path)[index]
    out = tmp_path / "out"
    out.mkdir()
    if name != "write_ign_project":
        write(out)
        earlier = _all_files(out)
        assert earlier, f"{name} wrote nothing"
    else:
        earlier = {}
    calls = []

    def failing_fsync(fd):
        calls.append(fd)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(textio.os, "fsync", failing_fsync)
    with pytest.raises(OSError):
        write(out)
    assert calls, f"{name} does not write through iso.textio"
    assert _all_files(out) == earlier, f"{name} changed the earlier files"
    leftovers = [str(p) for p in out.rglob("*") if p.name.endswith(textio.TEMP_SUFFIX)]
    assert leftovers == [], f"{name} left {leftovers}"


def test_write_project_computes_everything_before_it_writes(tmp_path, monkeypatch):
    """A failure while computing the tables (here: the observations) leaves the whole earlier project as it was,
    not a new project.toml and images.csv beside the old observations."""
    from iso.project import load_project, write_project
    from iso.project import writer

    block = load_project(FIXTURE)
    write_project(tmp_path / "p", block)
    earlier = _all_files(tmp_path / "p")
    monkeypatch.setattr(writer, "_observations_table", _raise(Boom("observations failed")))
    with pytest.raises(Boom):
        write_project(tmp_path / "p", block, overwrite=True)
    assert _all_files(tmp_path / "p") == earlier


def test_a_failing_import_leaves_no_output_folder(tmp_path, monkeypatch):
    from iso.importers import ign

    out = tmp_path / "deep" / "ign"
    monkeypatch.setattr(ign, "_write_rows", _raise(Boom("disk failed half-way")))
    with pytest.raises(Boom):
        ign.write_ign_project(ROOT / "data" / "ign-borea-23FD1305", out, **IGN_SUBSET)
    assert not out.exists() and list(out.parent.iterdir()) == []


def test_atomic_folder_appears_whole_and_refuses_an_existing_folder(tmp_path):
    out = tmp_path / "new"
    with atomic_folder(out) as tmp:
        assert not out.exists()
        (tmp / "a.csv").write_text("x")
    assert (out / "a.csv").read_text() == "x" and [p.name for p in tmp_path.iterdir()] == ["new"]
    with pytest.raises(InputError, match="already exists"):
        with atomic_folder(out):
            pass
    with pytest.raises(Boom):
        with atomic_folder(tmp_path / "other") as tmp:
            (tmp / "half.csv").write_text("x")
            raise Boom()
    assert [p.name for p in tmp_path.iterdir()] == ["new"]


# ------------------------------------------------------------------------------------- no other writes
_WRITE_MODES = set("wax+")
_OPEN_MODULES = ("io", "codecs", "builtins", "gzip", "bz2", "lzma", "os")


def _non_atomic_writes(source: str) -> list[int]:
    """Lines of ``source`` that open a file for writing other than through iso.textio: ``open(..., "w")``,
    ``Path.open("w")``, ``.write_text(``, ``.write_bytes(``, ``np.save*``/``tofile``/``savefig`` on a path."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        if name in ("write_text", "write_bytes", "tofile", "savetxt", "save", "savez", "savez_compressed"):
            lines.append(node.lineno)
        elif name == "open":
            # open(path, mode), io.open(path, mode); a path object's .open(mode)
            function = isinstance(f, ast.Name) or (isinstance(f.value, ast.Name) and f.value.id in _OPEN_MODULES)
            k = 1 if function else 0
            mode = node.args[k] if len(node.args) > k else next(
                (kw.value for kw in node.keywords if kw.arg == "mode"), None)
            if isinstance(mode, ast.Constant) and isinstance(mode.value, str) and _WRITE_MODES & set(mode.value):
                lines.append(node.lineno)
    return lines


def test_no_module_of_project_simulate_importers_writes_a_file_directly():
    found = {}
    for package in ATOMIC_PACKAGES:
        for path in sorted((ROOT / "iso" / package).rglob("*.py")):
            lines = _non_atomic_writes(path.read_text(encoding="utf-8"))
            if lines:
                found[str(path.relative_to(ROOT))] = lines
    assert found == {}, f"files written without iso.textio.atomic_output: {found}"


def test_the_scan_finds_direct_writes():
    src = textwrap.dedent("""
        open(p, "w")
        open(p, mode="ab")
        Path(p).open("w")
        p.write_text("x")
        p.write_bytes(b"x")
        open(p, "rb")
        open(p)
        path.open("a", encoding="utf-8")
        io.open(p, "w")
        path.open()
        gzip.open(p, "rt")
    """)
    assert _non_atomic_writes(src) == [2, 3, 4, 5, 6, 9, 10]


# ----------------------------------------------------------------------------------------- kill -9
_SLOW_WRITER = """
import sys, time
from iso.project.csvtable import write_csv

class Slow(list):
    def __iter__(self):
        for i, v in enumerate(list.__iter__(self)):
            if i == len(self) // 2:
                print("HALF", flush=True)   # the temporary file holds half the rows: kill me now
                time.sleep(600)
            yield v

n = int(sys.argv[2])
ids = [f"{i:06d}" for i in range(n)]
write_csv(sys.argv[1], ["image", "x", "y", "z"], [ids, Slow(["2.0"] * n), ["2.0"] * n, ["2.0"] * n])
"""


def test_sigkill_in_the_middle_of_writing_leaves_the_earlier_results_intact(tmp_path):
    """A child process writes a large eo.csv over an earlier one and is killed (SIGKILL: no cleanup runs) when
    half of it is written: the earlier file is byte-identical and reads as before; only a temporary file that
    nothing reads is left."""
    path = tmp_path / "eo.csv"
    ids = [f"{i:06d}" for i in range(LARGE_ROWS)]
    write_csv(path, ["image", "x", "y", "z"], [ids] + [["1.0"] * LARGE_ROWS] * 3)
    before = _sha(path)
    def mid_write():
        temps = _temp_files(tmp_path)
        assert len(temps) == 1 and (tmp_path / temps[0]).stat().st_size > 0, "not in the middle of writing"

    child = _kill_when(_SLOW_WRITER, [path, LARGE_ROWS], "HALF", CHILD_START_TIMEOUT_S, mid_write)
    assert child.returncode == -signal.SIGKILL
    assert _sha(path) == before
    table = read_csv_table(path, ["image", "x", "y", "z"])
    assert len(table) == LARGE_ROWS and np.all(table.floats("x") == 1.0)


def _kill_when(script: str, args, ready: str, timeout_s: float, check=None) -> subprocess.Popen:
    """Run ``python -c script args``, wait for it to print the line ``ready``, run ``check()`` (assertions about
    the moment), SIGKILL it; the child is killed also when an assertion fails. Returns the dead child."""
    child = subprocess.Popen([sys.executable, "-c", script, *map(str, args)], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        line = _read_line(child, timeout_s)
        assert line == ready, f"the child did not reach {ready!r}: {line!r} {child.stderr.read()[-2000:]}"
        if check is not None:
            check()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return child


def _read_line(child: subprocess.Popen, timeout_s: float) -> str:
    """The child's first stdout line, or "" if it printed none within ``timeout_s`` (or exited)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(child.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if sel.select(timeout=0.5):
            return child.stdout.readline().strip()
        if child.poll() is not None:
            return ""
    return ""


_KILLED_ADJUSTMENT = """
import os, sys, time

real_fsync = os.fsync
def fsync_then_hang(fd):
    real_fsync(fd)
    name = os.readlink(f"/proc/self/fd/{fd}")
    if os.path.basename(name).startswith(".eo.csv."):
        print("WRITING", flush=True)   # eo.csv's temporary file is complete, not yet renamed: kill me now
        time.sleep(600)
os.fsync = fsync_then_hang

from iso.cli import main
sys.exit(main(["adjust", sys.argv[1], "--bias", "none", "--out", sys.argv[2]]))
"""


@pytest.mark.slow
def test_sigkill_of_an_adjustment_leaves_the_earlier_results_intact(tmp_path):
    """``iso adjust`` runs once (the earlier results), then again with other options into the same folder and is
    killed while it writes eo.csv (its temporary file complete, not yet renamed): eo.csv is the earlier one, byte
    for byte, and calibration.json is whole (the earlier one, or the new one if it was written first)."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "iso", "adjust", str(FIXTURE), "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    earlier = {name: _sha(out / name) for name in ("eo.csv", "calibration.json")}
    _kill_when(_KILLED_ADJUSTMENT, [FIXTURE, out], "WRITING", 600.0)
    assert _sha(out / "eo.csv") == earlier["eo.csv"]
    # calibration.json: the earlier one, or (if the adjustment wrote it before eo.csv) the new one, whole
    assert _sha(out / "calibration.json") == earlier["calibration.json"] or read_calibration(out / "calibration.json")
    assert _temp_files(out) != [], "the kill came after eo.csv was renamed"

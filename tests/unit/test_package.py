"""The package itself: light import, version, console entry point, error hierarchy."""

import subprocess
import sys

import pytest

import iso
from iso.errors import InputError, IsoError, NumericalError

HEAVY = ("open3d", "matplotlib")


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return set(out.split())


@pytest.mark.parametrize("statement", ["import iso", "import iso.cli; iso.cli.build_parser()",
                                       "import iso.project, iso.geometry.frames, iso.geometry.camera, iso.adjust, iso.direct"])
def test_heavy_dependencies_stay_out_of_import(statement):
    loaded = _modules_after(statement)
    assert not [m for m in HEAVY if m in loaded], f"{statement!r} imported {[m for m in HEAVY if m in loaded]}"


def test_error_hierarchy():
    assert issubclass(InputError, IsoError) and issubclass(NumericalError, IsoError)
    assert not issubclass(InputError, NumericalError) and not issubclass(NumericalError, InputError)
    err = InputError("not a number", file="images.csv", line=7, column="x")
    assert str(err) == "images.csv:7: column 'x': not a number"
    assert (err.file, err.line, err.column) == ("images.csv", 7, "x")
    assert str(InputError("bad")) == "bad"


def test_console_script_and_module_agree():
    out = subprocess.run([sys.executable, "-m", "iso", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"iso {iso.__version__}"


def test_no_command_is_a_usage_error():
    out = subprocess.run([sys.executable, "-m", "iso"], capture_output=True, text=True)
    assert out.returncode == 2 and "usage: iso" in out.stderr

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
                                       "import iso.project, iso.geometry.frames, iso.geometry.camera, iso.adjust, iso.direct",
                                       "import iso.methods, iso.compare"])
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


def test_a_missing_subcommand_module_is_an_error_naming_it(monkeypatch, capsys):
    from iso import cli

    monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + ("nonexistent",))
    with pytest.raises(cli.CommandModuleError, match=r"the subcommand module iso\.commands\.nonexistent is missing"):
        cli.build_parser()
    assert cli.main(["validate", "."]) == 1
    err = capsys.readouterr().err
    assert "iso: error: the subcommand module iso.commands.nonexistent is missing" in err and "Traceback" not in err


def test_a_broken_subcommand_module_is_an_error_naming_it(monkeypatch, tmp_path):
    import iso.commands
    from iso import cli

    (tmp_path / "broken.py").write_text("import no_such_dependency_of_iso\n", encoding="utf-8")
    (tmp_path / "unregistered.py").write_text("X = 1\n", encoding="utf-8")
    monkeypatch.setattr(iso.commands, "__path__", [*iso.commands.__path__, str(tmp_path)])
    commands = cli.COMMANDS
    for name, what in (("broken", "does not import .*no_such_dependency_of_iso"),
                       ("unregistered", r"has no register\(subparsers\)")):
        monkeypatch.setattr(cli, "COMMANDS", commands + (name,))
        with pytest.raises(cli.CommandModuleError, match=rf"iso\.commands\.{name} {what}") as exc:
            cli.build_parser()
        assert exc.value.name == f"iso.commands.{name}"
        monkeypatch.delitem(sys.modules, f"iso.commands.{name}", raising=False)


@pytest.mark.parametrize("old", sorted(iso.MOVED))
def test_release_0_1_module_names_still_import_with_a_warning(old):
    """Every flat module name of release 0.1 imports, warns that it moved, and gives the new home's objects."""
    import importlib

    new = importlib.import_module(iso.MOVED[old])
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=iso.MOVED[old].replace(".", r"\.")):
        mod = importlib.import_module(old)
    public = [k for k in vars(new) if not k.startswith("_")]
    assert public and all(getattr(mod, k) is getattr(new, k) for k in public)


def test_old_names_do_not_shadow_the_stage_packages():
    """``iso.direct`` and ``iso.georef`` were modules in 0.1 and are packages now: their 0.1 names still resolve."""
    import iso.direct
    import iso.georef

    assert hasattr(iso.direct, "calibrate_direct") and hasattr(iso.georef, "georeference")
    assert "iso.direct" not in iso.MOVED and "iso.georef" not in iso.MOVED


def test_first_failing_names_the_row_that_fails_and_its_own_error():
    from iso.errors import first_failing

    bad = {13, 40}

    def attempt(rows):
        hit = sorted(set(range(100)[rows]) & bad)
        if hit:
            raise InputError(f"row {hit[0]} cannot be converted")

    try:
        attempt(slice(None))
    except InputError as err:
        index, error = first_failing(100, attempt, err)
    assert index in bad and str(error) == f"row {index} cannot be converted"


def test_a_command_line_option_is_called_an_option_not_a_column():
    assert str(InputError("is required", column="--out")) == "option '--out': is required"
    assert str(InputError("not a number", file="points.csv", line=3, column="x")) == \
        "points.csv:3: column 'x': not a number"

"""Tests of iso.project.tomlconfig: the project.toml schema, its defaults, and key lines for messages."""

from __future__ import annotations

import numpy as np
import pytest

from iso.errors import InputError
from iso.project.tomlconfig import key_lines, read_project_toml
from iso.geometry.rotations import R_C2B_NADIR

MINIMAL = """\
format = "iso-project/1"

[camera]
width_px = 100
height_px = 80
focal_px = 90.0
cx_px = 49.5
cy_px = 39.5

[gnss_ins]
position_crs = "EPSG:4979"
attitude = "opk"

[points]
crs = "EPSG:4979"
"""


def _read(tmp_path, text: str, folder: str = "my-flight"):
    (tmp_path / folder).mkdir(exist_ok=True)
    path = tmp_path / folder / "project.toml"
    path.write_text(text, encoding="utf-8")
    return read_project_toml(path)


def _error(tmp_path, text: str) -> InputError:
    with pytest.raises(InputError) as info:
        _read(tmp_path, text)
    return info.value


def test_minimal_project_takes_the_documented_defaults(tmp_path):
    config, several = _read(tmp_path, MINIMAL)
    assert not several
    assert config.name == "my-flight" and config.origin == "auto" and config.output_crs is None
    assert config.report_crs == "EPSG:4979" and config.points_height == "ellipsoidal" and config.sigma_px == 0.5
    assert np.array_equal(config.mount.R_c2b, R_C2B_NADIR)
    assert np.array_equal(config.mount.lever_arm_m, np.zeros(3)) and np.array_equal(config.mount.boresight_deg,
                                                                                    np.zeros(3))
    assert (config.mount.lever_arm_sigma_m, config.mount.boresight_sigma_deg) == (0.01, 3.0)
    g = config.gnss_ins
    assert g.attitude == "opk" and g.attitude_bias == "none"
    assert np.array_equal(g.position_sigma_m, [0.05, 0.05, 0.10])
    assert np.array_equal(g.attitude_sigma_deg, [0.005, 0.005, 0.008])
    cam = config.cameras[0]
    assert cam.name == "main" and cam.k1 == 0.0 and cam.pixel_mm is None


def test_focal_mm_and_explicit_values(tmp_path):
    text = MINIMAL.replace("focal_px = 90.0", "focal_mm = 0.36\npixel_mm = 0.004") + """
[frame]
origin = [26.25, 105.93, 1300.0]
output_crs = "EPSG:4544"

[mount]
nominal = [[1, 0, 0],
           [0, -1, 0],   # the NovAtel "conventional" frame [x forward]
           [0, 0, -1]]
lever_arm_m = [0.1, 0, -0.2]
"""
    config, _ = _read(tmp_path, text)
    assert config.cameras[0].focal_px == pytest.approx(90.0, abs=1e-12)
    assert config.origin == (26.25, 105.93, 1300.0) and config.report_crs == "EPSG:4544"
    assert np.array_equal(config.mount.R_c2b, np.diag([1.0, -1.0, -1.0]))
    assert np.array_equal(config.mount.lever_arm_m, [0.1, 0.0, -0.2])


def test_several_cameras(tmp_path):
    cams = MINIMAL.replace("[camera]", '[[cameras]]\nname = "a"') + """
[[cameras]]
name = "b"
width_px = 200
height_px = 80
focal_px = 90.0
cx_px = 49.5
cy_px = 39.5
"""
    config, several = _read(tmp_path, cams)
    assert several and [c.name for c in config.cameras] == ["a", "b"]
    err = _error(tmp_path, cams.replace("width_px = 200", "width_px = 200\nfocus = 1"))
    assert err.column == "cameras[1].focus" and err.line == cams.split("\n").index("width_px = 200") + 2
    err = _error(tmp_path, cams.replace('name = "b"', 'name = "a"'))
    assert err.column == "cameras[1].name" and "twice" in err.message
    err = _error(tmp_path, cams.replace('name = "b"\n', ""))
    assert err.column == "cameras[1].name" and "needs a name" in err.message
    err = _error(tmp_path, cams.replace("[[cameras]]", "[camera]", 1).replace('name = "a"\n', "", 1))
    assert err.column == "cameras" and "not both" in err.message


@pytest.mark.parametrize("old, new, column, fragment", [
    ('attitude = "opk"', 'attitude = "opk"\nattitude_bias = "drift"', "gnss_ins.attitude_bias", "must be one of"),
    ('attitude = "opk"', 'attitude = "opk"\nposition_sigma_m = [0.05, 0, 0.1]', "gnss_ins.position_sigma_m", "> 0"),
    ('attitude = "opk"', 'attitude = "opk"\nattitude_bias_sigma_deg = -1', "gnss_ins.attitude_bias_sigma_deg",
     ">= 0"),
    ('\ncrs = "EPSG:4979"', '\ncrs = ""', "points.crs", "non-empty"),
    ('\ncrs = "EPSG:4979"', '\ncrs = 4979', "points.crs", "string"),
    ('width_px = 100', 'width_px = 100.5', "camera.width_px", "integer"),
    ('format = "iso-project/1"', 'format = "iso-project/1"\nversion = 2', "version", "unknown key"),
    ('[points]', '[frame]\norigin = "center"\n\n[points]', "frame.origin", '"auto"'),
    ('[points]', '[observations]\nsigma_px = true\n\n[points]', "observations.sigma_px", "finite number"),
    ('[points]', '[mount]\nnominal = [[1, 0], [0, 1]]\n\n[points]', "mount.nominal", "3x3"),
    ('[points]', '[mount]\nboresight_deg = [0, 0, nan]\n\n[points]', "mount.boresight_deg", "finite"),
    ('format = "iso-project/1"', 'format = "iso-project/1"\nmount = 3', "mount", "must be a table"),
])
def test_schema_errors_name_key_and_line(tmp_path, old, new, column, fragment):
    text = MINIMAL.replace(old, new, 1)
    err = _error(tmp_path, text)
    assert err.column == column and fragment in err.message, str(err)
    key = column.rsplit(".", 1)[-1]
    expected = next(i for i, s in enumerate(text.split("\n"), 1) if s.startswith(f"{key} ="))
    assert err.line == expected and err.file.endswith("project.toml")


def test_missing_tables_and_keys(tmp_path):
    err = _error(tmp_path, MINIMAL.replace('format = "iso-project/1"\n', ""))
    assert err.column == "format" and err.line is None
    err = _error(tmp_path, MINIMAL[:MINIMAL.index("[points]")])
    assert "missing table [points]" in err.message
    err = _error(tmp_path, MINIMAL.replace("[camera]", "[lens]"))
    assert err.column == "lens" and err.line == 3
    err = _error(tmp_path, MINIMAL.replace('position_crs = "EPSG:4979"\n', ""))
    assert err.column == "gnss_ins.position_crs" and err.line == MINIMAL.split("\n").index("[gnss_ins]") + 1


def test_key_lines_scanner():
    text = """\
# comment [not] a table
format = "x"   # [frame]
s = '''
[fake]
k = 1
'''
arr = [
  [1, 2],   # ]]] in a comment
  "[3]",
]
[a.b]
c.d = 1
"e f" = 2
[[cams]]
name = "x"
[[cams]]
name = "y"
"""
    lines = key_lines(text)
    assert lines["format"] == 2 and lines["s"] == 3 and lines["arr"] == 7
    assert "fake" not in lines and "fake.k" not in lines and "k" not in lines
    assert lines["a.b"] == 11 and lines["a.b.c.d"] == 12 and lines["a.b.e f"] == 13
    assert lines["cams[0]"] == 14 and lines["cams[0].name"] == 15 and lines["cams[1].name"] == 17


def test_syntax_and_encoding_errors(tmp_path):
    err = _error(tmp_path, MINIMAL.replace("cy_px = 39.5", "cy_px = = 39.5"))
    assert err.line == MINIMAL.split("\n").index("cy_px = 39.5") + 1 and "invalid TOML" in err.message
    (tmp_path / "latin").mkdir()
    (tmp_path / "latin" / "project.toml").write_bytes(MINIMAL.encode() + b'name = "M\xfcnchen"\n')
    with pytest.raises(InputError, match="UTF-8") as info:
        read_project_toml(tmp_path / "latin" / "project.toml")
    assert info.value.line == MINIMAL.count("\n") + 1


RIG = MINIMAL.replace("[camera]", '[[cameras]]\nname = "nadir"') + """
[mount]
lever_arm_m = [0.1, 0.0, 0.05]
boresight_sigma_deg = 2.0

[[cameras]]
name = "forward"
width_px = 100
height_px = 80
focal_px = 120.0
cx_px = 49.5
cy_px = 39.5

[cameras.mount]
nominal = [[0, 0.7071067811865476, -0.7071067811865476], [1, 0, 0], [0, -0.7071067811865476, -0.7071067811865476]]
lever_arm_m = [0.2, 0.0, 0.05]
lever_arm_sigma_m = 0.02

[[cameras]]
name = "aft"
width_px = 100
height_px = 80
focal_px = 120.0
cx_px = 49.5
cy_px = 39.5
"""


def test_per_camera_mounts_take_missing_keys_from_the_top_level_mount(tmp_path):
    config, several = _read(tmp_path, RIG)
    assert several and [c.name for c in config.cameras] == ["nadir", "forward", "aft"]
    top = config.mount
    assert np.array_equal(top.R_c2b, R_C2B_NADIR) and top.boresight_sigma_deg == 2.0
    assert config.mount_of(0) is top and config.mount_of(2) is top  # no table of their own
    fwd = config.mount_of(1)
    assert np.allclose(fwd.R_c2b @ [0, 0, -1], [np.sqrt(0.5), 0, np.sqrt(0.5)])  # looks forward and down
    assert np.array_equal(fwd.lever_arm_m, [0.2, 0.0, 0.05]) and fwd.lever_arm_sigma_m == 0.02
    assert fwd.boresight_sigma_deg == 2.0 and np.array_equal(fwd.boresight_deg, np.zeros(3))  # from [mount]
    assert config.has_camera_mounts
    # Without a top-level [mount], the missing keys take the defaults.
    no_top = RIG.replace("[mount]\nlever_arm_m = [0.1, 0.0, 0.05]\nboresight_sigma_deg = 2.0\n", "")
    config, _ = _read(tmp_path, no_top)
    assert config.mount_of(1).boresight_sigma_deg == 3.0 and config.mount_of(1).lever_arm_sigma_m == 0.02


def test_the_only_camera_s_mount_table_is_the_project_mount(tmp_path):
    text = MINIMAL.replace("[camera]", '[[cameras]]\nname = "only"') + "\n[cameras.mount]\nlever_arm_m = [1, 2, 3]\n"
    config, _ = _read(tmp_path, text)
    assert np.array_equal(config.mount.lever_arm_m, [1.0, 2.0, 3.0]) and config.mounts == (config.mount,)
    err = _error(tmp_path, MINIMAL + "\n[camera.mount]\nlever_arm_m = [1, 2, 3]\n")
    assert err.column == "camera.mount" and "[mount]" in err.message


def test_key_lines_index_a_table_below_an_array_of_tables():
    lines = key_lines(RIG)
    rows = RIG.split("\n")
    assert lines["cameras[1].mount"] == rows.index("[cameras.mount]") + 1
    assert lines["cameras[1].mount.nominal"] == rows.index("[cameras.mount]") + 2
    assert lines["cameras[2].name"] == rows.index('name = "aft"') + 1
    assert lines["mount.lever_arm_m"] == rows.index("lever_arm_m = [0.1, 0.0, 0.05]") + 1
    assert "cameras.mount" not in lines and "cameras.mount.nominal" not in lines


@pytest.mark.parametrize("old, new, column, fragment, line_of", [
    ("lever_arm_sigma_m = 0.02", "lever_arm_sigma_m = 0.02\nboresight = [0, 0, 0]", "cameras[1].mount.boresight",
     "unknown key", "boresight = [0, 0, 0]"),
    ("[[0, 0.7071067811865476, -0.7071067811865476]", "[[0, 0.7071067811865476, 0.7071067811865476]",
     "cameras[1].mount.nominal", "orthonormal", "nominal ="),
    ("nominal = [[0, 0.7071067811865476, -0.7071067811865476], [1, 0, 0], ", "nominal = [[0, 1, 0], ",
     "cameras[1].mount.nominal", "3x3", "nominal ="),
    ("lever_arm_sigma_m = 0.02", "lever_arm_sigma_m = -0.02", "cameras[1].mount.lever_arm_sigma_m", ">= 0",
     "lever_arm_sigma_m = -0.02"),
    ("lever_arm_m = [0.2, 0.0, 0.05]", "lever_arm_m = [0.2, 0.0]", "cameras[1].mount.lever_arm_m", "3 numbers",
     "lever_arm_m = [0.2, 0.0]"),
])
def test_per_camera_mount_errors_name_key_path_and_line(tmp_path, old, new, column, fragment, line_of):
    assert old in RIG
    text = RIG.replace(old, new, 1)
    err = _error(tmp_path, text)
    assert err.column == column and fragment in err.message, str(err)
    start = text.split("\n").index("[cameras.mount]")
    expected = next(i for i, s in enumerate(text.split("\n"), 1) if i > start and s.startswith(line_of))
    assert err.line == expected, str(err)


def test_a_per_camera_mount_must_be_a_table(tmp_path):
    text = RIG.replace('name = "aft"', 'name = "aft"\nmount = "nadir"')
    err = _error(tmp_path, text)
    assert err.column == "cameras[2].mount" and "must be a table" in err.message
    assert err.line == text.split("\n").index('mount = "nadir"') + 1

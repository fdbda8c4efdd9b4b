"""Settings tree, presets and ``--set`` overrides of the simulator (iso/simulate/settings.py, presets.py)."""

import dataclasses
import tomllib

import numpy as np
import pytest

from iso.errors import InputError
from iso.simulate.presets import PAPER_BORESIGHT_DEG, PRESETS, preset
from iso.simulate.overrides import ALIASES, apply_overrides, resolve_key, setting_keys
from iso.simulate.settings import Settings
from iso.simulate.truth import toml_text


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_valid_and_documented(name):
    s = preset(name)
    assert s.preset == name
    doc = PRESETS[name].__doc__
    assert doc and len(doc.split()) > 60  # the assumptions are written down


def test_anshun_is_the_papers_flight():
    s = preset("anshun")
    assert s.plan.height_agl_m == 1500.0 and s.plan.speed_kmh == 170.0 and s.plan.exposure_interval_s == 5.0
    assert s.camera.focal_mm == 83.112 and s.camera.pixel_mm == 0.0068
    assert abs(s.camera.width_px - 7200) < 100 and abs(s.camera.height_px - 5400) < 100
    assert s.mount.boresight_deg == PAPER_BORESIGHT_DEG
    assert s.site.points_crs == "EPSG:32648"
    assert abs(s.site.lat_deg - 26.25) < 0.1 and abs(s.site.lon_deg - 105.93) < 0.1


def test_survey_preset_has_a_navigation_grade_imu():
    assert preset("survey").ins.sigma_deg == (0.005, 0.005, 0.008)


def test_unknown_preset_names_the_presets():
    with pytest.raises(InputError, match="anshun"):
        preset("nope")


def test_overrides_by_alias_dotted_key_and_broadcast():
    s = apply_overrides(preset("anshun"), ["strips=6", "gnss.sigma_m=0.02", "mount.boresight_deg=[1, -2, 0.5]",
                                           "ins.attitude=opk", "plan.alternate=false"])
    assert s.plan.strips == 6
    assert s.gnss.sigma_m == (0.02, 0.02, 0.02)
    assert s.mount.boresight_deg == (1.0, -2.0, 0.5)
    assert s.ins.attitude == "opk" and s.plan.alternate is False
    assert preset("anshun").plan.strips == 4  # the preset itself is untouched


def test_every_alias_resolves_to_a_key():
    keys = setting_keys(Settings())
    assert all(target in keys for target in ALIASES.values())
    assert resolve_key(Settings(), "strips") == "plan.strips"


def test_exposure_interval_and_forward_overlap_exclude_each_other():
    s = apply_overrides(preset("anshun"), ["plan.forward_overlap_pct=60"])
    assert s.plan.forward_overlap_pct == 60.0 and s.plan.exposure_interval_s is None
    s = apply_overrides(s, ["plan.exposure_interval_s=4"])
    assert s.plan.exposure_interval_s == 4.0 and s.plan.forward_overlap_pct is None
    with pytest.raises(InputError) as err:
        apply_overrides(s, ["plan.exposure_interval_s=4", "plan.forward_overlap_pct=60"])
    assert err.value.column == "plan.forward_overlap_pct"
    with pytest.raises(InputError) as err:
        apply_overrides(s, ["plan.exposure_interval_s=none"])
    assert err.value.column == "plan.exposure_interval_s"


@pytest.mark.parametrize("item, key", [
    ("plan.height_agl_m=-5", "plan.height_agl_m"),
    ("height_agl_m=0", "plan.height_agl_m"),
    ("plan.side_overlap_pct=100", "plan.side_overlap_pct"),
    ("plan.forward_overlap_pct=100", "plan.forward_overlap_pct"),
    ("plan.forward_overlap_pct=-1", "plan.forward_overlap_pct"),
    ("mount.boresight_deg=[3.5, 0, 0]", "mount.boresight_deg"),
    ("mount.boresight_deg=-3.01", "mount.boresight_deg"),
    ("plan.strips=0", "plan.strips"),
    ("plan.strips=2.5", "plan.strips"),
    ("plan.strips=true", "plan.strips"),
    ("gnss.sigma_m=[1, 2]", "gnss.sigma_m"),
    ("gnss.sigma_m=-0.1", "gnss.sigma_m"),
    ("gnss.sigma_m=nan", "gnss.sigma_m"),
    ("gnss.crs=EPSG:999999", "gnss.crs"),
    ("ins.attitude=ypr", "ins.attitude"),
    ("observations.blunder_fraction=1", "observations.blunder_fraction"),
    ("plan.alternate=1", "plan.alternate"),
    ("points.tie_min_views=1", "points.tie_min_views"),
    ("dynamics.wind_m_s=60", "dynamics.wind_m_s"),
    ("plan.nonsense=1", "plan.nonsense"),
    ("nonsense.key=1", "nonsense.key"),
    ("strip=4", "strip"),
])
def test_broken_overrides_name_the_key(item, key):
    with pytest.raises(InputError) as err:
        apply_overrides(preset("anshun"), [item])
    assert err.value.column == key
    assert key in str(err.value)


def test_an_item_without_equals_is_an_error():
    with pytest.raises(InputError, match="key=value"):
        apply_overrides(preset("anshun"), ["strips"])


def test_settings_are_frozen():
    s = preset("anshun")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.plan.strips = 3


def test_to_dict_holds_every_set_key_and_is_toml():
    s = apply_overrides(preset("uav-rtk"), ["plan.extra_heights_agl_m=[150, 180]"])
    d = s.to_dict()
    back = tomllib.loads(toml_text(d))
    assert back == d
    n_unset = sum(getattr(getattr(s, k.split(".")[0]), k.split(".")[1]) is None for k in setting_keys(s))
    assert sum(len(v) for v in d.values() if isinstance(v, dict)) == len(setting_keys(s)) - n_unset
    assert back["plan"]["extra_heights_agl_m"] == [150.0, 180.0]


def test_rig_settings_by_override():
    s = apply_overrides(preset("anshun"), [
        "rig.cameras=[nadir, forward-45, left-30]", "rig.names=[n, f, l]",
        "rig.boresights_deg=[[1, -1, 0.5], [0, 0, 2], 1.5]", "rig.lever_arms_m=[[0, 0, 0.1], 0.2, [0, -0.2, 0]]",
        "rig.focal_mm=[50, 80, 80]"])
    assert s.rig.cameras == ("nadir", "forward-45", "left-30") and s.rig.camera_names == ("n", "f", "l")
    assert s.rig.boresights_deg == ((1.0, -1.0, 0.5), (0.0, 0.0, 2.0), (1.5, 1.5, 1.5))
    assert s.rig.lever_arms_m[1] == (0.2, 0.2, 0.2) and s.rig.focal_mm == (50.0, 80.0, 80.0)
    quoted = apply_overrides(preset("anshun"), ['rig.cameras=["nadir", "aft-45"]'])
    assert quoted.rig.cameras == ("nadir", "aft-45") and quoted.rig.camera_names == ("nadir", "aft-45")
    assert apply_overrides(s, ["rig.cameras=[]", "rig.names=[]", "rig.boresights_deg=[]", "rig.lever_arms_m=[]",
                               "rig.focal_mm=[]"]).rig == preset("anshun").rig
    d = s.to_dict()
    assert tomllib.loads(toml_text(d)) == d  # lists of lists survive the TOML of truth.toml and --print-settings


@pytest.mark.parametrize("items, key", [
    (["rig.cameras=[nadir, sideways-45]"], "rig.cameras"),
    (["rig.cameras=[nadir, forward-75]"], "rig.cameras"),
    (["rig.cameras=[nadir, nadir]"], "rig.cameras"),
    (["rig.cameras=[nadir, nadir]", "rig.names=[a, a]"], "rig.names"),
    (["rig.cameras=[nadir, forward-45]", "rig.names=[a, b c]"], "rig.names"),
    (["rig.cameras=[nadir, forward-45]", "rig.boresights_deg=[[0, 0, 0]]"], "rig.boresights_deg"),
    (["rig.cameras=[nadir, forward-45]", "rig.boresights_deg=[[0, 0, 0], [0, 3.5, 0]]"], "rig.boresights_deg"),
    (["rig.cameras=[nadir, forward-45]", "rig.boresights_deg=[[0, 0, 0], [0, 0]]"], "rig.boresights_deg"),
    (["rig.cameras=[nadir, forward-45]", "rig.lever_arms_m=[[0, 0, 0], [0, 0, 99]]"], "rig.lever_arms_m"),
    (["rig.cameras=[nadir, forward-45]", "rig.focal_mm=[50, 0]"], "rig.focal_mm"),
    (["rig.focal_mm=[50]"], "rig.focal_mm"),
    (["rig.boresights_deg=7"], "rig.boresights_deg"),
    (["ins.error_form=quaternion"], "ins.error_form"),
    (["gnss.offset_m=[0, 0, 2000]"], "gnss.offset_m"),
    (["mount.nominal=oblique"], "mount.nominal"),
])
def test_broken_rig_and_error_settings_name_the_key(items, key):
    with pytest.raises(InputError) as err:
        apply_overrides(preset("anshun"), items)
    assert err.value.column == key, str(err.value)


def test_new_settings_default_to_the_old_behaviour_and_stay_out_of_compact_dicts():
    s = preset("anshun")
    assert s.gnss.offset_m == (0.0, 0.0, 0.0) and s.ins.error_form == "body" and s.rig.cameras == ()
    assert s.mount.nominal == "nadir"
    compact = s.to_dict(compact=True)
    assert "rig" not in compact and "offset_m" not in compact["gnss"] and "error_form" not in compact["ins"]
    on = apply_overrides(s, ["gnss.offset_m=[0, 0, 10]", "ins.error_form=euler", "rig.cameras=[nadir]"]).to_dict(
        compact=True)
    assert on["gnss"]["offset_m"] == [0.0, 0.0, 10.0] and on["ins"]["error_form"] == "euler"
    assert on["rig"]["cameras"] == ["nadir"]
    assert apply_overrides(s, ["mount.nominal=left-20"]).mount.nominal == "left-20"


def test_oblique_rig_preset_is_a_five_camera_oblique_rig():
    from iso.simulate.plan import mount_matrix

    s = preset("oblique-rig")
    assert s.rig.cameras == ("nadir", "forward-45", "aft-45", "left-45", "right-45")
    assert len(set(s.rig.boresights_deg)) == 5
    assert all(1.0 <= abs(a) <= 2.0 for b in s.rig.boresights_deg for a in b)
    assert all(0.03 <= max(abs(x) for x in lever) <= 0.5 for lever in s.rig.lever_arms_m)
    assert s.plan.strips * s.plan.images_per_strip * len(s.rig.cameras) >= 200
    tilt = [np.degrees(np.arccos((mount_matrix(m) @ [0, 0, -1.0])[2])) for m in s.rig.cameras]
    np.testing.assert_allclose(tilt, [0, 45, 45, 45, 45], atol=1e-9)

"""Keys: one family per variable kind, described in words, inserted with the right type, checked against graphs."""

import gtsam
import numpy as np
import pytest

from iso.errors import InputError
from iso.adjust.keys import (KEY_FAMILIES, bias_key, boresight_key, calibration_key, check_graph_keys, describe_key,
                      gnss_drift_key, gnss_shift_key, insert_value, key_index, keys_of, lever_arm_key, parse_key,
                      point_key, pose_key)

MAKERS = {
    "pose": pose_key, "boresight": boresight_key, "lever_arm": lever_arm_key, "bias": bias_key,
    "gnss_shift": gnss_shift_key, "gnss_drift": gnss_drift_key, "point": point_key, "calibration": calibration_key,
}


def test_every_family_has_a_maker_and_distinct_letters():
    assert set(MAKERS) == set(KEY_FAMILIES)
    letters = [f.letter for f in KEY_FAMILIES.values()]
    assert len(set(letters)) == len(letters)


def test_keys_are_distinct_across_families_and_indices():
    keys = {MAKERS[name](i) for name in MAKERS for i in (0, 1, 7, 123456)}
    assert len(keys) == len(MAKERS) * 4


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_parse_round_trip(name):
    for i in (0, 3, 2**40):
        family, index = parse_key(MAKERS[name](i))
        assert family.name == name and index == i
        assert key_index(MAKERS[name](i), name) == i


def test_keys_are_gtsam_symbols():
    assert pose_key(3) == gtsam.symbol("x", 3)
    assert point_key(12) == gtsam.symbol("p", 12)
    assert boresight_key(np.int64(1)) == gtsam.symbol("b", 1)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_arithmetic_keys_equal_gtsam_symbol_per_family(name):
    # the keys are computed as (ord(letter) << 56) | index: every family, small and large indices, both makers
    letter = KEY_FAMILIES[name].letter
    indices = np.array([0, 1, 9, 255, 256, 65537, 2**31, 2**40 + 5, 2**56 - 1], dtype=np.int64)
    expected = [int(gtsam.symbol(letter, int(i))) for i in indices]
    assert [MAKERS[name](int(i)) for i in indices] == expected
    assert keys_of(name, indices) == expected
    assert keys_of(name, indices.astype(np.uint32)[:6]) == expected[:6]
    assert all(type(k) is int for k in keys_of(name, indices))
    assert keys_of(name, np.zeros(0, dtype=np.int64)) == []


@pytest.mark.parametrize("bad", [np.array([0, -1]), np.array([1.0]), np.array([True]), np.array([2**56])])
def test_keys_of_bad_indices_is_input_error(bad):
    with pytest.raises(InputError, match="ind"):
        keys_of("pose", bad)
    with pytest.raises(InputError, match="unknown key family"):
        keys_of("poses", [0])


@pytest.mark.parametrize("bad", [-1, 1.0, True, "3", None, 2**56])
def test_bad_index_is_input_error(bad):
    with pytest.raises(InputError, match="index"):
        pose_key(bad)


def test_describe_key():
    assert describe_key(pose_key(3)) == "pose of image 3 (x3)"
    assert describe_key(boresight_key(0)) == "boresight of camera 0 (b0)"
    assert describe_key(bias_key(5)) == "attitude-bias state 5 (g5)"
    assert describe_key(point_key(2), {"point": ["A", "B", "GCP7"]}) == "ground point 2 'GCP7' (p2)"
    assert "not an iso key" in describe_key(gtsam.symbol("z", 1))
    assert "not an iso key" in describe_key(42)


def test_key_index_rejects_other_family():
    with pytest.raises(InputError, match="pose of image 2"):
        key_index(pose_key(2), "point")


def test_insert_value_uses_the_family_type():
    v = gtsam.Values()
    insert_value(v, pose_key(0), gtsam.Pose3())
    insert_value(v, boresight_key(0), gtsam.Rot3())
    insert_value(v, point_key(0), [1.0, 2.0, 3.0])
    insert_value(v, bias_key(0), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(v.atPoint3(point_key(0)), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(v.atVector(bias_key(0)), [0.1, 0.2, 0.3])
    # The point must be a Point3 (a PriorFactorPoint3 works on it), the bias a Vector (BetweenFactorVector).
    prior = gtsam.PriorFactorPoint3(point_key(0), np.zeros(3), gtsam.noiseModel.Unit.Create(3))
    assert prior.error(v) == pytest.approx(0.5 * 14.0)
    between = gtsam.BetweenFactorVector(bias_key(0), bias_key(0), np.zeros(3), gtsam.noiseModel.Unit.Create(3))
    assert between.error(v) == 0.0


def test_insert_value_rejects_duplicates_and_wrong_types():
    v = gtsam.Values()
    insert_value(v, pose_key(4), gtsam.Pose3())
    with pytest.raises(InputError, match=r"duplicated key: pose of image 4 \(x4\)"):
        insert_value(v, pose_key(4), gtsam.Pose3())
    with pytest.raises(InputError, match="needs a gtsam.Pose3"):
        insert_value(v, pose_key(5), np.eye(4))
    with pytest.raises(InputError, match="3 finite numbers"):
        insert_value(v, point_key(0), [1.0, np.nan, 0.0])
    with pytest.raises(InputError, match="only iso keys"):
        insert_value(v, 42, gtsam.Pose3())


def _prior(key):
    return gtsam.PriorFactorPoint3(key, np.zeros(3), gtsam.noiseModel.Unit.Create(3))


def test_check_graph_keys_missing_key_is_named():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(_prior(point_key(0)))
    graph.add(gtsam.BetweenFactorPose3(pose_key(1), pose_key(7), gtsam.Pose3(), gtsam.noiseModel.Unit.Create(6)))
    v = gtsam.Values()
    insert_value(v, point_key(0), np.zeros(3))
    insert_value(v, pose_key(1), gtsam.Pose3())
    with pytest.raises(InputError, match=r"factor 1 references pose of image 7 \(x7\).*missing key"):
        check_graph_keys(graph, v)


def test_check_graph_keys_duplicated_key_in_a_factor():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.BetweenFactorVector(bias_key(2), bias_key(2), np.zeros(3), gtsam.noiseModel.Unit.Create(3)))
    v = gtsam.Values()
    insert_value(v, bias_key(2), np.zeros(3))
    with pytest.raises(InputError, match=r"attitude-bias state 2 \(g2\) more than once"):
        check_graph_keys(graph, v)


def test_check_graph_keys_unused_variable():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(_prior(point_key(0)))
    v = gtsam.Values()
    insert_value(v, point_key(0), np.zeros(3))
    insert_value(v, boresight_key(1), gtsam.Rot3())
    with pytest.raises(InputError, match=r"no factor constrains boresight of camera 1 \(b1\)"):
        check_graph_keys(graph, v)
    check_graph_keys(graph, v, allow_unused=True)  # accepted when asked


def test_check_graph_keys_accepts_a_consistent_graph():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(_prior(point_key(0)))
    v = gtsam.Values()
    insert_value(v, point_key(0), np.ones(3))
    check_graph_keys(graph, v)


def test_check_graph_keys_wrong_value_type_is_named():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorVector(bias_key(1), np.zeros(3), gtsam.noiseModel.Unit.Create(3)))
    v = gtsam.Values()
    v.insertPoint3(bias_key(1), np.zeros(3))  # the wrong way: a bias state is a Vector
    with pytest.raises(InputError, match=r"attitude-bias state 1 \(g1\) must hold a Vector"):
        check_graph_keys(graph, v)

"""Tests of iso.project.block's rig data model: per-camera mounts of ProjectConfig and the exposures of Images."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from iso.project.block import GnssInsSettings, Images, Mount, ProjectConfig
from iso.geometry.camera import Camera
from iso.errors import InputError
from iso.geometry.rotations import R_C2B_NADIR

CAM_A = Camera("a", 100, 80, 90.0, 49.5, 39.5)
CAM_B = Camera("b", 100, 80, 120.0, 49.5, 39.5)
MOUNT = Mount(R_c2b=R_C2B_NADIR, lever_arm_m=np.array([0.1, 0.0, 0.2]))
OBLIQUE = Mount(R_c2b=np.diag([1.0, -1.0, -1.0]), lever_arm_m=np.array([0.3, 0.0, 0.1]), boresight_sigma_deg=1.0)


def _config(cameras=(CAM_A,), **kw) -> ProjectConfig:
    return ProjectConfig(name="t", cameras=cameras, mount=MOUNT, gnss_ins=GnssInsSettings(), **kw)


def test_mounts_default_to_the_top_level_mount():
    one, two = _config(), _config((CAM_A, CAM_B))
    assert one.mounts == (MOUNT,) and one.mount_of(0) is one.mount
    assert len(two.mounts) == 2 and all(m is two.mount for m in two.mounts)
    assert not two.has_camera_mounts


def test_per_camera_mounts_and_mount_of():
    config = _config((CAM_A, CAM_B), mounts=(MOUNT, OBLIQUE))
    assert config.mount_of(0) is MOUNT and config.mount_of(np.int64(1)) is OBLIQUE
    assert config.has_camera_mounts
    assert config.mount is MOUNT  # the top-level [mount] stays what it was


def test_replace_follows_the_top_level_mount_where_a_camera_inherits_it():
    config = _config((CAM_A, CAM_B), mounts=(MOUNT, OBLIQUE))
    fixed = dataclasses.replace(MOUNT, boresight_sigma_deg=0.0)
    again = dataclasses.replace(config, mount=fixed)
    assert again.mount_of(0) is fixed and again.mount_of(1) is OBLIQUE
    # A single camera, as existing code changes it, and a second camera added by replace.
    single = dataclasses.replace(_config(), mount=fixed)
    assert single.mounts == (fixed,) and single.mount_of(0).boresight_sigma_deg == 0.0
    wider = dataclasses.replace(_config(), cameras=(CAM_A, CAM_B))
    assert wider.mounts == (MOUNT, MOUNT) and wider.mount_of(1) is wider.mount
    # An explicit replacement of the mounts is kept.
    explicit = dataclasses.replace(wider, mounts=(OBLIQUE, MOUNT))
    assert explicit.mount_of(0) is OBLIQUE


def test_mount_equality_is_by_value():
    assert MOUNT == Mount(R_c2b=R_C2B_NADIR.copy(), lever_arm_m=[0.1, 0.0, 0.2])
    assert MOUNT != OBLIQUE and MOUNT != dataclasses.replace(MOUNT, lever_arm_sigma_m=0.02)


def test_bad_mounts_are_refused():
    with pytest.raises(InputError, match="one per camera"):
        _config((CAM_A, CAM_B), mounts=(MOUNT,))
    with pytest.raises(InputError, match="one camera has one mount"):
        _config(mounts=(OBLIQUE,))
    with pytest.raises(InputError, match="must be a Mount"):
        _config((CAM_A, CAM_B), mounts=(MOUNT, "nadir"))


def _images(n=6, camera=None, exposure=None, time_s=None, strip=None) -> Images:
    camera = np.zeros(n, np.int64) if camera is None else np.asarray(camera)
    return Images(ids=np.array([f"I{i}" for i in range(n)], dtype=object),
                  time_s=np.arange(n, dtype=float) if time_s is None else np.asarray(time_s, dtype=float),
                  strip=np.array(["1"] * n, dtype=object) if strip is None else np.asarray(strip, dtype=object),
                  camera=camera, position_l=np.zeros((n, 3)), lat_lon_h=np.zeros((n, 3)), angles_deg=np.zeros((n, 3)),
                  R_b2l=np.tile(np.eye(3), (n, 1, 1)), sigma_position_m=np.ones((n, 3)),
                  sigma_attitude_deg=np.ones((n, 3)), exposure=exposure)


def test_every_image_is_its_own_exposure_by_default():
    images = _images()
    np.testing.assert_array_equal(images.exposure, np.arange(6))
    assert images.exposure.dtype == np.int64 and not images.exposure.flags.writeable
    assert images.n_exposures == 6
    np.testing.assert_array_equal(images.exposure_rows, np.arange(6))


def test_rig_exposures_and_their_reference_rows():
    images = _images(camera=[0, 1, 2, 0, 1, 2], exposure=[0, 0, 0, 1, 1, 1], time_s=[5, 5, 5, 9, 9, 9])
    assert images.n_exposures == 2
    np.testing.assert_array_equal(images.exposure_rows, [0, 3])
    # An exposure may lack a camera; its reference row is its first row.
    images = _images(n=5, camera=[1, 2, 0, 1, 2], exposure=[0, 0, 1, 1, 1], time_s=[5, 5, 9, 9, 9])
    np.testing.assert_array_equal(images.exposure_rows, [0, 2])


@pytest.mark.parametrize("kw, fragment", [
    (dict(camera=[0, 1, 0, 1, 0, 1], exposure=[1, 1, 0, 0, 2, 2], time_s=[1, 1, 0, 0, 2, 2]), "order of first"),
    (dict(camera=[0, 1, 0, 1, 0, 1], exposure=[0, 0, 2, 2, 3, 3], time_s=[0, 0, 2, 2, 3, 3]), "order of first"),
    (dict(camera=[0, 0, 0, 1, 0, 1], exposure=[0, 0, 1, 1, 2, 2], time_s=[0, 0, 1, 1, 2, 2]), "same camera"),
    (dict(camera=[0, 1, 0, 1, 0, 1], exposure=[0, 0, 1, 1, 2, 2], time_s=[0, 0.5, 1, 1, 2, 2]), "time_s"),
    (dict(camera=[0, 1, 0, 1, 0, 1], exposure=[0, 0, 1, 1, 2, 2], time_s=[0, 0, 1, 1, 2, 2],
          strip=["1", "1", "1", "2", "2", "2"]), "strip"),
    (dict(exposure=[0, 1, 2]), "6 integers"),
    (dict(exposure=np.zeros(6)), "integers"),
])
def test_bad_exposures_are_refused(kw, fragment):
    with pytest.raises(InputError, match=fragment):
        _images(**kw)

"""Starting values from the data (iso.adjust.start): its pieces exact on noise-free geometry, and on simulated
flights a start inside the range where the adjustment converges, or a clear error where the mount is wrong."""

import dataclasses

import numpy as np
import pytest

from iso.adjust.init import initial_state
from iso.adjust.layout import make_layout
from iso.adjust.options import AdjustOptions
from iso.adjust.start import data_start, intersect, wahba
from iso.errors import InputError
from iso.geometry.rotations import exp_so3, geodesic_angle_deg
from iso.simulate import apply_overrides, preset, simulate
from iso.simulate.plan import MOUNT_MATRICES

#: Rounding of the closed forms (rad, m).
EXACT_RAD = 1e-10
EXACT_M = 1e-6
#: What the start must reach to hand the adjustment a linear problem: the boresight within this of the truth (deg)
#: from an a priori error of up to 2.5 deg per axis, and the rays' median misfit down by this factor at least.
START_BORESIGHT_DEG = 0.5
MISFIT_REDUCTION = 3.0


def test_wahba_turns_rays_onto_directions():
    rng = np.random.default_rng(2)
    R_true = exp_so3(rng.normal(size=(3, 3)))
    r = rng.normal(size=(3, 40, 3))
    r /= np.linalg.norm(r, axis=2, keepdims=True)
    v = np.einsum("nij,nkj->nki", R_true, r)
    image = np.repeat(np.arange(3), 40)
    R = wahba(image, v.reshape(-1, 3), r.reshape(-1, 3), np.ones(120), 3, np.tile(np.eye(3), (3, 1, 1)),
              np.zeros(3))
    assert max(geodesic_angle_deg(R[i], R_true[i]) for i in range(3)) < np.degrees(EXACT_RAD)
    # the prior decides an image without rays
    R_prior = exp_so3(rng.normal(size=(2, 3)))
    R = wahba(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), 2, R_prior, np.ones(2))
    assert max(geodesic_angle_deg(R[i], R_prior[i]) for i in range(2)) < np.degrees(EXACT_RAD)


def test_intersect_meets_rays_and_holds_parallel_ones_at_the_prior_height():
    X = np.array([[10.0, -5.0, 2.0], [0.0, 0.0, 0.0]])
    C = np.array([[0.0, 0.0, 100.0], [30.0, 10.0, 100.0], [0.0, 0.0, 100.0], [0.0, 0.0, 100.0]])
    point = np.array([0, 0, 1, 1])
    d = np.vstack([X[0] - C[0], X[0] - C[1], X[1] - C[2], X[1] - C[3]])  # point 1: two identical rays
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = intersect(C, d, point, 2, np.ones(4), z_prior=-7.0)
    # rays 18 deg apart: the prior of 1e-3 of the information moves the point by ~4% of its 9 m above the prior
    assert np.abs(out[0] - X[0]).max() < 0.05 * 9.0
    assert np.abs(intersect(C, d, point, 2, np.ones(4), z_prior=None)[0] - X[0]).max() < EXACT_M
    # the degenerate one sits on the prior height, on its ray (the 1e-9 ridge pulls it by 2e-6 relative)
    assert out[1][2] == pytest.approx(-7.0, abs=1e-4)
    assert np.abs(out[1][:2]).max() < EXACT_M


def _start(settings, seed):
    flight = simulate(settings, seed)
    layout = make_layout(flight.block, AdjustOptions())
    state, _ = initial_state(flight.block, layout)
    return flight, data_start(flight.block, layout, state)


@pytest.mark.parametrize("name, extra", [("anshun", []), ("uav-rtk", ["ins.sigma_deg=[0.8,0.8,0.8]"])])
def test_the_start_brings_a_boresight_of_degrees_near_the_truth(name, extra):
    for seed, boresight in ((1, [2.5, -2.4, 2.3]), (2, [-1.83, -1.94, 0.33])):
        settings = apply_overrides(preset(name), [f"mount.boresight_deg={boresight}"] + extra)
        flight, start = _start(settings, seed)
        err = start.boresight_deg["main"] - np.asarray(boresight)
        assert np.abs(err).max() < START_BORESIGHT_DEG, err
        assert start.misfit_arcsec[1] * MISFIT_REDUCTION < start.misfit_arcsec[0]


def test_the_start_measures_a_gnss_height_offset():
    settings = apply_overrides(preset("anshun"), ["gnss.offset_m=[0,0,15]"])
    _, start = _start(settings, 3)
    o = start.gnss_offset
    assert o.n_gcps >= 10
    assert abs(o.offset_m[2] - 15.0) < 3.0 * o.sigma_m[2] + 1.0


def test_a_mount_the_images_contradict_is_refused():
    """The project declares the image x axis forward; the camera was mounted image top forward (90 deg about the
    optical axis): no boresight of a few degrees explains that."""
    flight = simulate(preset("anshun"), 1)
    block = flight.block
    config = dataclasses.replace(block.config, mount=dataclasses.replace(
        block.config.mount, R_c2b=MOUNT_MATRICES["nadir-x-forward"]))
    block = dataclasses.replace(block, config=config)
    layout = make_layout(block, AdjustOptions())
    state, _ = initial_state(block, layout)
    with pytest.raises(InputError, match="nominal mount"):
        data_start(block, layout, state)

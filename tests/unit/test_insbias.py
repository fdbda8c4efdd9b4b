"""The one INS-bias kernel (iso/direct/insbias.py) and the two places that use it agree."""

import numpy as np
import pytest

from iso.direct import ins_bias_nuisance
from iso.errors import InputError
from iso.georef import AttitudeBias
from iso.direct.insbias import bias_kernel

#: Kernels are sums of products of the inputs: equal to rounding, rad^2.
KERNEL_ATOL_RAD2 = 1e-18

TIME_S = np.array([0.0, 5.0, 10.0, 200.0, 205.0, 400.0])
STRIP = np.array(["1", "1", "1", "2", "2", "3"])
SIGMA_RAD, WALK_RAD = np.radians(0.002), np.radians(0.0001)


def test_random_walk_kernel_is_start_spread_plus_walk_to_the_earlier_image():
    K = bias_kernel("random-walk", SIGMA_RAD, WALK_RAD, TIME_S, STRIP, 0.0)
    assert K[0, 0] == pytest.approx(SIGMA_RAD ** 2, rel=1e-15)
    assert K[3, 5] == pytest.approx(SIGMA_RAD ** 2 + WALK_RAD ** 2 * 200.0, rel=1e-15)
    assert np.allclose(K, K.T, rtol=0, atol=KERNEL_ATOL_RAD2)
    assert np.all(np.linalg.eigvalsh(K) > 0)


def test_strip_kernel_correlates_only_within_a_strip():
    K = bias_kernel("strip", SIGMA_RAD, WALK_RAD, TIME_S, STRIP, 0.0)
    assert K[0, 2] == pytest.approx(SIGMA_RAD ** 2) and K[2, 3] == 0.0 and K[5, 5] == pytest.approx(SIGMA_RAD ** 2)


@pytest.mark.parametrize("model", ["strip", "random-walk"])
def test_direct_states_and_georef_kernel_give_the_same_covariance(model):
    gain, cov = ins_bias_nuisance(model, 0.002, 0.0001, TIME_S, STRIP, 0.0)
    per_image = np.einsum("iaq,qr,jbr->ijab", gain, cov, gain)  # (N, N, 3, 3)
    bias = AttitudeBias(model, SIGMA_RAD, WALK_RAD, TIME_S, STRIP)
    K = bias.kernel(np.arange(len(TIME_S)))
    assert np.allclose(per_image, K[:, :, None, None] * np.eye(3), rtol=0, atol=KERNEL_ATOL_RAD2)


def test_an_unknown_model_and_a_time_before_the_walk_are_errors():
    with pytest.raises(InputError, match="unknown attitude bias model"):
        bias_kernel("gauss-markov", SIGMA_RAD, WALK_RAD, TIME_S, STRIP, 0.0)
    with pytest.raises(InputError, match="precedes"):
        bias_kernel("random-walk", SIGMA_RAD, WALK_RAD, TIME_S, STRIP, 10.0)

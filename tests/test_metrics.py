import numpy as np
import pytest

from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows import DCNF
from sb3_slil.metrics import (
    emd,
    gaussian_emd_floor,
    latent_emd,
    latent_marginal_w1_sum,
    marginal_latent_emd,
    marginal_w1_sum,
    marginal_w1_sum_floor,
    mode_frequencies,
    scaled_return,
    test_log_likelihood,
)


def test_scaled_return_maps_expert_to_one_and_random_to_zero():
    np.testing.assert_allclose(scaled_return([10.0, -2.0, 4.0], expert_return=10.0, random_return=-2.0),
                               [1.0, 0.0, 0.5])


def test_emd_of_a_shift_is_the_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(300, 3))
    assert emd(a, a) == pytest.approx(0.0, abs=1e-6)
    assert emd(a, a + np.array([2.0, 0.0, 0.0])) == pytest.approx(2.0, rel=1e-6)


def test_emd_subsamples_large_clouds():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5000, 2)), rng.normal(size=(5000, 2)) + 1.0
    assert emd(a, b, n_points=300) == pytest.approx(np.sqrt(2), rel=0.15)


def test_latent_emd_is_small_for_the_identity_flow():
    import torch

    flow = DCNF(2, hidden_dims=(4,), device="cpu")
    for p in flow.func.parameters():
        torch.nn.init.zeros_(p)
    rng = np.random.default_rng(1)
    gaussian = rng.standard_normal((1500, 2))
    assert latent_emd(flow, gaussian, n_points=1500) < 0.15
    assert latent_emd(flow, gaussian * 3 + 2, n_points=1500) > 2.0
    expected = -0.5 * (gaussian**2).sum(1).mean() - np.log(2 * np.pi)
    assert test_log_likelihood(flow, gaussian) == pytest.approx(expected, rel=1e-4)


def test_mode_frequencies():
    np.testing.assert_allclose(mode_frequencies([0, 1, 1, 3, -1], 4), [0.25, 0.5, 0.0, 0.25])
    np.testing.assert_allclose(mode_frequencies([-1, -1], 2), [0.0, 0.0])
    with pytest.raises(SLILInputError, match="mode 4 is out of range for a task with 4 modes"):
        mode_frequencies([0, 4], 4)  # bincount would have silently grown a fifth mode


def test_gaussian_floor_grows_with_dimension_and_marginal_emd_sees_a_shift():
    import torch

    assert gaussian_emd_floor(1, 500) < gaussian_emd_floor(8, 500)
    flow = DCNF(3, hidden_dims=(4,), device="cpu")
    for p in flow.func.parameters():
        torch.nn.init.zeros_(p)
    rng = np.random.default_rng(2)
    assert marginal_latent_emd(flow, rng.standard_normal((4000, 3)), n_points=4000) < 0.05
    assert marginal_latent_emd(flow, rng.standard_normal((4000, 3)) + 1.0, n_points=4000) > 0.9


def test_table1_estimator_reproduces_the_perfect_flow_floors():
    """Sum of per-dimension W1 to N(0, 1) at 2000 points: a perfect flow scores about 0.44 in 11-d and 0.67 in
    17-d (issue 11, item 10), at the paper's DCNF plateau (0.49, 0.64) — unlike the joint EMD (2.1, 3.2)."""
    assert 0.40 < marginal_w1_sum_floor(11) < 0.50
    assert 0.61 < marginal_w1_sum_floor(17) < 0.75
    assert marginal_w1_sum_floor(11, n_points=8000) < 0.6 * marginal_w1_sum_floor(11)  # ~1/sqrt(n)


def test_table1_estimator_of_a_flow_sees_scale_and_shift():
    import torch

    flow = DCNF(11, hidden_dims=(4,), device="cpu")
    for p in flow.func.parameters():
        torch.nn.init.zeros_(p)  # the identity flow: latents are the states
    rng = np.random.default_rng(3)
    gaussian = rng.standard_normal((5000, 11))
    perfect = latent_marginal_w1_sum(flow, gaussian)
    assert perfect == pytest.approx(marginal_w1_sum(gaussian[:2000]), rel=0.3)
    assert 0.3 < perfect < 0.6
    assert latent_marginal_w1_sum(flow, gaussian + 0.5) > 11 * 0.5 * 0.9  # W1 of a shift is the shift

import numpy as np
import pytest

from sb3_slil.flows import DCNF
from sb3_slil.metrics import (
    emd,
    gaussian_emd_floor,
    latent_emd,
    marginal_latent_emd,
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


def test_gaussian_floor_grows_with_dimension_and_marginal_emd_sees_a_shift():
    import torch

    assert gaussian_emd_floor(1, 500) < gaussian_emd_floor(8, 500)
    flow = DCNF(3, hidden_dims=(4,), device="cpu")
    for p in flow.func.parameters():
        torch.nn.init.zeros_(p)
    rng = np.random.default_rng(2)
    assert marginal_latent_emd(flow, rng.standard_normal((4000, 3)), n_points=4000) < 0.05
    assert marginal_latent_emd(flow, rng.standard_normal((4000, 3)) + 1.0, n_points=4000) > 0.9

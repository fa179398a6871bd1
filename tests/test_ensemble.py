"""sb3_slil.common.ensemble and DRIL's ensemble on it: K behaviour-cloned members stacked into one network
(issue 28 §5).  Each member must compute what one network with its weights computes, train as it would alone on its
own bootstrap resample, and the ensemble's disagreement keep its shape and meaning."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_slil.baselines.dril import DisagreementEnsemble
from sb3_slil.common.ensemble import StackedPolicies, bootstrap_orders, member_network
from sb3_slil.common.errors import SLILInputError

OBS_DIM = 5
SPACES = {"box": spaces.Box(-1, 1, (3,), np.float32), "discrete": spaces.Discrete(4)}


def _actions(space, n, seed=0):
    rng = np.random.default_rng(seed)
    if isinstance(space, spaces.Discrete):
        return rng.integers(0, space.n, size=n)
    return rng.uniform(-1, 1, size=(n, *space.shape)).astype(np.float32)


def _actor_critic(stacked: StackedPolicies, k: int, action_space, layers):
    """An SB3 ActorCriticPolicy holding member k's weights, copied by hand (nn.Linear's weight is [out, in])."""
    policy = ActorCriticPolicy(spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32), action_space, lambda _: 0.0,
                               net_arch=list(layers))
    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
    with th.no_grad():
        for linear, layer in zip([*linears, policy.action_net], [*stacked.hidden, stacked.head], strict=True):
            linear.weight.copy_(layer.weight[k].T)
            linear.bias.copy_(layer.bias[k, 0])
        if not stacked.discrete:
            policy.log_std.copy_(stacked.log_std[k])
    return policy


@pytest.mark.parametrize("kind", SPACES)
def test_each_member_computes_what_one_network_with_its_weights_computes(kind):
    space, layers = SPACES[kind], (8, 6)
    th.manual_seed(0)
    stacked = StackedPolicies(3, OBS_DIM, space, layers)
    # SB3's orthogonal initialization, member by member: every singular value is the gain, biases are zero
    for layer, gain in [*((layer, 2 ** 0.5) for layer in stacked.hidden), (stacked.head, 0.01)]:
        th.testing.assert_close(th.linalg.svdvals(layer.weight), th.full((3, min(layer.weight.shape[1:])), gain))
        assert not layer.bias.any() and not th.equal(layer.weight[0], layer.weight[1])
    with th.no_grad():  # weights of order one, so that the comparisons below mean something
        for parameter in stacked.parameters():
            parameter.normal_()
    x = th.randn(32, OBS_DIM)
    acts = th.as_tensor(_actions(space, 32))
    heads = stacked(x)
    log_probs = stacked.log_prob(x.expand(3, -1, -1), acts.expand(3, *acts.shape))
    assert heads.shape == (3, 32, 4 if kind == "discrete" else 3) and log_probs.shape == (3, 32)
    for k in range(3):
        # by hand: tanh layers, then the head
        hidden = x
        for layer in stacked.hidden:
            hidden = th.tanh(hidden @ layer.weight[k] + layer.bias[k, 0])
        th.testing.assert_close(heads[k], hidden @ stacked.head.weight[k] + stacked.head.bias[k, 0])
        # and SB3's own policy with the same weights: the same means / logits and log-probabilities
        policy = _actor_critic(stacked, k, space, layers)
        distribution = policy.get_distribution(x).distribution
        th.testing.assert_close(th.log_softmax(heads[k], -1) if kind == "discrete" else heads[k],
                                distribution.logits if kind == "discrete" else distribution.mean)
        _, expected, _ = policy.evaluate_actions(x, acts)
        th.testing.assert_close(log_probs[k], expected)


@pytest.mark.parametrize("kind", SPACES)
def test_members_train_as_each_would_alone_on_its_own_bootstrap(kind):
    """All members start from the same weights: they end apart only through their resamples, and each ends where a
    lone copy trained on its resample (same loss, Adam, epochs and batches) ends."""
    space = SPACES[kind]
    th.manual_seed(0)
    stacked = StackedPolicies(3, OBS_DIM, space, (8,))
    with th.no_grad():
        for parameter in stacked.parameters():
            parameter.copy_(parameter[:1].expand_as(parameter))
    start = [p.detach().clone() for p in stacked.parameters()]
    n, epochs, batch, lr = 50, 3, 16, 1e-2
    x = th.randn(n, OBS_DIM)
    acts = th.as_tensor(_actions(space, n))
    nll = stacked.fit_bootstrap(x, acts, epochs, batch, lr, np.random.default_rng(7))
    assert nll.shape == (3,) and np.isfinite(nll).all()
    orders = list(bootstrap_orders(np.random.default_rng(7), 3, n, epochs))
    assert all(o.shape == (3, n) for o in orders)
    assert len({tuple(np.sort(orders[0][k])) for k in range(3)}) == 3  # three different resamples...
    assert all((np.sort(o, axis=1) == np.sort(orders[0], axis=1)).all() for o in orders)  # ...kept every epoch
    heads = stacked(x)
    assert not th.allclose(heads[0], heads[1]) and not th.allclose(heads[1], heads[2])
    for k in range(3):
        alone = StackedPolicies(1, OBS_DIM, space, (8,))
        with th.no_grad():
            for parameter, initial in zip(alone.parameters(), start, strict=True):
                parameter.copy_(initial[k:k + 1])
        optimizer = th.optim.Adam(alone.parameters(), lr=lr)  # PyTorch's plain Adam, one member's own
        for order in orders:
            for first in range(0, n, batch):
                index = th.as_tensor(order[k, first:first + batch])
                loss = -alone.log_prob(x[index][None], acts[index][None]).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        for trained, own in zip(stacked.parameters(), alone.parameters(), strict=True):
            th.testing.assert_close(trained[k], own[0], atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("kind, cost", [("box", "projected"), ("box", "trace"), ("discrete", "projected")])
def test_the_disagreement_has_one_value_per_pair_and_is_zero_among_clones(kind, cost):
    space = SPACES[kind]
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    ensemble = DisagreementEnsemble(obs_space, space, 4, {"net_arch": [8]}, cost)
    obs = np.random.default_rng(0).normal(size=(10, OBS_DIM)).astype(np.float32)
    acts = _actions(space, 10)
    nll = ensemble.fit(obs, acts, 2, 4, 1e-2, np.random.default_rng(0))
    assert nll.shape == (4,)
    values = ensemble.cost(obs, acts)
    assert values.shape == (10,) and values.dtype == np.float32 and (values >= 0).all() and (values > 0).any()
    assert ensemble.cost(obs[:0], acts[:0]).shape == (0,)
    assert ensemble.cost(obs, acts, batch_size=3).shape == (10,)
    with th.no_grad():
        for parameter in ensemble.members.parameters():
            parameter.copy_(parameter[:1].expand_as(parameter))
    np.testing.assert_allclose(ensemble.cost(obs, acts), 0, atol=1e-12)
    # member k's log-probability: what the stacked network gives it
    x = ensemble._standardize(th.as_tensor(obs))
    acts_t = th.as_tensor(acts)
    th.testing.assert_close(ensemble.log_prob(2, th.as_tensor(obs), acts_t),
                            ensemble.members.log_prob(x.expand(4, -1, -1), acts_t.expand(4, *acts_t.shape))[2])


@pytest.mark.parametrize("kind", SPACES)
def test_a_state_dict_of_separate_actor_critic_members_loads_into_the_stack(kind):
    """Zips saved when DRIL's members were E ActorCriticPolicy modules (members.{k}....) still load."""
    space = SPACES[kind]
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    th.manual_seed(1)
    old = [ActorCriticPolicy(obs_space, space, lambda _: 0.0, net_arch=[8, 8]) for _ in range(3)]
    state = {f"members.{k}.{name}": value for k, member in enumerate(old)
             for name, value in member.state_dict().items()}
    state.update(obs_mean=th.full((OBS_DIM,), 0.5), obs_std=th.full((OBS_DIM,), 2.0))
    ensemble = DisagreementEnsemble(obs_space, space, 3, {"net_arch": [8, 8]})
    ensemble.load_state_dict(state)  # strict
    assert sorted(ensemble.state_dict()) == sorted(
        ["obs_mean", "obs_std", "members.hidden.0.weight", "members.hidden.0.bias", "members.hidden.1.weight",
         "members.hidden.1.bias", "members.head.weight", "members.head.bias",
         *([] if kind == "discrete" else ["members.log_std"])])
    obs = np.random.default_rng(0).normal(size=(6, OBS_DIM)).astype(np.float32)
    x = (th.as_tensor(obs) - 0.5) / 2.0
    heads = ensemble.members(x)
    for k, member in enumerate(old):
        distribution = member.get_distribution(x).distribution
        th.testing.assert_close(th.log_softmax(heads[k], -1) if kind == "discrete" else heads[k],
                                distribution.logits if kind == "discrete" else distribution.mean)
    with pytest.raises(RuntimeError, match="Missing key"):  # another E is refused by the strict check
        DisagreementEnsemble(obs_space, space, 4, {"net_arch": [8, 8]}).load_state_dict(state)


def test_the_members_take_mlp_policy_kwargs_only():
    assert member_network(None)["layers"] == [64, 64]
    assert member_network({"net_arch": {"pi": [16], "vf": [32, 32]}, "activation_fn": th.nn.ReLU}) == dict(
        layers=[16], activation_fn=th.nn.ReLU, ortho_init=True, log_std_init=0.0)
    from stable_baselines3.common.torch_layers import NatureCNN

    with pytest.raises(SLILInputError, match="features_extractor_class"):
        member_network({"features_extractor_class": NatureCNN})
    with pytest.raises(SLILInputError, match=r"do not take policy_kwargs 'dropout'"):
        member_network({"dropout": 0.1})
    with pytest.raises(SLILInputError, match="net_arch must list positive layer widths"):
        member_network({"net_arch": [16, 0]})

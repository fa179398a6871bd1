"""DRIL's bootstrap BC ensemble: one member trained alone against the whole ensemble trained as one stacked network
(issue 28 §5: the 5 members used to train one after the other, about 4 minutes before DRIL's first env step on
Walker2d-v4's 25 bundled demonstrations; goal: the ensemble in at most twice one member's time).

Side by side in one process, torch on one thread, on the same expert pairs, epochs, batch size and learning rate
as DRIL's defaults (50 epochs, batches of 100, Adam 2.5e-4), each timed on the process's CPU clock (which other
jobs on a shared machine do not advance; the wall clock is printed beside it):

- ``one member, as trained before``: one SB3 ``ActorCriticPolicy`` with its own Adam, the loop that DRIL ran once
  per member before the members were stacked (its value head is built but never trained, as then);
- ``one member, stacked``: :class:`sb3_slil.common.ensemble.StackedPolicies` with K = 1;
- ``the ensemble, stacked``: the same with K = ``--members`` (DRIL's 5), what ``DRIL.train_ensemble`` now runs.

The ratios are the ensemble's time over each one-member time.  ``--repeats`` runs the three in turn that many
times and keeps each one's fastest run.

    python benchmarks/bench_dril_ensemble.py [--env Walker2d-v4] [--epochs 50] [--members 5] [--repeats 1]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch as th

from sb3_slil.baselines.common import expert_pairs
from sb3_slil.common.ensemble import StackedPolicies, member_network
from sb3_slil.experts.demonstrations import load_demonstrations


def _standardized(obs: np.ndarray) -> th.Tensor:
    flat = obs.reshape(len(obs), -1)
    return th.as_tensor((flat - flat.mean(0)) / np.maximum(flat.std(0), 1e-6), dtype=th.float32)


def one_member_as_before(x, acts, observation_space, action_space, epochs, batch_size, lr, seed) -> float:
    """The loop DRIL ran once per member before: an ActorCriticPolicy on its own bootstrap resample."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    th.manual_seed(seed)
    flat_space = spaces.Box(-np.inf, np.inf, (x.shape[1],), np.float32)
    member = ActorCriticPolicy(flat_space, action_space, lambda _: 0.0)
    rng = np.random.default_rng(seed)
    n = len(x)
    resample = rng.integers(0, n, size=n)
    optimizer = th.optim.Adam(member.parameters(), lr=lr)
    losses = []
    for _ in range(epochs):
        order = resample[rng.permutation(n)]
        losses = []
        for start in range(0, n, batch_size):
            batch = th.as_tensor(order[start:start + batch_size])
            _, log_prob, _ = member.evaluate_actions(x[batch], acts[batch])
            loss = -log_prob.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
    return float(np.mean(losses))


def stacked(x, acts, action_space, members, epochs, batch_size, lr, seed) -> float:
    th.manual_seed(seed)
    policies = StackedPolicies(members, x.shape[1], action_space, **member_network(None))
    nll = policies.fit_bootstrap(x, acts, epochs, batch_size, lr, np.random.default_rng(seed))
    return float(nll.mean())


def _timed(function, *args):
    cpu, wall = time.process_time(), time.perf_counter()
    result = function(*args)
    return time.process_time() - cpu, time.perf_counter() - wall, result


def main(argv=None) -> None:
    import gymnasium as gym

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="Walker2d-v4")
    parser.add_argument("--epochs", type=int, default=50, help="DRIL's ensemble_epochs (default 50)")
    parser.add_argument("--members", type=int, default=5, help="DRIL's n_ensemble (default 5)")
    parser.add_argument("--batch-size", type=int, default=100)
    parser.add_argument("--lr", type=float, default=2.5e-4)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    env = gym.make(args.env)
    obs, acts = expert_pairs(load_demonstrations(args.env))
    x = _standardized(obs)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    acts_t = th.as_tensor(acts, dtype=th.long if discrete else th.float32)
    steps = args.epochs * -(-len(x) // args.batch_size)
    print(f"command: python {' '.join(sys.argv)}")
    print(f"{args.env}: {len(x)} expert pairs, {args.epochs} epochs of batches of {args.batch_size} = {steps} "
          f"steps a member; torch {th.__version__}, {th.get_num_threads()} thread")
    runs = {
        "one member, as trained before": lambda: one_member_as_before(
            x, acts_t, env.observation_space, env.action_space, args.epochs, args.batch_size, args.lr, 0),
        "one member, stacked (K=1)": lambda: stacked(x, acts_t, env.action_space, 1, args.epochs, args.batch_size,
                                                     args.lr, 0),
        f"the ensemble, stacked (K={args.members})": lambda: stacked(
            x, acts_t, env.action_space, args.members, args.epochs, args.batch_size, args.lr, 0),
    }
    best = {}
    for _ in range(args.repeats):
        for name, run in runs.items():
            cpu, wall, nll = _timed(run)
            if name not in best or cpu < best[name][0]:
                best[name] = (cpu, wall, nll)
    for name, (cpu, wall, nll) in best.items():
        print(f"  {name:<34} {cpu:7.2f} s CPU ({wall:7.2f} s wall), last-epoch NLL {nll:.3f}")
    ensemble = best[f"the ensemble, stacked (K={args.members})"][0]
    for name in list(runs)[:2]:
        print(f"  ensemble / {name}: {ensemble / best[name][0]:.2f}x (goal <= 2x)")
    print(f"  before, the {args.members} members one after the other took about {args.members} x "
          f"{best['one member, as trained before'][0]:.2f} s = "
          f"{args.members * best['one member, as trained before'][0]:.1f} s CPU")


if __name__ == "__main__":
    main()

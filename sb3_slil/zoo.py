"""SLIL and the baselines that are SB3 algorithms in RL-Zoo: the algorithms, their samplers and default configs.

Which methods RL-Zoo trains, with which file and sampler, is the registry's
(:data:`sb3_slil.baselines.registry.METHODS`: those with a ``zoo_config``).  Called by the import hook in
``sb3_slil_zoo_hook`` right after each RL-Zoo module below has executed:

- ``rl_zoo3.utils`` — ``ALGOS["slil"] = SLIL``, ``ALGOS["dril"] = DRIL``, ``ALGOS["kde"] = KDESLIL``,
  ``ALGOS["pwil_ppo"] = PWILPPO``, ``ALGOS["pwil"] = PWILSAC`` (:data:`ALGORITHMS`; ``--algo`` choices,
  ``enjoy``'s loader);
- ``rl_zoo3.hyperparams_opt`` — their ``HYPERPARAMS_SAMPLER`` entries for ``-optimize``;
- ``rl_zoo3.exp_manager`` — ``--algo slil|dril|kde|pwil_ppo|pwil`` without ``--conf-file`` reads this package's
  config (:data:`CONFIGS`) rather than a file inside RL-Zoo's own folder, and an env without its own entry in that
  file (any env but the paper's tasks) takes the file's ``default`` entry, saying so in one line, where RL-Zoo
  would refuse it (``python -m rl_zoo3.train --algo slil --env Pendulum-v1 -params demonstrations:"'demos.npz'"``).

The samplers are also the search spaces of ``benchmarks/tune.py``, which tunes every method (GAIL and BC, which
RL-Zoo cannot train, included) the same way (:data:`METHOD_SAMPLERS`); its docstring says why RL-Zoo's own
``-optimize`` is not enough for that comparison.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, Dict

from sb3_slil.baselines.registry import HYPERPARAMS_DIR, METHODS

#: the RL-Zoo config shipped with the package (the repository's hyperparams/slil.yml links here)
HYPERPARAMS = HYPERPARAMS_DIR / "slil.yml"

#: RL-Zoo algo name -> (module, class) registered in ``rl_zoo3.utils.ALGOS``: the methods of the registry that
#: RL-Zoo can train (those with a hyperparameters file)
ALGORITHMS = {m.name: (m.module, m.learner) for m in METHODS.values() if m.zoo_config is not None}

#: RL-Zoo algo name -> its default config
CONFIGS = {m.name: m.zoo_config_path() for m in METHODS.values() if m.zoo_config is not None}


#: the range of the policy's initial log standard deviation, log σ₀ (RL-Zoo's own, from its SAC sampler and the
#: commented-out line of its PPO one)
LOG_STD_INIT_RANGE = (-4.0, 1.0)


def sample_learner_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """The PPO learner's knobs that every PPO-based method shares: RL-Zoo's PPO sampler (network size and
    activation, learning rate, batch size, epochs, rollout length, γ, GAE λ, clipping, entropy and value
    coefficients, gradient clipping) plus the policy's initial log σ (``log_std_init``), which RL-Zoo's sampler
    leaves at SB3's 0 although its tuned MuJoCo PPO settings start at −2.  Reward normalization (VecNormalize's
    ``norm_reward``) is the env's, not the algorithm's: RL-Zoo fixes it from the config before any trial, so it is
    sampled by ``benchmarks/tune.py`` (:func:`sample_normalize`), not here."""
    from rl_zoo3.hyperparams_opt import sample_ppo_params

    params = sample_ppo_params(trial, n_actions, n_envs, additional_args)
    params["policy_kwargs"]["log_std_init"] = trial.suggest_float("log_std_init", *LOG_STD_INIT_RANGE)
    return params


def sample_normalize(trial) -> Dict[str, Any]:
    """VecNormalize's settings: observations always normalized (as every sb3_slil config has them), the reward
    normalized or not (``norm_reward``, as RL-Zoo's tuned MuJoCo PPO settings do it)."""
    return {"norm_obs": True, "norm_reward": trial.suggest_categorical("norm_reward", [False, True])}


def sample_slil_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """The learner's knobs (:func:`sample_learner_params`) plus SLIL's own: λ (``lambda_gate``), ``bc_coef`` and
    ``bc_batch_size``."""
    params = sample_learner_params(trial, n_actions, n_envs, additional_args)
    params["lambda_gate"] = trial.suggest_categorical("lambda_gate", [1, 2, 3, 5])
    params["bc_coef"] = trial.suggest_float("bc_coef", 0.1, 10.0, log=True)
    params["bc_batch_size"] = trial.suggest_categorical("bc_batch_size", [32, 64, 128, 256])
    return params


def sample_dril_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """The learner's knobs plus DRIL's own: the clipping quantile and ``bc_coef``."""
    params = sample_learner_params(trial, n_actions, n_envs, additional_args)
    params["quantile"] = trial.suggest_categorical("quantile", [0.9, 0.95, 0.98, 0.99])
    params["bc_coef"] = trial.suggest_float("bc_coef", 0.1, 10.0, log=True)
    return params


def sample_kde_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """SLIL's sampler plus the KDE's bandwidth."""
    params = sample_slil_params(trial, n_actions, n_envs, additional_args)
    params["kde_bandwidth"] = trial.suggest_categorical("kde_bandwidth", [0.1, 0.25, 0.5, 1.0])
    return params


def sample_pwil_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """The learner's knobs plus PWIL's β (α only scales the reward)."""
    params = sample_learner_params(trial, n_actions, n_envs, additional_args)
    params["beta"] = trial.suggest_categorical("beta", [1.0, 2.5, 5.0, 10.0])
    return params


def sample_pwil_sac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """SAC's sampler (log σ₀ among its knobs) plus PWIL's β."""
    from rl_zoo3.hyperparams_opt import sample_sac_params

    params = sample_sac_params(trial, n_actions, n_envs, additional_args)
    params["beta"] = trial.suggest_categorical("beta", [1.0, 2.5, 5.0, 10.0])
    return params


def sample_gail_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """The generator's knobs (:func:`sample_learner_params`) plus the discriminator's: its batch of expert (and as
    many generator) transitions, its updates a round, its Adam learning rate, and the generator env steps a round
    between them.  Rounds are sampled explicitly rather than left at one rollout: the PPO sampler's rollouts go
    down to 8 steps, and 8 discriminator updates every 8 env steps would cost more than the generator does.

    Not RL-Zoo's (``GAILLearner`` is no SB3 algorithm): ``benchmarks/tune.py`` uses it."""
    params = sample_learner_params(trial, n_actions, n_envs, additional_args)
    params["demo_batch_size"] = trial.suggest_categorical("demo_batch_size", [128, 256, 512, 1024, 2048])
    params["n_disc_updates_per_round"] = trial.suggest_categorical("n_disc_updates_per_round", [1, 2, 4, 8, 16])
    params["disc_lr"] = trial.suggest_float("disc_lr", 1e-5, 1e-2, log=True)
    params["gen_train_timesteps"] = trial.suggest_categorical("gen_train_timesteps", [2048, 4096, 8192, 16384])
    return params


def sample_penalized_gail_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """:func:`sample_gail_params` plus the coefficient of the discriminator's gradient penalty
    (``GAILLearner(disc_grad_penalty=...)``), log-uniform over 0.1-100 around DAC's 10.  A search of its own
    (``benchmarks/tune.py run --method gail --search grad-penalty``) rather than a wider ``gail`` one, so that
    the study drawn before the penalty existed keeps the space it was drawn from.

    Not RL-Zoo's (``GAILLearner`` is no SB3 algorithm): ``benchmarks/tune.py`` uses it."""
    params = sample_gail_params(trial, n_actions, n_envs, additional_args)
    params["disc_grad_penalty"] = trial.suggest_float("disc_grad_penalty", 0.1, 100.0, log=True)
    return params


def sample_bc_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """BC's knobs: the learner's that apply to a policy trained on expert pairs alone (network size and activation
    with the PPO sampler's choices, log σ₀, learning rate, batch size, epochs); BC steps no env, so rollouts,
    discounting and reward normalization do not exist for it.

    Not RL-Zoo's (BC is no SB3 algorithm): ``benchmarks/tune.py`` uses it."""
    from torch import nn

    net_arch = {"tiny": dict(pi=[64], vf=[64]), "small": dict(pi=[64, 64], vf=[64, 64]),
                "medium": dict(pi=[256, 256], vf=[256, 256])}[trial.suggest_categorical(
                    "net_arch", ["tiny", "small", "medium"])]
    activation_fn = {"tanh": nn.Tanh, "relu": nn.ReLU}[
        trial.suggest_categorical("activation_fn", ["tanh", "relu"])]
    return {
        "n_epochs": trial.suggest_categorical("n_epochs", [10, 25, 50, 100, 200]),
        "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128, 256, 512]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True),
        "policy_kwargs": dict(net_arch=net_arch, activation_fn=activation_fn,
                              log_std_init=trial.suggest_float("log_std_init", *LOG_STD_INIT_RANGE)),
    }


#: method -> the sampler of its hyperparameters (the registry names each method's): ``benchmarks/tune.py`` tunes
#: every method with these
METHOD_SAMPLERS = {m.name: globals()[m.zoo_sampler] for m in METHODS.values() if m.zoo_sampler is not None}

#: (method, search name) -> a sampler over a wider space than the method's own, for a study of its own
#: (``benchmarks/tune.py run --search NAME``)
SEARCH_SAMPLERS = {("gail", "grad-penalty"): sample_penalized_gail_params}

#: RL-Zoo algo name -> its ``-optimize`` sampler: those of the methods RL-Zoo trains
SAMPLERS = {name: sampler for name, sampler in METHOD_SAMPLERS.items() if name in ALGORITHMS}


def _patch_experiment_manager(module: ModuleType) -> None:
    manager = module.ExperimentManager
    if getattr(manager.__init__, "_sb3_slil", False):
        return
    original = manager.__init__

    def __init__(self, args, algo, env_id, *rest, **kwargs):
        original(self, args, algo, env_id, *rest, **kwargs)
        if algo in CONFIGS and not getattr(args, "conf_file", None) and not kwargs.get("config"):
            self.config = str(CONFIGS[algo])

    __init__._sb3_slil = True
    manager.__init__ = __init__
    read = manager.read_hyperparameters

    def read_hyperparameters(self):
        entry = _default_entry(self.algo, str(self.config), self.env_name.gym_id)
        if entry is None:
            return read(self)
        return _use_entry(self, entry)

    manager.read_hyperparameters = read_hyperparameters


def _default_entry(algo: str, config: str, env_id: str):
    """The ``default`` entry of ``config`` for one of our algorithms on an env the YAML file has no entry for;
    None where RL-Zoo's own reading applies (the env has an entry, another algorithm, a Python config)."""
    if algo not in CONFIGS or not config.endswith((".yml", ".yaml")):
        return None
    import yaml

    from sb3_slil.common.zoo_config import DEFAULT_ENTRY

    with open(config) as handle:
        entries = yaml.safe_load(handle)
    if not isinstance(entries, dict) or env_id in entries or not isinstance(entries.get(DEFAULT_ENTRY), dict):
        return None
    print(f"sb3_slil: {env_id} has no entry in {config}: using its {DEFAULT_ENTRY!r} entry")
    return dict(entries[DEFAULT_ENTRY])


def _use_entry(manager, entry: Dict[str, Any]):
    """What RL-Zoo 2.3's ``ExperimentManager.read_hyperparameters`` returns, for ``entry`` (the same prints)."""
    from collections import OrderedDict
    from pprint import pprint

    print(f"Loading hyperparameters from: {manager.config}")
    hyperparams = dict(entry)
    if manager.custom_hyperparams is not None:
        hyperparams.update(manager.custom_hyperparams)
    saved_hyperparams = OrderedDict([(key, hyperparams[key]) for key in sorted(hyperparams.keys())])
    print("Default hyperparameters for environment (ones being tuned will be overridden):")
    pprint(saved_hyperparams)
    return hyperparams, saved_hyperparams


def register(module: ModuleType) -> None:
    """Register SLIL and the PPO-based baselines in the RL-Zoo module that was just imported."""
    from importlib import import_module

    name = module.__name__
    if name == "rl_zoo3.utils":
        for algo, (module_name, class_name) in ALGORITHMS.items():
            module.ALGOS[algo] = getattr(import_module(module_name), class_name)
    elif name == "rl_zoo3.hyperparams_opt":
        module.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    elif name == "rl_zoo3.exp_manager":
        _patch_experiment_manager(module)

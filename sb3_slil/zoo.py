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


def sample_slil_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """PPO's sampler plus SLIL's own knobs: λ (``lambda_gate``), ``bc_coef`` and ``bc_batch_size``."""
    from rl_zoo3.hyperparams_opt import sample_ppo_params

    params = sample_ppo_params(trial, n_actions, n_envs, additional_args)
    params["lambda_gate"] = trial.suggest_categorical("lambda_gate", [1, 2, 3, 5])
    params["bc_coef"] = trial.suggest_float("bc_coef", 0.1, 10.0, log=True)
    params["bc_batch_size"] = trial.suggest_categorical("bc_batch_size", [32, 64, 128, 256])
    return params


def sample_dril_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """PPO's sampler plus DRIL's own knobs: the clipping quantile and ``bc_coef``."""
    from rl_zoo3.hyperparams_opt import sample_ppo_params

    params = sample_ppo_params(trial, n_actions, n_envs, additional_args)
    params["quantile"] = trial.suggest_categorical("quantile", [0.9, 0.95, 0.98, 0.99])
    params["bc_coef"] = trial.suggest_float("bc_coef", 0.1, 10.0, log=True)
    return params


def sample_kde_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """SLIL's sampler plus the KDE's bandwidth."""
    params = sample_slil_params(trial, n_actions, n_envs, additional_args)
    params["kde_bandwidth"] = trial.suggest_categorical("kde_bandwidth", [0.1, 0.25, 0.5, 1.0])
    return params


def sample_pwil_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """PPO's sampler plus PWIL's β (α only scales the reward)."""
    from rl_zoo3.hyperparams_opt import sample_ppo_params

    params = sample_ppo_params(trial, n_actions, n_envs, additional_args)
    params["beta"] = trial.suggest_categorical("beta", [1.0, 2.5, 5.0, 10.0])
    return params


def sample_pwil_sac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """SAC's sampler plus PWIL's β."""
    from rl_zoo3.hyperparams_opt import sample_sac_params

    params = sample_sac_params(trial, n_actions, n_envs, additional_args)
    params["beta"] = trial.suggest_categorical("beta", [1.0, 2.5, 5.0, 10.0])
    return params


#: RL-Zoo algo name -> its ``-optimize`` sampler (the registry names each method's)
SAMPLERS = {m.name: globals()[m.zoo_sampler] for m in METHODS.values() if m.zoo_sampler is not None}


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

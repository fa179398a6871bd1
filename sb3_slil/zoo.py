"""SLIL in RL-Zoo: the algorithm, its hyperparameter sampler and its default config file.

Called by the import hook in ``sb3_slil_zoo_hook`` right after each RL-Zoo module below has executed:

- ``rl_zoo3.utils`` — ``ALGOS["slil"] = SLIL`` (``--algo`` choices, ``enjoy``'s loader);
- ``rl_zoo3.hyperparams_opt`` — ``HYPERPARAMS_SAMPLER["slil"]`` for ``-optimize``;
- ``rl_zoo3.exp_manager`` — ``--algo slil`` without ``--conf-file`` reads this package's ``slil.yml`` rather
  than a file inside RL-Zoo's own folder.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any, Dict

#: the RL-Zoo config shipped with the package (the repository's hyperparams/slil.yml links here)
HYPERPARAMS = Path(__file__).resolve().parent / "data" / "hyperparams" / "slil.yml"


def sample_slil_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> Dict[str, Any]:
    """PPO's sampler plus SLIL's own knobs: λ (``lambda_gate``), ``bc_coef`` and ``bc_batch_size``."""
    from rl_zoo3.hyperparams_opt import sample_ppo_params

    params = sample_ppo_params(trial, n_actions, n_envs, additional_args)
    params["lambda_gate"] = trial.suggest_categorical("lambda_gate", [1, 2, 3, 5])
    params["bc_coef"] = trial.suggest_float("bc_coef", 0.1, 10.0, log=True)
    params["bc_batch_size"] = trial.suggest_categorical("bc_batch_size", [32, 64, 128, 256])
    return params


def _patch_experiment_manager(module: ModuleType) -> None:
    manager = module.ExperimentManager
    if getattr(manager.__init__, "_sb3_slil", False):
        return
    original = manager.__init__

    def __init__(self, args, algo, env_id, *rest, **kwargs):
        original(self, args, algo, env_id, *rest, **kwargs)
        if algo == "slil" and not getattr(args, "conf_file", None) and not kwargs.get("config"):
            self.config = str(HYPERPARAMS)

    __init__._sb3_slil = True
    manager.__init__ = __init__


def register(module: ModuleType) -> None:
    """Register SLIL in the RL-Zoo module that was just imported."""
    name = module.__name__
    if name == "rl_zoo3.utils":
        from sb3_slil.slil import SLIL

        module.ALGOS["slil"] = SLIL
    elif name == "rl_zoo3.hyperparams_opt":
        module.HYPERPARAMS_SAMPLER["slil"] = sample_slil_params
    elif name == "rl_zoo3.exp_manager":
        _patch_experiment_manager(module)

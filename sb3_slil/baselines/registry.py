"""The one table of imitation methods: every consumer — ``make_learner`` / ``load_learner``, the RL-Zoo
registration (:mod:`sb3_slil.zoo`), the benchmark runner and the comparison — reads a method from here.

A method's row says where its learner is built and loaded, how the VecEnv it trains on is set up, whether and
how RL-Zoo trains it (``--algo NAME``: its hyperparameters file and ``-optimize`` sampler), which sampler tunes it
(``benchmarks/tune.py``), what one of its env steps costs the runner's ``--dry-run`` estimate, and which save
format its zips use.  Adding a method is one row here plus its module.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Any, Callable, Dict, Optional

#: where the package's RL-Zoo hyperparameter files live (the repository's hyperparams/ links to them)
HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "data" / "hyperparams"


@dataclass(frozen=True)
class Method:
    """One row of the table.

    :param name: the method's name (``make_learner(name, ...)``, RL-Zoo's ``--algo name``, the results' column).
    :param module: the module holding its builder and learner class.
    :param learner: the learner class; its ``load(path, env, device, safe, ...)`` reads what ``save`` wrote.
    :param builder: the module's function ``f(env, demonstrations, n_demonstrations, seed, device, **hyperparams)``
        that makes a learner.
    :param env_settings: ``"module:function"`` giving ``(kwargs, n_envs, VecNormalize kwargs or None)`` of the
        VecEnv ``make_learner(name, env_id)`` builds; None for a method that steps no env (BC).
    :param zoo_config: its RL-Zoo hyperparameters file (under :data:`HYPERPARAMS_DIR`), or None when RL-Zoo
        cannot train it (a learner that is no SB3 algorithm).
    :param zoo_sampler: the function of :mod:`sb3_slil.zoo` that samples its hyperparameters (RL-Zoo's signature
        ``f(trial, n_actions, n_envs, additional_args)``): RL-Zoo's ``-optimize`` uses it for a method RL-Zoo
        trains, ``benchmarks/tune.py`` for every method that has one.
    :param cost: CPU time of one of its env steps in a runner cell, relative to PPO's (``--dry-run``'s estimate:
        1 / the rates of ``benchmarks/bench_speed.py`` on Walker2d-v4; SAC's PWIL from its pwil_check cells).
    :param save_format: ``"sb3"`` (SB3's zip plus the plain-JSON description of
        :mod:`sb3_slil.common.safe_zip`) or ``"learner"`` (:mod:`sb3_slil.common.learner_zip`).
    """

    name: str
    module: str
    learner: str
    builder: str = "build"
    env_settings: Optional[str] = "sb3_slil.baselines.common:ppo_settings"
    zoo_config: Optional[str] = None
    zoo_sampler: Optional[str] = None
    cost: float = 1.0
    save_format: str = "sb3"

    def learner_class(self) -> type:
        return getattr(import_module(self.module), self.learner)

    def build_function(self) -> Callable[..., Any]:
        return getattr(import_module(self.module), self.builder)

    def env_settings_function(self) -> Optional[Callable[..., Any]]:
        if self.env_settings is None:
            return None
        module, function = self.env_settings.split(":")
        return getattr(import_module(module), function)

    def zoo_config_path(self) -> Optional[Path]:
        return None if self.zoo_config is None else HYPERPARAMS_DIR / self.zoo_config


#: every method, in the order the comparison runs and reports them (SAC's PWIL, the costliest, last)
METHODS: Dict[str, Method] = {m.name: m for m in [
    # the KDE-density SLIL reads slil.yml too: it takes every SLIL argument, and one file keeps it on SLIL's
    Method("slil", "sb3_slil.slil.builder", "SLIL", zoo_config="slil.yml", zoo_sampler="sample_slil_params",
           cost=1.1),
    Method("bc", "sb3_slil.baselines.bc", "BCLearner", env_settings=None, zoo_sampler="sample_bc_params", cost=0.0,
           save_format="learner"),
    Method("gail", "sb3_slil.baselines.gail", "GAILLearner", zoo_sampler="sample_gail_params", cost=1.7,
           save_format="learner"),
    Method("dril", "sb3_slil.baselines.dril", "DRIL", zoo_config="dril.yml", zoo_sampler="sample_dril_params",
           cost=2.0),
    Method("pwil_ppo", "sb3_slil.baselines.pwil", "PWILPPO", builder="build_ppo", zoo_config="pwil_ppo.yml",
           zoo_sampler="sample_pwil_params", cost=2.0),
    Method("kde", "sb3_slil.baselines.kde", "KDESLIL", zoo_config="slil.yml", zoo_sampler="sample_kde_params",
           cost=2.1),
    Method("gpril", "sb3_slil.baselines.gpril", "GPRIL", env_settings="sb3_slil.baselines.gpril:env_settings",
           cost=3.0, save_format="learner"),
    Method("pwil", "sb3_slil.baselines.pwil", "PWILSAC", env_settings="sb3_slil.baselines.pwil:sac_settings",
           zoo_config="pwil.yml", zoo_sampler="sample_pwil_sac_params", cost=8.0),
]}


def get_method(name: Any) -> Method:
    """The row of ``name``, or one line naming the known methods."""
    from sb3_slil.common.errors import SLILInputError

    if not isinstance(name, str) or name not in METHODS:
        raise SLILInputError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return METHODS[name]


def method_of_learner(class_name: str) -> Optional[str]:
    """The method whose learner class is called ``class_name`` (what a zip's description records), or None."""
    return next((m.name for m in METHODS.values() if m.learner == class_name), None)


__all__ = ["HYPERPARAMS_DIR", "METHODS", "Method", "get_method", "method_of_learner"]

"""The paper's baselines behind one interface, so that an experiment swaps the method by name.

``make_learner(method, env, ...)`` returns an object with ``learn(total_timesteps, callback=None,
progress_bar=False)``, SB3's ``predict(obs, state=None, episode_start=None, deterministic=False)``,
``get_vec_normalize_env()``, ``save(path)`` and a matching ``load`` (``load_learner(method, path)``), logging
through SB3's logger.  The methods that are PPO with something added (SLIL, the KDE-density SLIL, DRIL) are SB3
algorithm classes; BC and GAIL are ``imitation``'s, wrapped.  One module a method:

- ``slil`` — :class:`sb3_slil.SLIL` itself (built by :mod:`sb3_slil.slil.builder`);
- ``bc`` — :mod:`sb3_slil.baselines.bc` (``imitation`` BC with the paper's 70/30 protocol);
- ``gail`` — :mod:`sb3_slil.baselines.gail` (``imitation`` GAIL, SB3 PPO generator);
- ``kde`` — :mod:`sb3_slil.baselines.kde` (SLIL with ``imitation``'s KDE state density for the DCNF);
- ``dril`` — :mod:`sb3_slil.baselines.dril` (Brantley et al. 2019);
- ``pwil`` — :mod:`sb3_slil.baselines.pwil` (Dadashi et al. 2020) with SAC, the stand-in for the paper's D4PG
  (Box actions only); ``pwil_ppo`` — the same reward with PPO on SLIL's PPO settings (our comparison setting);
- ``gpril`` — :mod:`sb3_slil.baselines.gpril` (Schroecker et al. 2019): zuko MAF predecessor models of the
  learner's replayed trajectories, the policy trained on the expert pairs and on its predecessors' actions.

Which methods exist, and how each is built, loaded, trained through RL-Zoo and costed, is one table:
:data:`sb3_slil.baselines.registry.METHODS`.  An unknown method name is refused with the list of the known ones.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Union

from sb3_slil.baselines.registry import METHODS, get_method, method_of_learner
from sb3_slil.common.errors import SLILInputError


def make_learner(method: str, env, demonstrations=None, n_demonstrations: Optional[int] = None, seed: int = 0,
                 device: Union[str, Any] = "auto", **hyperparams):
    """A learner of ``method`` on ``env`` from expert demonstrations.

    :param method: one of :data:`METHODS`.
    :param env: an env id (the learner builds its VecEnv as the task's ``slil.yml`` entry says: ``n_envs``,
        VecNormalize) or a VecEnv.
    :param demonstrations: expert trajectories (an ``imitation`` ``Trajectory`` list), a demonstration ``.npz``
        or an env id; default: the env's bundled ones.  Checked against the env's spaces and env id.
    :param n_demonstrations: use only the first N trajectories.
    :param seed: seeds the learner (weights, sampling, the env it builds): an integer in [0, 2**32), or None
        (unseeded, as SB3's ``seed=None``).
    :param device: SB3's device argument.
    :param hyperparams: the method's own arguments (see its module); PPO-based methods start from the task's
        ``slil.yml`` PPO settings, which these override.
    :raises SLILInputError: an unknown method (naming the known ones), a seed that is not an integer in
        [0, 2**32), demonstrations of another env.
    """
    from sb3_slil.baselines.common import check_seed

    build = get_method(method).build_function()
    seed = check_seed(seed, "seed")
    return build(env, demonstrations=demonstrations, n_demonstrations=n_demonstrations, seed=seed, device=device,
                 **hyperparams)


def saved_method(path: Union[str, Path]) -> Optional[str]:
    """The method whose learner ``path`` holds, read from its plain-JSON header without unpickling anything;
    None when the file has no header that says (a zip saved by SB3 itself, or by an older sb3_slil).

    :raises SLILInputError: a file that is missing, damaged or no zip (one line naming it).
    """
    from sb3_slil.common.learner_zip import SETTINGS_MEMBER, read_header
    from sb3_slil.common.safe_zip import SAFE_MEMBER, open_zip, read_description

    path = Path(path)
    if not path.exists() and path.suffix == "" and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    with open_zip(path) as archive:
        names = set(archive.namelist())
    if SETTINGS_MEMBER in names:
        return read_header(path)["method"]
    if SAFE_MEMBER in names:
        algorithm = read_description(path).get("algorithm")
        return method_of_learner(str(algorithm)) or f"not a learner of sb3_slil's methods (a {algorithm} model)"
    return None


def load_learner(method: str, path: Union[str, Path], env=None, device: Union[str, Any] = "auto",
                 safe: bool = True, **kwargs):
    """Load what ``make_learner(method, ...).save(path)`` wrote (the learner class's ``load(path, env, device,
    safe, ...)``).

    :param safe: rebuild from the zip's plain-JSON settings and tensor weights, unpickling nothing (the default).
        WARNING: ``safe=False`` uses the pickled loads (SB3's, for the SB3-based learners), which run whatever code
        a tampered file carries: only for files you made or trust.
    :raises SLILInputError: another method's zip (naming both), a damaged file, a zip that cannot be loaded
        safely.
    """
    learner_class = get_method(method).learner_class()
    saved = saved_method(path)
    if saved is not None and saved != method:
        raise SLILInputError(f"{path}: holds a {saved!r} learner, not {method!r}" if saved in METHODS else
                             f"{path}: {saved}, not a {method!r} learner")
    return learner_class.load(path, env=env, device=device, safe=safe, **kwargs)


def env_settings(method: str, env_id: str, **hyperparams) -> Tuple[int, Optional[Dict[str, Any]]]:
    """(n_envs, VecNormalize kwargs or None) of the VecEnv that ``make_learner(method, env_id, **hyperparams)``
    builds, so that a caller can build the same one itself: to seed it, or to hand it to ``load_learner`` and
    continue training (SB3's zips do not record their env).  A method that steps no env (BC) gets (1, None)."""
    settings = get_method(method).env_settings_function()  # an unknown method names the known ones
    if settings is None:
        return 1, None
    _, n_envs, normalize = settings(env_id, dict(hyperparams))
    return n_envs, normalize


__all__ = ["METHODS", "env_settings", "get_method", "load_learner", "make_learner", "saved_method"]

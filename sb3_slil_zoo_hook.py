"""Registers SLIL (and the PPO-based baselines: dril, kde, pwil_ppo) with RL-Zoo the moment RL-Zoo is imported, so
``python -m rl_zoo3.train --algo slil`` works.

RL-Zoo has no plugin hook: ``--algo`` choices come from ``rl_zoo3.utils.ALGOS`` when its parser is built.  The
package installs ``sb3_slil_zoo.pth``, which imports this module at interpreter start.  It only puts a finder on
``sys.meta_path`` (no RL-Zoo, torch or gymnasium import), and that finder, when ``rl_zoo3.utils``,
``rl_zoo3.hyperparams_opt`` or ``rl_zoo3.exp_manager`` is imported, runs :mod:`sb3_slil.zoo`'s registration
right after the module has executed.  Programs that never import RL-Zoo pay for one small import.
"""

import importlib.machinery  # already loaded by the interpreter; importlib.abc would pull in typing (~15 ms)
import sys

_TARGETS = ("rl_zoo3.utils", "rl_zoo3.hyperparams_opt", "rl_zoo3.exp_manager")


class _RegisterAfterExec:
    """Wraps the module's real loader: executes it, then registers SLIL in it."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def __getattr__(self, name):  # get_source, get_filename, ...: tracebacks and inspect still work
        return getattr(self.loader, name)

    def exec_module(self, module):
        self.loader.exec_module(module)
        from sb3_slil import zoo

        zoo.register(module)


class _ZooFinder:
    """A meta path finder (duck-typed) that only answers for the three RL-Zoo modules."""

    def find_spec(self, name, path=None, target=None):
        if name not in _TARGETS:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisterAfterExec(spec.loader)
        return spec


if not any(isinstance(finder, _ZooFinder) for finder in sys.meta_path):
    sys.meta_path.insert(0, _ZooFinder())

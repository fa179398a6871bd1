"""Experts and demonstrations for the paper's ten tasks.

- :func:`load_expert` — the bundled (or a saved) expert, with SB3's ``predict``;
- :func:`load_demonstrations` — bundled training trajectories, or held-out test ones regenerated on demand;
- :func:`expert_stats` — expert and random-policy returns on the task's mode-agnostic reward.

Command line: ``python -m sb3_slil.experts {train,record,stats} --help``.
"""

from sb3_slil.experts.policy import Expert
from sb3_slil.experts.storage import load_expert

__all__ = ["Expert", "load_expert", "load_demonstrations", "expert_stats"]


def __getattr__(name):
    if name == "load_demonstrations":
        from sb3_slil.experts.demonstrations import load_demonstrations

        return load_demonstrations
    if name == "expert_stats":
        from sb3_slil.experts.evaluation import expert_stats

        return expert_stats
    raise AttributeError(name)

"""Pretrained flows: one DCNF per task, trained on its bundled demonstrations.

The bundled flow of a task is trained on all of its bundled training trajectories.  A run that imitates from
fewer (``n_trajectories=N``) must not get a density estimated from more expert data than its policy sees, so
``load_pretrained(env_id, n_trajectories=N)`` trains a flow on the first N trajectories — the same ones
``SLIL(n_demonstrations=N)`` clones — with the bundled flows' settings, once, and caches it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Optional

from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR, cache_dir, slug

#: how the bundled flows were trained (``python benchmarks/sweep.py pretrained_flows``): DCNF defaults otherwise
PRETRAINED_ITERATIONS = 2000
PRETRAINED_SEED = 0


def pretrained_path(env_id: str, n_trajectories: Optional[int] = None) -> Path:
    """The bundled flow of ``env_id``, or (with ``n_trajectories``) where the flow of its first N trajectories
    is cached."""
    if n_trajectories is None:
        return DATA_DIR / "flows" / f"{slug(env_id)}-dcnf.zip"
    # keyed by the demonstrations it is fitted to: re-recorded demonstrations (a retrained expert) never meet
    # a flow cached from the old ones
    from sb3_slil.experts.demonstrations import bundled_path

    demonstrations = bundled_path(env_id)
    digest = hashlib.sha256(demonstrations.read_bytes()).hexdigest()[:12] if demonstrations.is_file() else "none"
    return cache_dir() / "flows" / f"{slug(env_id)}-first{int(n_trajectories)}-{digest}-dcnf.zip"


def train_pretrained(env_id: str, n_trajectories: Optional[int] = None, n_iterations: int = PRETRAINED_ITERATIONS,
                     device="cpu", progress_bar: bool = True, checkpoint_path=None):
    """A DCNF trained the way the bundled ones are, on the first ``n_trajectories`` bundled trajectories (all
    of them by default).  Its metadata records the env id and the number of trajectories.

    :param checkpoint_path: ``DCNF.fit``'s: where a killed fit resumes from."""
    from sb3_slil.experts.demonstrations import load_demonstrations
    from sb3_slil.flows.dcnf import DCNF
    from sb3_slil.metrics import trajectory_groups, trajectory_states

    trajectories = load_demonstrations(env_id, n=n_trajectories)
    states = trajectory_states(trajectories, include_last=True)
    flow = DCNF(states.shape[1], seed=PRETRAINED_SEED, device=device, env_id=env_id)
    flow.extra_metadata = {"n_trajectories": len(trajectories)}
    return flow.fit(states, n_iterations=n_iterations, progress_bar=progress_bar,
                    groups=trajectory_groups(trajectories, include_last=True), checkpoint_path=checkpoint_path)


def load_pretrained(env_id: str, device="auto", n_trajectories: Optional[int] = None, progress_bar: bool = True):
    """The pretrained DCNF of ``env_id``.

    :param n_trajectories: a flow of the first N bundled training trajectories only.  ``None`` (or all of them)
        is the bundled flow; any other N is trained on first use (a few minutes on a CPU, with a progress bar)
        and cached under ``$SB3_SLIL_CACHE/flows``.
    """
    from sb3_slil.experts.demonstrations import load_demonstrations
    from sb3_slil.flows.dcnf import DCNF
    from sb3_slil.tasks import get_task

    get_task(env_id)
    if n_trajectories is not None:
        if isinstance(n_trajectories, bool) or int(n_trajectories) != n_trajectories or n_trajectories < 1:
            raise SLILInputError(f"n_trajectories must be a positive integer, got {n_trajectories!r}")
        available = len(load_demonstrations(env_id))
        if n_trajectories > available:
            raise SLILInputError(f"{env_id}: a flow of {n_trajectories} trajectories was asked for, "
                                 f"{available} are bundled")
        if n_trajectories == available:
            n_trajectories = None
    path = pretrained_path(env_id, n_trajectories)
    if n_trajectories is not None and not path.is_file():
        flow = train_pretrained(env_id, n_trajectories, progress_bar=progress_bar)
        path.parent.mkdir(parents=True, exist_ok=True)
        flow.save(path)
    if not path.is_file():
        raise SLILInputError(f"no pretrained flow for {env_id}: {path} does not exist (train one with "
                             f"`python -m sb3_slil.flows train --env {env_id} --out {path}`)")
    from sb3_slil.common.env_ids import check_same_env

    flow = DCNF.load(path, device)
    check_same_env(flow.env_id, env_id, f"pretrained flow {path}")
    return flow

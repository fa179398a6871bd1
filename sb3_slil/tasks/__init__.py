"""The paper's ten tasks (§5) and what each needs from an expert.

The four new tasks are registered with gymnasium through the ``gymnasium.envs`` entry point (see setup.cfg), so
``gym.make("sb3_slil/Reacher4-v0")`` works in any program once the package is installed.  This module must stay
light: gymnasium imports it on ``import gymnasium``, so it imports neither torch nor MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from sb3_slil.common.errors import UnknownTaskError
from sb3_slil.common.paths import slug

NAMESPACE = "sb3_slil"


@dataclass(frozen=True)
class Mode:
    """One mode of a task: the env kwargs its per-mode expert trains under and how often the expert picks it."""

    env_kwargs: Dict[str, Any]
    probability: float
    #: a task whose expert for this mode is the same as another task's (trained once, copied)
    same_expert_as: Optional[str] = None
    #: which of ``same_expert_as``'s modes it is
    same_expert_mode: int = 0


@dataclass(frozen=True)
class Task:
    """A task of the paper: the env id, its modes (one for unimodal tasks) and the RL-Zoo entry its expert uses."""

    env_id: str
    modes: Tuple[Mode, ...] = (Mode({}, 1.0),)
    #: the key of RL-Zoo's ``<expert_algo>.yml`` whose hyperparameters train the expert
    zoo_hyperparams: Optional[str] = None
    #: expert training budget in env steps (per mode); None means RL-Zoo's n_timesteps
    n_timesteps: Optional[int] = None
    #: the algorithm that trains the expert: TRPO (sb3-contrib; the paper's choice) or SB3's ``"sac"``/``"ppo"``
    expert_algo: str = "trpo"
    #: which checkpoint of the expert's run is installed: the ``"last"``, or the ``"best"`` on held-out
    #: evaluation episodes (``python -m sb3_slil.experts train --select``)
    expert_select: str = "last"

    @property
    def multimodal(self) -> bool:
        return len(self.modes) > 1

    @property
    def slug(self) -> str:
        return slug(self.env_id)


def _reacher_modes(n_targets: int) -> Tuple[Mode, ...]:
    """Reacher1/2's target 0 sits where Reacher4's target 0 does (45°, see ``target_positions``), and the other
    targets neither collide nor appear in the observation, so that one expert serves all three tasks."""
    def mode(k: int) -> Mode:
        if k == 0 and n_targets != 4:
            return Mode({"target": 0}, 1.0 / n_targets, same_expert_as=f"{NAMESPACE}/Reacher4-v0")
        return Mode({"target": k}, 1.0 / n_targets)

    return tuple(mode(k) for k in range(n_targets))


TASKS: Dict[str, Task] = {
    task.env_id: task
    for task in [
        Task("CartPole-v1", zoo_hyperparams="CartPole-v1"),
        # Reacher-v4 has no TRPO entry in RL-Zoo; its PyBullet twin's entry is the nearest tuned one.
        Task(f"{NAMESPACE}/Reacher1-v0", _reacher_modes(1), "ReacherBulletEnv-v0", n_timesteps=200_000),
        Task(f"{NAMESPACE}/Reacher2-v0", _reacher_modes(2), "ReacherBulletEnv-v0", n_timesteps=200_000),
        Task(f"{NAMESPACE}/Reacher4-v0", _reacher_modes(4), "ReacherBulletEnv-v0", n_timesteps=200_000),
        # RL-Zoo's 1M steps (seed 0) fell in most episodes (2827 +- 946, 705 steps); so did seeds 1 and 2 and
        # longer runs (1.5M-2.5M), whose last checkpoints were worse than earlier ones. Seed 4 with the best of its
        # evaluations every 25k steps (10 episodes) kept the 875k-step policy: 98% of 50 fresh episodes run to the
        # time limit (expert table). The run was stopped at 1.1M once that bar was met.
        Task("Hopper-v4", zoo_hyperparams="Hopper-v4", n_timesteps=1_100_000, expert_select="best"),
        # RL-Zoo's 1M steps left this expert falling after ~300 steps in most episodes; at 2M it still fell in
        # 15-28% of episodes (7 of its 25 demonstrations); resumed to 3M (seed 0), where fresh episodes and all 25
        # demonstrations run to the time limit (expert table).
        Task("Walker2d-v4", zoo_hyperparams="Walker2d-v4", n_timesteps=3_000_000),
        Task("HalfCheetah-v4", zoo_hyperparams="HalfCheetah-v4"),
        Task(
            f"{NAMESPACE}/HalfCheetah2-v0",
            (Mode({"direction": 1}, 0.5, same_expert_as="HalfCheetah-v4"), Mode({"direction": -1}, 0.5)),
            "HalfCheetah-v4",
        ),
        # RL-Zoo's 1M steps (seed 0) gave 3205 +- 1041 with falls; 3M steps (seed 1) run every fresh episode to the
        # time limit (expert table)
        Task("Ant-v4", zoo_hyperparams="Ant-v4", n_timesteps=3_000_000),
        # TRPO at 1M steps fell after ~160 steps (return ~870), and TRPO needs far more than two cores allow to
        # run Humanoid; SAC with RL-Zoo's sac.yml entry is the sample-efficient choice (the corrections issue
        # allows SAC or PPO). RL-Zoo's budget is 2M; the run was checked every 100k steps and 500k already met
        # the bar (>= 5000 return, >= 900 steps over 50 fresh episodes), so 500k is the bundled budget.
        Task("Humanoid-v4", zoo_hyperparams="Humanoid-v4", n_timesteps=500_000, expert_algo="sac"),
    ]
}

#: the paper's ten tasks, in the paper's order
TASK_IDS: List[str] = list(TASKS)


def get_task(env_id: str) -> Task:
    """The :class:`Task` for ``env_id``, or a one-line error that lists the known ones."""
    try:
        return TASKS[env_id]
    except KeyError:
        raise UnknownTaskError(f"unknown task {env_id!r}; the paper's tasks are: {', '.join(TASK_IDS)}") from None


def register_envs() -> None:
    """Entry point called by gymnasium (inside the ``sb3_slil`` namespace) to register the new tasks."""
    from gymnasium.envs.registration import register, registry

    new = {
        "Reacher1-v0": ("sb3_slil.tasks.reacher:MultiTargetReacherEnv", {"n_targets": 1}, 50),
        "Reacher2-v0": ("sb3_slil.tasks.reacher:MultiTargetReacherEnv", {"n_targets": 2}, 50),
        "Reacher4-v0": ("sb3_slil.tasks.reacher:MultiTargetReacherEnv", {"n_targets": 4}, 50),
        "HalfCheetah2-v0": ("sb3_slil.tasks.half_cheetah:TwoDirectionHalfCheetahEnv", {}, 1000),
    }
    for name, (entry_point, kwargs, horizon) in new.items():
        if f"{NAMESPACE}/{name}" in registry:
            continue
        register(
            id=f"{NAMESPACE}/{name}", entry_point=entry_point, kwargs=kwargs, max_episode_steps=horizon,
        )

"""Reacher with K fixed targets, all of them in the scene (paper §5: Reacher1/2/4).

The learner's observation holds only the arm (joint angles, velocities, fingertip position), never a target, so
an expert that heads for one target per episode leaves a K-modal state distribution behind.  The arm and the
physics are gymnasium's own Reacher model: we load its XML and only replace the movable target by K fixed ones.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from typing import Optional

import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.spaces import Box

#: distance (m) under which the fingertip counts as having reached a target
REACH_RADIUS = 0.02
#: all targets lie on this circle around the shoulder; the arm reaches 0.21 m
TARGET_RADIUS = 0.15


def target_positions(n_targets: int) -> np.ndarray:
    """Fixed (x, y) of the targets: evenly spread on a circle, the first at 45 degrees."""
    angles = np.pi / 4 + 2 * np.pi * np.arange(n_targets) / n_targets
    return TARGET_RADIUS * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _scene_xml(targets: np.ndarray) -> str:
    """gymnasium's reacher.xml with its sliding target swapped for fixed, joint-free target geoms."""
    source = os.path.join(os.path.dirname(MujocoEnv.__init__.__code__.co_filename), "assets", "reacher.xml")
    tree = ET.parse(source)
    worldbody = tree.getroot().find("worldbody")
    worldbody.remove(worldbody.find("body[@name='target']"))
    colours = ["0.9 0.2 0.2 1", "0.2 0.7 0.2 1", "0.2 0.3 0.9 1", "0.9 0.7 0.1 1"]
    for k, (x, y) in enumerate(targets):
        ET.SubElement(
            worldbody,
            "geom",
            name=f"target{k}",
            type="sphere",
            size=".009",
            pos=f"{x:.6f} {y:.6f} .01",
            rgba=colours[k % len(colours)],
            contype="0",
            conaffinity="0",
        )
    return ET.tostring(tree.getroot(), encoding="unicode")


class MultiTargetReacherEnv(MujocoEnv, utils.EzPickle):
    """Two-link arm with ``n_targets`` fixed targets.

    :param n_targets: number of targets (modes) in the scene.
    :param target: ``None`` for the mode-agnostic reward (closeness to the *nearest* target, what scaled return
        uses); an index ``k`` rewards closeness to target ``k`` only (how the per-mode experts are trained).

    ``info["mode"]`` is the index of the nearest target and ``info["target_reached"]`` whether the fingertip is
    within :data:`REACH_RADIUS` of it; the mode of an episode is the one reported at its last step.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}

    def __init__(self, n_targets: int = 4, target: Optional[int] = None, **kwargs):
        if n_targets < 1:
            raise ValueError(f"n_targets must be >= 1, got {n_targets}")
        if target is not None and not 0 <= target < n_targets:
            raise ValueError(f"target must be in [0, {n_targets}), got {target}")
        utils.EzPickle.__init__(self, n_targets, target, **kwargs)
        self.n_targets = n_targets
        self.target = target
        self.targets = target_positions(n_targets)
        observation_space = Box(low=-np.inf, high=np.inf, shape=(8,), dtype=np.float64)
        with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False) as handle:
            handle.write(_scene_xml(self.targets))
        try:
            MujocoEnv.__init__(
                self, handle.name, 2, observation_space=observation_space,
                default_camera_config={"trackbodyid": 0}, **kwargs,
            )
        finally:
            os.unlink(handle.name)

    def _fingertip(self) -> np.ndarray:
        return self.get_body_com("fingertip")[:2].copy()

    def step(self, action):
        self.do_simulation(action, self.frame_skip)
        distances = np.linalg.norm(self.targets - self._fingertip(), axis=1)
        nearest = int(np.argmin(distances))
        rewarded = nearest if self.target is None else self.target
        reward_dist = -float(distances[rewarded])
        reward_ctrl = -float(np.square(action).sum())
        if self.render_mode == "human":
            self.render()
        info = {
            "reward_dist": reward_dist,
            "reward_ctrl": reward_ctrl,
            "mode": nearest,
            "target_reached": bool(distances[nearest] < REACH_RADIUS),
        }
        return self._get_obs(), reward_dist + reward_ctrl, False, False, info

    def reset_model(self):
        qpos = self.init_qpos + self.np_random.uniform(low=-0.1, high=0.1, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.uniform(low=-0.005, high=0.005, size=self.model.nv)
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self):
        theta = self.data.qpos.flat[:2]
        return np.concatenate([np.cos(theta), np.sin(theta), self.data.qvel.flat[:2], self._fingertip()])

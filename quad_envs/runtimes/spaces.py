"""The Gymnasium spaces of QuadTrack, for every runtime (CPU env, MJX VectorEnv, SB3 VecEnv)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from quad_envs.task.config import EnvConfig
from quad_envs.task.control import ACTION_SIZE
from quad_envs.task.observation import OBS_BOUND, ObsLayout


def spaces(config: EnvConfig) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """(observation space, action space) of one env with this config."""
    n_obs = ObsLayout.from_task(config.task).size
    return (gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (n_obs,), np.float32),
            gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32))

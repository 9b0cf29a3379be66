"""The MJX batch as a Gymnasium VectorEnv (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_envs.runtimes.mjx_batch import MjxBatch
from quad_envs.runtimes.spaces import spaces
from quad_envs.task.tracking import METRIC_KEYS

class QuadTrackVectorEnv(VectorEnv):
    """``gym.make_vec("QuadTrack-v0", num_envs=N, vectorization_mode="vector_entry_point")``.

    Auto-resets in the same step: for a finished env, ``obs`` is the new episode's first
    observation and ``infos["final_obs"]`` holds its last one (Gymnasium's SAME_STEP mode).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            raise ValueError("the MJX vector env does not render; use the CPU env for pictures")
        self.batch = MjxBatch(num_envs, **kwargs)
        self.num_envs = self.batch.num_envs
        self.single_observation_space, self.single_action_space = spaces(self.batch.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._np_random_seed = seed
        obs = self.batch.reset(seed, options)  # options: {"trajectory": name_or_path}; others refused
        return obs, self.batch.domain_params()  # {} unless domain randomisation is on

    def step(self, actions):
        out = self.batch.step(actions)
        done = out["terminated"] | out["truncated"]
        infos = {k: out[k] for k in ("target_index", *METRIC_KEYS) + tuple(f"reward_{t}" for t in self.batch.term_names)}
        if done.any():
            infos["final_obs"] = np.where(done[:, None], out["terminal_obs"], np.nan)
            infos["_final_obs"] = done
            infos["episode_return"] = np.where(done, out["final_return"], np.nan)
            infos["episode_length"] = np.where(done, out["final_length"], 0).astype(np.int64)
        return out["obs"], out["reward"], out["terminated"], out["truncated"], infos


__all__ = ["QuadTrackVectorEnv"]

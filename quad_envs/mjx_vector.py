"""Host-side interfaces to the MJX batch: a Gymnasium VectorEnv and an SB3 VecEnv.

Both step the jitted batch and bring back everything a step produces (observations, rewards,
flags, terminal observations, episode statistics, metrics) in a single device-to-host
transfer of one packed float32 array.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_envs.config import EnvConfig
from quad_envs.mjx_env import BatchState, MjxQuadTrack, batched
from quad_envs.task import OBS_BOUND

METRIC_KEYS = ("tracking_error", "distance_to_target", "speed", "captured", "completed", "nonfinite_action",
               "nonfinite_state")


class MjxBatch:
    """N MJX envs stepped together; numpy in, numpy out, one transfer per step."""

    def __init__(
        self,
        num_envs: int,
        trajectories: str | Sequence[str] | None = "all",
        trajectory: str | None = None,
        config: EnvConfig | None = None,
        seed: int = 0,
        **overrides,
    ):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.env = MjxQuadTrack([trajectory] if trajectory is not None else trajectories, config, **overrides)
        self.config = self.env.config
        self.term_names = tuple(sorted(self.config.reward.resolved_scales()))
        self._reset, self._step = batched(self.env)
        self._packed_step = jax.jit(lambda b, a: self._pack(self._step(b, a)))
        self._seed = seed
        self._batch: BatchState | None = None
        self.obs_size = self.env.obs_size

    def _pack(self, b: BatchState):
        s = b.env
        cols = [
            s.obs,
            b.terminal_obs,
            s.reward[:, None],
            s.terminated[:, None],
            s.truncated[:, None],
            b.final_return[:, None],
            b.final_length[:, None],
            s.task.target_idx[:, None],
            s.traj_id[:, None],
        ]
        cols += [s.metrics[k][:, None] for k in METRIC_KEYS]
        cols += [s.terms[k][:, None] for k in self.term_names]
        return b, jnp.concatenate([c.astype(jnp.float32) for c in cols], axis=1)

    def _unpack(self, packed: np.ndarray) -> dict[str, np.ndarray]:
        n = self.obs_size
        out = {"obs": packed[:, :n], "terminal_obs": packed[:, n : 2 * n]}
        names = ["reward", "terminated", "truncated", "final_return", "final_length", "target_index", "traj_id"]
        names += list(METRIC_KEYS) + [f"reward_{k}" for k in self.term_names]
        for i, name in enumerate(names):
            out[name] = packed[:, 2 * n + i]
        for k in ("terminated", "truncated", "captured", "completed", "nonfinite_action", "nonfinite_state"):
            out[k] = out[k] > 0.5
        return out

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self._seed = int(seed)
        self._batch = self._reset(jax.random.PRNGKey(self._seed), self.num_envs)
        return np.asarray(self._batch.env.obs)

    def step(self, actions) -> dict[str, np.ndarray]:
        if self._batch is None:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {actions.shape}")
        self._batch, packed = self._packed_step(self._batch, actions)
        return self._unpack(np.asarray(packed))

    def trajectory_names(self, traj_ids) -> list[str]:
        return [self.env.table.names[int(i)] for i in traj_ids]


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
        self.single_observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (self.batch.obs_size,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._np_random_seed = seed
        obs = self.batch.reset(seed)
        return obs, {}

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


def make_sb3_vec_env(num_envs: int, **kwargs):
    """An SB3 VecEnv over the MJX batch (imports stable_baselines3)."""
    from quad_envs.sb3_adapter import MjxSB3VecEnv

    return MjxSB3VecEnv(MjxBatch(num_envs, **kwargs))


__all__ = ["MjxBatch", "QuadTrackVectorEnv", "make_sb3_vec_env"]

"""Stable-Baselines3 VecEnv over the MJX batch, following SB3's VecEnv contract.

On a finished env, ``info["terminal_observation"]`` holds its last observation,
``info["TimeLimit.truncated"]`` is ``truncated and not terminated`` and ``info["episode"]``
carries the return and length (as SB3's Monitor writes them). Other envs get empty dicts.
Batch means of the reward terms and metrics of the last step are in ``last_metrics``.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from quad_envs.runtimes.mjx_batch import MjxBatch
from quad_envs.runtimes.spaces import spaces
from quad_envs.task.control import ACTION_SIZE
from quad_envs.task.tracking import METRIC_KEYS


class MjxSB3VecEnv(VecEnv):
    def __init__(self, batch: MjxBatch):
        obs_space, act_space = spaces(batch.config)
        self.render_mode = None
        super().__init__(batch.num_envs, obs_space, act_space)
        self.batch = batch
        self._actions: np.ndarray | None = None
        self._t0 = time.time()
        self.last_metrics: dict[str, float] = {}

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if getattr(self, "_seeds", None) and self._seeds[0] is not None else None
        options = getattr(self, "_options", None) or [{}]
        if hasattr(self, "_reset_options"):  # set_options(...) applies to the next reset only
            self._reset_options()
        if any(o != options[0] for o in options):
            raise ValueError("the MJX batch takes one set of reset options for all its envs")
        obs = self.batch.reset(seed, options[0] or None)  # set_options({"trajectory": ...})
        if hasattr(self, "_reset_seeds"):
            self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, ACTION_SIZE)  # the batch checks the dtype

    def step_wait(self):
        out = self.batch.step(self._actions)
        term, trunc = out["terminated"], out["truncated"]
        done = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        elapsed = round(time.time() - self._t0, 6)
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": out["terminal_obs"][i],
                "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                "episode": {"r": float(out["final_return"][i]), "l": int(out["final_length"][i]), "t": elapsed},
                "completed": bool(out["completed"][i]),
                "random_start": bool(out["random_start"][i]),
            }
        keys = list(METRIC_KEYS) + [f"reward_{k}" for k in self.batch.term_names]
        self.last_metrics = {k: float(np.mean(out[k])) for k in keys}
        self.last_metrics["done_fraction"] = float(done.mean())
        return out["obs"], out["reward"], done, infos

    def close(self) -> None:
        pass

    # The batch is one object: attribute access goes to it for every index.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        target = self if hasattr(self, attr_name) else self.batch
        return [getattr(target, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.batch, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


def make_sb3_vec_env(num_envs: int, **kwargs):
    """An SB3 VecEnv over the MJX batch (imports stable_baselines3)."""
    return MjxSB3VecEnv(MjxBatch(num_envs, **kwargs))

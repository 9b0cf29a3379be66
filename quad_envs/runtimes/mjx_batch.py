"""N MJX envs stepped together behind a numpy interface, with one device-to-host transfer per
step: every output of a step (observations, rewards, flags, terminal observations, episode
statistics, metrics) comes back as one packed float32 array. The Gymnasium VectorEnv
(:mod:`quad_envs.runtimes.mjx_vector`) and the SB3 VecEnv (:mod:`quad_envs.runtimes.sb3_vec_env`)
are thin adapters over it.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs import dataset
from quad_envs.runtimes.mjx_env import BatchState, MjxQuadTrack, batched
from quad_envs.runtimes.pools import check_flyable, check_reset_options, check_seed
from quad_envs.task.config import EnvConfig, check_int
from quad_envs.task.control import check_action
from quad_envs.task.tracking import BOOL_METRICS, METRIC_KEYS, term_names


def seed_key(seed: int) -> jax.Array:
    """The JAX key of a seed: ``PRNGKey(seed)`` below 2**32 (which it would wrap silently above:
    2**32 gave seed 0's episodes); a larger seed's key comes from numpy's SeedSequence."""
    if seed < 2**32:
        return jax.random.PRNGKey(seed)
    return jnp.asarray(np.random.SeedSequence(seed).generate_state(2, np.uint32))


class MjxBatch:
    """N MJX envs stepped together; numpy in, numpy out, one transfer per step."""

    def __init__(
        self,
        num_envs: int,
        *,
        trajectories: str | Sequence[str] | None = "all",
        trajectory: str | None = None,
        config: EnvConfig | None = None,
        seed: int = 0,
        **overrides,
    ):
        self.num_envs = check_int("num_envs", num_envs, 1)
        self.env = MjxQuadTrack([trajectory] if trajectory is not None else trajectories, config=config, **overrides)
        self.config = self.env.config
        self.term_names = tuple(sorted(term_names(self.config)))
        self._pool_env = self.env
        self._compiled: dict = {}  # trajectory (None: the pool) -> (env, reset, packed step)
        self._reset, self._packed_step = self._functions(None)
        self._seed = check_seed(seed)
        self._unseeded_resets = 0
        self._batch: BatchState | None = None
        self.obs_size = self.env.obs_size

    def _functions(self, trajectory):
        """Jitted (reset, packed step) flying the pool, or one trajectory in every env."""
        if trajectory not in self._compiled:
            if trajectory is None:
                env, fixed = self._pool_env, None
            else:
                check_flyable(dataset.load(trajectory), self.config.task)  # a bad name or file says so
                if trajectory in self._pool_env.entries:
                    env, fixed = self._pool_env, self._pool_env.entries.index(trajectory)
                else:  # a trajectory outside the pool: its own table (compiles once more)
                    env, fixed = MjxQuadTrack([trajectory], config=self.config), 0
            reset, step = batched(env, fixed)
            self._compiled[trajectory] = (env, reset, jax.jit(lambda b, a: self._pack(step(b, a), b.env.random_start)))
        env, reset, packed = self._compiled[trajectory]
        self.env = env
        return reset, packed

    def _pack(self, b: BatchState, random_start):
        """One float array per env row; ``random_start``: whether the episode this step continued
        (before any auto-reset) started at a random point."""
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
            random_start[:, None],
        ]
        cols += [s.metrics[k][:, None] for k in METRIC_KEYS]
        cols += [s.terms[k][:, None] for k in self.term_names]
        return b, jnp.concatenate([c.astype(jnp.float32) for c in cols], axis=1)

    def _unpack(self, packed: np.ndarray) -> dict[str, np.ndarray]:
        n = self.obs_size
        out = {"obs": packed[:, :n], "terminal_obs": packed[:, n : 2 * n]}
        names = ["reward", "terminated", "truncated", "final_return", "final_length", "target_index", "traj_id",
                 "random_start"]
        names += list(METRIC_KEYS) + [f"reward_{k}" for k in self.term_names]
        for i, name in enumerate(names):
            out[name] = packed[:, 2 * n + i]
        for k in ("terminated", "truncated", "random_start", *sorted(BOOL_METRICS)):
            out[k] = out[k] > 0.5
        return out

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        """Start every env. ``options={"trajectory": name_or_path}`` flies that trajectory in
        every env (and its auto-resets) until a reset without it returns to the pool. A seed
        replays the same episodes; an unseeded reset after the first draws fresh ones."""
        options = check_reset_options(options)
        self._reset, self._packed_step = self._functions(options.get("trajectory"))
        if seed is not None:
            self._seed, self._unseeded_resets = check_seed(seed), 0
            key = seed_key(self._seed)
        elif self._batch is None:
            key = seed_key(self._seed)
        else:
            self._unseeded_resets += 1
            key = jax.random.fold_in(seed_key(self._seed), self._unseeded_resets)
        self._batch = self._reset(key, self.num_envs)
        return np.asarray(self._batch.env.obs)

    def step(self, actions) -> dict[str, np.ndarray]:
        if self._batch is None:
            raise RuntimeError("call reset() before step()")
        actions = check_action(actions, self.num_envs).astype(np.float32)  # the CPU env's check
        self._batch, packed = self._packed_step(self._batch, actions)
        return self._unpack(np.asarray(packed))

    def domain_params(self) -> dict[str, np.ndarray]:
        """Each env's current domain-randomisation draw (``dr_<name>``: (N,) or (N, 3)); {} when off."""
        if self._batch is None or self._batch.env.dr is None:
            return {}
        params = self._batch.env.dr.params
        return {f"dr_{k}": np.asarray(getattr(params, k)) for k in params._fields}

    def trajectory_names(self, traj_ids) -> list[str]:
        return [self.env.table.names[int(i)] for i in traj_ids]

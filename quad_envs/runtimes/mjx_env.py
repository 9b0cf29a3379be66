"""QuadTrack stepped in MuJoCo MJX (JAX): the batched env used for training.

Brax-style: :class:`MjxQuadTrack` holds only static configuration; :class:`EnvState` is an
immutable pytree; ``reset(key) -> EnvState`` and ``step(state, action) -> EnvState`` are pure
functions of one env. :func:`batched` vmaps them and adds auto-reset. Controller, drag,
targets, observation, reward, termination and tracking error are the functions of
:mod:`quad_envs.task.control` and :mod:`quad_envs.task.tracking`, the same code the CPU env runs.

Only the rigid-body state (qpos, qvel) is carried between steps: every physics substep
rebuilds an ``mjx.Data`` from a template, which is exact for this model (no constraints, no
activations, no warm-start) and keeps the batch small in memory.
"""

from __future__ import annotations

import contextlib
import io
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs import dataset as trajectory_data
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import ACTION_SIZE, make_actuation, sanitize_action
from quad_envs.runtimes.pools import flyable_pool
from quad_envs.task.model import VehicleParams, load_model, qpos_qvel_from_state, state_from_qpos_qvel
from quad_envs.task.observation import ObsLayout
from quad_envs.task.rigid_body import rigid_body_step
from quad_envs.task.tracking import (BOOL_METRICS, METRIC_KEYS, START_NOISE_DRAWS, TaskState, initial_task_state,
                                     make_task_step, reset_observation, start_state)

with contextlib.redirect_stdout(io.StringIO()):  # mjx prints when the optional warp is absent
    from mujoco import mjx


class EnvState(NamedTuple):
    qpos: jax.Array  # (7,)
    qvel: jax.Array  # (6,)
    task: TaskState
    traj_id: jax.Array  # index into the padded trajectory table
    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    terms: dict  # weighted reward terms of the last step
    metrics: dict  # tracking error, target index, flags of the last step
    key: jax.Array


class TrajectoryTable(NamedTuple):
    """Trajectories padded to one shape so that the step compiles once for the dataset."""

    points: jax.Array  # (T, P, 3), each padded with its last point
    n_points: jax.Array  # (T,)
    names: tuple[str, ...]

    @classmethod
    def from_entries(cls, entries: Sequence[str]) -> "TrajectoryTable":
        trajs = [trajectory_data.load(e) for e in entries]
        width = max(len(t.points) for t in trajs)
        pts = np.stack([np.concatenate([t.points, np.repeat(t.points[-1:], width - len(t.points), 0)]) for t in trajs])
        return cls(jnp.asarray(pts, jnp.float32), jnp.asarray([len(t.points) for t in trajs], jnp.int32),
                   tuple(t.name for t in trajs))


class MjxQuadTrack:
    """One QuadTrack env in MJX. Args mirror :class:`quad_envs.runtimes.cpu_env.QuadTrackEnv`."""

    def __init__(
        self,
        trajectories: str | Sequence[str] | None = "all",
        config: EnvConfig | None = None,
        physics: str = "mjx",
        **overrides,
    ):
        """``physics="rigid_body"`` swaps mjx.step for the hand-written step of
        :mod:`quad_envs.task.rigid_body` (the benchmark's ceiling); everything else is the same."""
        if physics not in ("mjx", "rigid_body"):
            raise ValueError(f"physics must be 'mjx' or 'rigid_body', got {physics!r}")
        self.physics_kind = physics
        self.config = make_config(config, **overrides)
        self.model = load_model(self.config.timing.sim_dt)
        self.vehicle = VehicleParams.from_model(self.model)
        self.ctrl_dt = self.vehicle.sim_dt * self.config.timing.n_substeps
        self.mjx_model = mjx.put_model(self.model)
        self._data0 = mjx.make_data(self.mjx_model)
        self.entries, self.skipped_trajectories = flyable_pool(trajectories, self.config.task)
        self.table = TrajectoryTable.from_entries(self.entries)
        self._actuate = make_actuation(self.config, self.vehicle)
        self._task_step = make_task_step(self.config)
        self.obs_size = ObsLayout.from_task(self.config.task).size
        self.action_size = ACTION_SIZE

    # ------------------------------------------------------------------ pure API
    def reset(self, key: jax.Array, traj_id: jax.Array | None = None) -> EnvState:
        key, k_traj, k_noise = jax.random.split(key, 3)
        if traj_id is None:
            traj_id = jax.random.randint(k_traj, (), 0, len(self.table.names))
        traj_id = jnp.asarray(traj_id, jnp.int32)
        points, n_points = self.table.points[traj_id], self.table.n_points[traj_id]
        draws = jax.random.uniform(k_noise, (START_NOISE_DRAWS,), minval=-1.0, maxval=1.0)
        state = start_state(points[0], self.config.task.reset_noise, draws, xp=jnp)
        qpos, qvel = qpos_qvel_from_state(state, xp=jnp)
        zero = jnp.zeros(())
        metrics = {k: jnp.zeros((), bool) if k in BOOL_METRICS else zero for k in METRIC_KEYS}
        terms = {k: zero for k in self.config.reward.resolved_scales()}
        return EnvState(
            qpos=qpos,
            qvel=qvel,
            task=initial_task_state(state.pos, xp=jnp),
            traj_id=traj_id,
            obs=reset_observation(points, n_points, state, self.config, xp=jnp).astype(jnp.float32),
            reward=zero,
            terminated=jnp.zeros((), bool),
            truncated=jnp.zeros((), bool),
            terms=terms,
            metrics=metrics,
            key=key,
        )

    def physics(self, qpos, qvel, action):
        """n_substeps of (controller, drag) -> mjx.step, in a lax.scan."""
        body = self.vehicle.body_id
        nbody = self.model.nbody

        dt = self.vehicle.sim_dt

        def substep(carry, _):
            qpos, qvel = carry
            inputs = self._actuate(action, state_from_qpos_qvel(qpos, qvel), xp=jnp)
            if self.physics_kind == "rigid_body":
                return rigid_body_step(qpos, qvel, inputs.ctrl, inputs.xfrc, self.vehicle, dt, xp=jnp), None
            xfrc = jnp.zeros((nbody, 6)).at[body].set(inputs.xfrc)
            d = self._data0.replace(qpos=qpos, qvel=qvel, ctrl=inputs.ctrl, xfrc_applied=xfrc)
            d = mjx.step(self.mjx_model, d)
            return (d.qpos, d.qvel), None

        (qpos, qvel), _ = jax.lax.scan(
            substep, (qpos, qvel), None, length=self.config.timing.n_substeps, unroll=True
        )
        return qpos, qvel

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        action, nonfinite_action = sanitize_action(jnp.asarray(action, jnp.float32), xp=jnp)
        qpos, qvel = self.physics(state.qpos, state.qvel, action)
        finite = jnp.isfinite(qpos).all() & jnp.isfinite(qvel).all()
        points, n_points = self.table.points[state.traj_id], self.table.n_points[state.traj_id]
        res = self._task_step(points, n_points, state.task, state_from_qpos_qvel(qpos, qvel), finite, xp=jnp)
        metrics = dict(res.metrics, nonfinite_action=nonfinite_action, nonfinite_state=~finite)
        return state._replace(
            qpos=qpos,
            qvel=qvel,
            task=res.task,
            obs=res.obs.astype(jnp.float32),
            reward=jnp.asarray(res.reward, jnp.float32),
            terminated=res.terminated,
            truncated=res.truncated,
            terms={k: v.astype(jnp.float32) for k, v in res.terms.items()},
            metrics=metrics,
        )


class BatchState(NamedTuple):
    env: EnvState  # batched
    terminal_obs: jax.Array  # (N, obs) observation before an auto-reset (== obs otherwise)
    episode_return: jax.Array  # (N,) running return
    episode_length: jax.Array  # (N,)
    final_return: jax.Array  # (N,) return of the episode that ended this step
    final_length: jax.Array  # (N,)


def batched(env: MjxQuadTrack, fixed_traj_id: int | None = None):
    """(reset(key, n), step(batch, actions)) over N envs with auto-reset, both jitted.

    A finished env (terminated, truncated, or non-finite) is reset in the same step with a
    fresh trajectory draw; ``terminal_obs`` keeps its last observation. Other envs are
    untouched by it.
    """

    def reset_one(key):
        return env.reset(key, fixed_traj_id)

    def reset(key, n: int) -> BatchState:
        s = jax.vmap(reset_one)(jax.random.split(key, n))
        zf = jnp.zeros(n, jnp.float32)
        zi = jnp.zeros(n, jnp.int32)
        return BatchState(s, s.obs, zf, zi, zf, zi)

    def step_one(s: EnvState, action):
        s = env.step(s, action)
        done = s.terminated | s.truncated
        key, k_reset = jax.random.split(s.key)
        fresh = reset_one(k_reset)
        # Keep this step's outputs (reward, flags, metrics); restart the dynamic state.
        restarted = s._replace(qpos=fresh.qpos, qvel=fresh.qvel, task=fresh.task, traj_id=fresh.traj_id, obs=fresh.obs)
        out = jax.tree.map(lambda a, b: jnp.where(done, a, b), restarted, s)
        return out._replace(key=key), s.obs, done

    vstep = jax.vmap(step_one)

    def step(b: BatchState, actions) -> BatchState:
        s, terminal_obs, done = vstep(b.env, actions)
        ret = b.episode_return + s.reward
        length = b.episode_length + 1
        return BatchState(
            env=s,
            terminal_obs=terminal_obs,
            episode_return=jnp.where(done, 0.0, ret),
            episode_length=jnp.where(done, 0, length),
            final_return=ret,
            final_length=length,
        )

    return jax.jit(reset, static_argnums=1), jax.jit(step)

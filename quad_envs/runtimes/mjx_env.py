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
import copy
import io
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from quad_envs import dataset
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import ACTION_SIZE, make_actuation, sanitize_action
from quad_envs.runtimes.pools import flyable_pool
from quad_envs.task.model import VehicleParams, load_model, qpos_qvel_from_state, state_from_qpos_qvel
from quad_envs.task.observation import OBS_BOUND, ObsLayout
from quad_envs.task.rigid_body import rigid_body_step
from quad_envs.dataset.procedural import N_UNIFORMS, PROCEDURAL, ProceduralConfig, max_points, procedural_path
from quad_envs.task import randomization as dr
from quad_envs.task.randomization import DRState
from quad_envs.task.timed import path_table
from quad_envs.task.step_records import state_components
from quad_envs.task.tracking import (BOOL_METRICS, METRIC_KEYS, RANDOM_START_DRAWS, START_NOISE_DRAWS, TaskState,
                                     episode_start, initial_task_state, make_task_step, reset_observation, term_names)
from quad_envs.task.xp import as_array, parts

with contextlib.redirect_stdout(io.StringIO()):  # mjx prints when the optional warp is absent
    from mujoco import mjx

MJX_IMPLS = ("jax", "warp")
"""MJX's implementations: its JAX one, or MuJoCo Warp through MJX (``pip install .[warp]``, CUDA or CPU)."""
MJX_JACOBIANS = ("sparse", "dense")


def warp_problem() -> str | None:
    """Why MJX's Warp implementation cannot run here, or None when it can."""
    try:
        import warp  # noqa: F401
    except ImportError as exc:
        return f"warp-lang is not installed ({exc}); install the extra: pip install '.[warp]'"
    from mujoco.mjx._src import io as mjx_io

    if not getattr(mjx_io, "mjxw", None) or not mjx_io.mjxw.WARP_INSTALLED:
        return "mujoco-mjx does not find its Warp implementation (check the versions pinned by the [warp] extra)"
    return None


def put_physics_model(model, impl: str = "jax", jacobian: str = "sparse"):
    """(mjx.Model, data template) of ``model`` for ``impl``, with what this free body does not need
    switched off. Exact for a model without dof damping: Euler's implicit-damping pass (a second
    factorisation of M at every step) is skipped; the JAX implementation factorises M sparsely
    (a 6-dof chain: elementwise updates instead of a batched dense Cholesky)."""
    if impl not in MJX_IMPLS:
        raise ValueError(f"mjx_impl must be one of {MJX_IMPLS}, got {impl!r}")
    if jacobian not in MJX_JACOBIANS:
        raise ValueError(f"mjx_jacobian must be one of {MJX_JACOBIANS}, got {jacobian!r}")
    model = copy.copy(model)  # the caller's MjModel keeps its options
    if not np.any(model.dof_damping):
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    if impl == "warp":
        problem = warp_problem()
        if problem:
            raise RuntimeError(f"mjx_impl='warp': {problem}")
        import warp

        warp.config.quiet = True  # no line per kernel module loaded
        with contextlib.redirect_stdout(io.StringIO()):
            return mjx.put_model(model, impl="warp"), mjx.make_data(model, impl="warp")
    model.opt.jacobian = int(mujoco.mjtJacobian.mjJAC_SPARSE if jacobian == "sparse" else mujoco.mjtJacobian.mjJAC_DENSE)
    m = mjx.put_model(model, impl="jax")
    return m, mjx.make_data(m)


class SubstepInputs(NamedTuple):
    """What one physics substep applies, copied into mjx.Data."""

    ctrl: jax.Array  # (4,) rotor thrusts for the actuators
    xfrc: jax.Array  # (6,) world-frame [force, torque] on the body (drag, body wrench): xfrc_applied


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
    path: tuple | None = None  # (points (P, 3), n_points, arc (P,)) when the pool has procedural paths
    dr: DRState | None = None  # domain-randomisation draw, motor and action-queue state
    random_start: jax.Array | None = None  # () bool: this episode started at a random point (random_start_used)
    dr_level: jax.Array | None = None  # () float: where the DR ranges stand between start and end (a curriculum)


class TrajectoryTable(NamedTuple):
    """Trajectories padded to one shape so that the step compiles once for the dataset."""

    points: jax.Array  # (T, P, 3), each padded with its last point
    n_points: jax.Array  # (T,)
    names: tuple[str, ...]
    arc: jax.Array  # (T, P) cumulative arc length at each point (for the timed mode)

    @classmethod
    def from_entries(cls, entries: Sequence[str], min_width: int = 0) -> "TrajectoryTable":
        trajs = [dataset.load(e) for e in entries]
        if not trajs:  # procedural only: one placeholder row
            trajs = [dataset.Trajectory(PROCEDURAL, np.zeros((2, 3)))]
        width = max([len(t.points) for t in trajs] + [min_width])
        pts = np.stack([np.concatenate([t.points, np.repeat(t.points[-1:], width - len(t.points), 0)]) for t in trajs])
        arc = np.stack([path_table(p, xp=np)[1] for p in pts])
        return cls(jnp.asarray(pts, jnp.float32), jnp.asarray([len(t.points) for t in trajs], jnp.int32),
                   tuple(t.name for t in trajs), jnp.asarray(arc, jnp.float32))


class MjxQuadTrack:
    """One QuadTrack env in MJX. Args mirror :class:`quad_envs.runtimes.cpu_env.QuadTrackEnv`
    (``trajectories`` may come first by position; the rest are keywords)."""

    def __init__(
        self,
        trajectories: str | Sequence[str] | None = "all",
        *,
        config: EnvConfig | None = None,
        physics: str = "mjx",
        mjx_impl: str = "jax",
        mjx_jacobian: str = "sparse",
        dr_curriculum_end=None,
        **overrides,
    ):
        """``physics="rigid_body"`` swaps mjx.step for the hand-written step of
        :mod:`quad_envs.task.rigid_body` (the benchmark's ceiling); everything else is the same.
        ``mjx_impl`` picks MJX's implementation ("jax", or "warp": MuJoCo Warp), ``mjx_jacobian``
        the JAX implementation's mass-matrix form (see :func:`put_physics_model`).
        ``dr_curriculum_end`` (a DR spec or DRConfig) makes the DR ranges a curriculum: each env
        draws from the ranges ``EnvState.dr_level`` of the way from ``domain_randomization``'s
        (nominal when off) to these, its observation noise too; the level starts at 0 and the
        learner moves it (:func:`quad_envs.runtimes.mjx_mixed.with_dr_level`)."""
        if physics not in ("mjx", "rigid_body"):
            raise ValueError(f"physics must be 'mjx' or 'rigid_body', got {physics!r}")
        self.physics_kind = physics
        self.mjx_impl = mjx_impl
        self.config = make_config(config, **overrides)
        self.model = load_model(self.config.timing.sim_dt, self.config.vehicle)
        self.vehicle = VehicleParams.from_model(self.model)
        self.ctrl_dt = self.vehicle.sim_dt * self.config.timing.n_substeps
        self.mjx_model, self._data0 = put_physics_model(self.model, mjx_impl, mjx_jacobian)
        pool, self.skipped_trajectories = flyable_pool(trajectories, self.config.task)
        # entries: the dataset rows of the table; procedural paths get the id after them.
        self.entries, self._procedural_fraction = dataset.split_pool(pool)
        self.table = TrajectoryTable.from_entries(self.entries, max_points() if self._procedural_fraction else 0)
        if self._procedural_fraction:
            self.table = self.table._replace(names=(self.table.names if self.entries else ()) + (PROCEDURAL,))
        self._n_fixed = len(self.entries)
        self._actuation = make_actuation(self.config, self.vehicle)
        self._task_step = make_task_step(self.config, self.ctrl_dt)
        self._timed = self.config.task.reference_mode == "timed"
        self._dr = dr.resolve_dr(self.config.domain_randomization)
        self._dr_end = dr.resolve_dr(dr_curriculum_end) if dr_curriculum_end is not None else None
        self._dr_queue = self._dr
        if self._dr_end is not None:
            self._dr, self._dr_queue = dr.curriculum_ranges(self._dr, self._dr_end)
        if self._dr is not None:
            self._apply_dr = dr.make_randomized_actuation(
                self._actuation, self._dr, self.config.task.drag_coefficient, self.vehicle, self.vehicle.sim_dt)
        self._layout = ObsLayout.from_task(self.config.task)
        self.obs_size = self._layout.size
        self.action_size = ACTION_SIZE

    # ------------------------------------------------------------------ pure API
    def draw_path(self, key) -> tuple[jax.Array, jax.Array, jax.Array]:
        """A procedural path padded to the table's width: (points (P, 3), n_points, cumulative
        arc length at each point (P,))."""
        drawn, n_drawn, _ = procedural_path(jax.random.uniform(key, (N_UNIFORMS,)), ProceduralConfig(), xp=jnp)
        width = self.table.points.shape[1]
        drawn = jnp.concatenate([drawn, jnp.repeat(drawn[-1:], width - drawn.shape[0], 0)]).astype(self.table.points.dtype)
        return drawn, n_drawn, path_table(drawn, xp=jnp)[1]

    def reset(self, key: jax.Array, traj_id: jax.Array | None = None, dr_params: dr.DRParams | None = None,
              path: tuple | None = None, dr_level=None) -> EnvState:
        """``dr_params`` fixes the domain-randomisation draw (the parity test passes the CPU env's);
        ``path`` a procedural path from :meth:`draw_path` (the batch passes pre-drawn ones);
        ``dr_level`` the curriculum's level (0 when None; ignored without a curriculum)."""
        key, k_traj, k_noise = jax.random.split(key, 3)
        if traj_id is None and self._procedural_fraction and self._n_fixed:
            k_traj, k_mix = jax.random.split(k_traj)
            fixed_id = jax.random.randint(k_traj, (), 0, self._n_fixed)
            traj_id = jnp.where(jax.random.uniform(k_mix) < self._procedural_fraction, self._n_fixed, fixed_id)
        elif traj_id is None:
            traj_id = jax.random.randint(k_traj, (), 0, len(self.table.names))
        traj_id = jnp.asarray(traj_id, jnp.int32)
        points, n_points, arc = self.table.points[traj_id], self.table.n_points[traj_id], self.table.arc[traj_id]
        if self._procedural_fraction:
            key, k_path = jax.random.split(key)
            drawn, n_drawn, arc_drawn = self.draw_path(k_path) if path is None else path
            is_proc = traj_id == self._n_fixed
            points = jnp.where(is_proc, drawn, points)
            n_points = jnp.where(is_proc, n_drawn, n_points)
            arc = jnp.where(is_proc, arc_drawn, arc)
        task = self.config.task
        noise_draws = jax.random.uniform(k_noise, (START_NOISE_DRAWS,), minval=-1.0, maxval=1.0)
        start_draws = speed_draw = None
        if task.random_start > 0:
            key, k_start = jax.random.split(key)
            start_draws = jax.random.uniform(k_start, (RANDOM_START_DRAWS,))
        if self._timed:
            key, k_speed = jax.random.split(key)
            speed_draw = jax.random.uniform(k_speed)
        state, first, speed, at_random = episode_start(points, n_points, task, noise_draws, start_draws, speed_draw,
                                                       xp=jnp)
        dr_state, obs_noise = None, 0.0
        if self._dr_end is not None:
            dr_level = jnp.asarray(0.0 if dr_level is None else dr_level, jnp.float32)
        else:
            dr_level = None
        if self._dr is not None:
            key, k_dr, k_obs = jax.random.split(key, 3)
            if dr_params is None:
                u = jax.random.uniform(k_dr, (dr.N_DR_UNIFORMS,))
                dr_params = dr.draw_params(u, self._dr, xp=jnp) if dr_level is None else \
                    dr.draw_params_between(u, self._dr, self._dr_end, dr_level, xp=jnp)
            dr_state = dr.initial_dr_state(dr.DRParams(*(jnp.asarray(v) for v in dr_params)), self._dr_queue,
                                           self.vehicle, xp=jnp)
            obs_noise = self._obs_noise(k_obs, dr_level)
        qpos, qvel = qpos_qvel_from_state(state, xp=jnp)
        zero = jnp.zeros(())
        metrics = {k: jnp.zeros((), bool) if k in BOOL_METRICS else zero for k in METRIC_KEYS}
        terms = {k: zero for k in term_names(self.config)}
        return EnvState(
            qpos=qpos,
            qvel=qvel,
            task=initial_task_state(state.pos, speed, first, xp=jnp, error_integral=self.config.task.observe_error_integral),
            traj_id=traj_id,
            obs=self._clip(reset_observation(points, n_points, state, self.config, speed, first, xp=jnp, path_arc=arc)
                           + obs_noise),
            reward=zero,
            terminated=jnp.zeros((), bool),
            truncated=jnp.zeros((), bool),
            terms=terms,
            metrics=metrics,
            key=key,
            path=(points, n_points, arc) if self._procedural_fraction else None,
            dr=dr_state,
            random_start=jnp.asarray(at_random, bool),
            dr_level=dr_level,
        )

    def _obs_noise(self, key, level=None):
        normals = jax.random.normal(key, (dr.N_DR_NORMALS,))
        noise = dr.observation_noise(normals, self._dr, self._layout, xp=jnp)
        if level is None:
            return noise
        # linear in the stds: the noise of the stds level of the way to the end's
        return noise + level * (dr.observation_noise(normals, self._dr_end, self._layout, xp=jnp) - noise)

    @property
    def privileged_size(self) -> int:
        """Length of :meth:`privileged` (0 without domain randomisation)."""
        return dr.PRIVILEGED_SIZE if self._dr is not None else 0

    def privileged(self, state: EnvState) -> jax.Array:
        """(privileged_size,) what an asymmetric critic sees beyond the observation
        (:func:`quad_envs.task.randomization.privileged_features`)."""
        if state.dr is None:
            return jnp.zeros((0,), jnp.float32)
        return dr.privileged_features(state.dr, state.task.step, self._dr.push_steps, self.vehicle, xp=jnp)

    @staticmethod
    def _clip(obs):
        return jnp.clip(obs, -OBS_BOUND, OBS_BOUND).astype(jnp.float32)

    def physics(self, qpos, qvel, action, dr_state=None, step=None):
        """n_substeps of (controller, drag) -> mjx.step, in a lax.scan; with domain
        randomisation, of :func:`quad_envs.task.randomization.make_randomized_actuation`."""
        body = self.vehicle.body_id
        nbody = self.model.nbody

        dt = self.vehicle.sim_dt

        def advance(qpos, qvel, inputs):
            if self.physics_kind == "rigid_body":
                return rigid_body_step(qpos, qvel, inputs.ctrl, inputs.xfrc, self.vehicle, dt, xp=jnp)
            xfrc = jnp.zeros((nbody, 6)).at[body].set(inputs.xfrc)
            d = self._data0.replace(qpos=qpos, qvel=qvel, ctrl=inputs.ctrl, xfrc_applied=xfrc)
            d = mjx.step(self.mjx_model, d)
            return d.qpos, d.qvel

        # The task's actuation on components: the action's and the state's columns in, the
        # substep's ctrl and xfrc stacked back into arrays.
        decode, apply = self._actuation

        def components(qpos, qvel):
            return state_components(state_from_qpos_qvel(qpos, qvel))

        def inputs(ctrl, xfrc):
            return SubstepInputs(as_array(ctrl, xp=jnp), as_array(xfrc, xp=jnp))

        def substep(carry, _):
            qpos, qvel = carry
            return advance(qpos, qvel, inputs(*apply(decode(parts(action)), components(qpos, qvel), xp=jnp))), None

        def substep_dr(carry, _):
            qpos, qvel, drs = carry
            (ctrl, xfrc), drs = self._apply_dr(decode(parts(action)), components(qpos, qvel), drs, step, xp=jnp)
            return (*advance(qpos, qvel, inputs(ctrl, xfrc)), drs), None

        n = self.config.timing.n_substeps
        if dr_state is not None:
            (qpos, qvel, dr_state), _ = jax.lax.scan(substep_dr, (qpos, qvel, dr_state), None, length=n, unroll=True)
            return qpos, qvel, dr_state
        (qpos, qvel), _ = jax.lax.scan(substep, (qpos, qvel), None, length=n, unroll=True)
        return qpos, qvel

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        clean, nonfinite_action = sanitize_action(parts(jnp.asarray(action, jnp.float32)), xp=jnp)
        action = as_array(clean, xp=jnp)
        key, dr_state = state.key, state.dr
        if dr_state is not None:
            applied, dr_state = dr.delayed_action(action, dr_state, xp=jnp)
            qpos, qvel, dr_state = self.physics(state.qpos, state.qvel, applied, dr_state, state.task.step)
        else:
            qpos, qvel = self.physics(state.qpos, state.qvel, action)
        finite = jnp.isfinite(qpos).all() & jnp.isfinite(qvel).all()
        if state.path is not None:
            points, n_points, arc = state.path
        else:
            t = state.traj_id
            points, n_points, arc = self.table.points[t], self.table.n_points[t], self.table.arc[t]
        res = self._task_step(points, n_points, state.task, state_from_qpos_qvel(qpos, qvel), finite, xp=jnp,
                              path_arc=arc, action=clean)
        obs = res.obs
        if dr_state is not None:
            key, k_obs = jax.random.split(key)
            obs = obs + self._obs_noise(k_obs, state.dr_level)
        metrics = dict(res.metrics, nonfinite_action=nonfinite_action, nonfinite_state=~finite)
        return state._replace(
            qpos=qpos,
            qvel=qvel,
            task=res.task,
            key=key,
            dr=dr_state,
            obs=self._clip(obs),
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
    path_pool: tuple | None = None  # procedural paths drawn ahead for auto-resets: (points, n, arc, key)
    privileged: jax.Array | None = None  # (N, P) MjxQuadTrack.privileged of env (batched(privileged=True))
    terminal_privileged: jax.Array | None = None  # (N, P) the same before an auto-reset


POOL_SHARE = 64
"""With procedural paths, each batch step draws min(N, max(16, ceil(N / POOL_SHARE))) new paths ahead, and the
envs that reset take them in turn (drawing N paths every step would cost more than the physics;
in the rare step where more envs reset than the pool holds, some share a path)."""


def batched(env: MjxQuadTrack, fixed_traj_id: int | None = None, privileged: bool = False):
    """(reset(key, n), step(batch, actions)) over N envs with auto-reset, both jitted.

    A finished env (terminated, truncated, or non-finite) is reset in the same step with a
    fresh trajectory draw; ``terminal_obs`` keeps its last observation. Other envs are
    untouched by it. ``privileged``: the batch carries :meth:`MjxQuadTrack.privileged` of
    every env, and of its last state before an auto-reset (for an asymmetric critic).
    """
    vpriv = jax.vmap(env.privileged) if privileged else (lambda s: None)

    def reset_one(key, dr_level=None):
        return env.reset(key, fixed_traj_id, dr_level=dr_level)

    procedural = bool(env._procedural_fraction)

    def draw_pool(key, size):
        key, k_draw = jax.random.split(key)
        points, n_points, arc = jax.vmap(env.draw_path)(jax.random.split(k_draw, size))
        return points, n_points, arc, key

    def reset(key, n: int) -> BatchState:
        s = jax.vmap(reset_one)(jax.random.split(key, n))
        zf = jnp.zeros(n, jnp.float32)
        zi = jnp.zeros(n, jnp.int32)
        pool = draw_pool(jax.random.fold_in(key, 1), min(n, max(16, -(-n // POOL_SHARE)))) if procedural else None
        return BatchState(s, s.obs, zf, zi, zf, zi, pool, vpriv(s), vpriv(s))

    def step_pooled(b: BatchState, actions):
        s = jax.vmap(env.step)(b.env, actions)
        done = s.terminated | s.truncated
        keys = jax.vmap(jax.random.split)(s.key)
        points, n_points, arc, pool_key = b.path_pool
        slot = (jnp.cumsum(done) - 1) % points.shape[0]
        fresh = jax.vmap(lambda k, p, n, a, lv: env.reset(k, fixed_traj_id, path=(p, n, a), dr_level=lv))(
            keys[:, 1], points[slot], n_points[slot], arc[slot], s.dr_level)
        restarted = s._replace(qpos=fresh.qpos, qvel=fresh.qvel, task=fresh.task, traj_id=fresh.traj_id, obs=fresh.obs,
                               path=fresh.path, dr=fresh.dr, random_start=fresh.random_start)
        where = jax.vmap(lambda d, a, c: jax.tree.map(lambda x, y: jnp.where(d, x, y), a, c))
        out = where(done, restarted, s)._replace(key=keys[:, 0])
        return out, s, done, draw_pool(pool_key, points.shape[0])

    def step_one(s: EnvState, action):
        s = env.step(s, action)
        done = s.terminated | s.truncated
        key, k_reset = jax.random.split(s.key)
        fresh = reset_one(k_reset, s.dr_level)
        # Keep this step's outputs (reward, flags, metrics); restart the dynamic state.
        restarted = s._replace(qpos=fresh.qpos, qvel=fresh.qvel, task=fresh.task, traj_id=fresh.traj_id, obs=fresh.obs,
                               path=fresh.path, dr=fresh.dr, random_start=fresh.random_start)
        out = jax.tree.map(lambda a, b: jnp.where(done, a, b), restarted, s)
        return out._replace(key=key), s, done

    vstep = jax.vmap(step_one)

    def step(b: BatchState, actions) -> BatchState:
        pool = None
        if procedural:
            s, last, done, pool = step_pooled(b, actions)
        else:
            s, last, done = vstep(b.env, actions)
        ret = b.episode_return + s.reward
        length = b.episode_length + 1
        return BatchState(
            env=s,
            terminal_obs=last.obs,
            episode_return=jnp.where(done, 0.0, ret),
            episode_length=jnp.where(done, 0, length),
            final_return=ret,
            final_length=length,
            path_pool=pool,
            privileged=vpriv(s),
            terminal_privileged=vpriv(last),
        )

    return jax.jit(reset, static_argnums=1), jax.jit(step)

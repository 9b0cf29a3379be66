"""QuadTrack-v0: the trajectory-tracking task stepped in CPU MuJoCo, as a Gymnasium env.

Safe behaviour on bad actions: an action must be real numbers of shape (4,) (a list, or a
numpy array of an integer or float dtype); any other shape or dtype (bool, complex, (4, 1)) is
refused with a ValueError saying what was expected (:func:`quad_envs.task.control.check_action`,
which the MJX batch applies too). Entries are clipped to [-1, 1]; NaN
becomes 0 and +-inf becomes +-1 (see :func:`quad_envs.task.control.sanitize_action`), and
``info["nonfinite_action"]`` is True for that step. A non-finite physics state, or one MuJoCo
flagged unstable (its warning counters: it would silently reset the body to qpos0), terminates
the episode with ``info["nonfinite_state"]`` True and a zeroed observation. ``step`` after the
episode ended (terminated or truncated) without a ``reset`` raises a RuntimeError.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import gymnasium as gym
import mujoco
import numpy as np

from quad_envs import dataset
from quad_envs.runtimes.pools import DR_RESET_OPTIONS, RESET_OPTIONS, check_flyable, check_reset_options, flyable_pool
from quad_envs.runtimes.spaces import spaces
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import ACTION_SIZE, check_action, make_actuation, sanitize_action
from quad_envs.task.model import QuadState, VehicleParams, load_model, state_from_qpos_qvel
from quad_envs.dataset.procedural import PROCEDURAL
from quad_envs.dataset.procedural import draw as draw_procedural
from quad_envs.task import randomization as dr
from quad_envs.task.observation import OBS_BOUND, ObsLayout
from quad_envs.task.tracking import (RANDOM_START_DRAWS, START_NOISE_DRAWS, episode_start, initial_task_state,
                                     make_task_step, reset_observation, term_names)
from quad_envs.task.xp import clip_each, scalar

# MuJoCo's warnings that mean the state is not trustworthy (mj_step then resets it to qpos0).
_BAD_STATE_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                             mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL))


class QuadTrackEnv(gym.Env):
    """Follow a 3D waypoint trajectory with a quadrotor (the Crazyflie by default).

    Args (keywords only; the runtimes take them in one order: ``trajectories``, ``trajectory``,
    ``config``, then the rest):
        trajectories: the pool to draw from at each reset: a tag ("all",
            "common", "train", "held_out", a family), a name, a path, ``"procedural"`` (a new
            random path each reset), a mix such as ``"train+procedural"``, or a list.
        trajectory: instead, fix one trajectory (dataset name or CSV path) for every episode.
        config: an :class:`EnvConfig`; keyword overrides (see
            :func:`quad_envs.task.config.make_config`) change parts of it: ``action_mode`` ("ctbr",
            "rotor_thrust", "body_torque"), ``reward_variant`` ("report", "reference_code",
            "shaped"), ``max_steps``, ``n_targets``, ``reset_noise``,
            ``observe_previous_target``, ``end_on_completion``, ``domain_randomization`` (None,
            "train", "eval", a DRConfig), ``reference_mode`` ("waypoints", "timed"),
            ``reference_speed`` (m/s or a (lo, hi) range), ``vehicle`` ("crazyflie",
            "hummingbird", "racer" or the path of an MJCF; docs/env.md, "Vehicles").
        render_mode: None, "rgb_array" (off-screen) or "human" (MuJoCo viewer).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 100}

    def __init__(
        self,
        *,
        trajectories: str | Sequence[str] | None = "all",
        trajectory: str | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        **overrides,
    ):
        self.config = make_config(config, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.model = load_model(self.config.timing.sim_dt, self.config.vehicle)
        self.data = mujoco.MjData(self.model)
        self.vehicle = VehicleParams.from_model(self.model)
        self.ctrl_dt = self.vehicle.sim_dt * self.config.timing.n_substeps
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.ctrl_dt)))
        # The task's functions run on Python floats (namespace ``scalar``): no small-array overhead.
        self._actuation = make_actuation(self.config, self.vehicle)
        self._task_step = make_task_step(self.config, self.ctrl_dt)
        self._dr = dr.resolve_dr(self.config.domain_randomization)
        if self._dr is not None:
            self._apply_dr = dr.make_randomized_actuation(
                self._actuation, self._dr, self.config.task.drag_coefficient, self.vehicle, self.vehicle.sim_dt)
        self._dr_state = None
        self._n_substeps = self.config.timing.n_substeps
        self._body = self.vehicle.body_id
        self._reward_keys = tuple(f"reward_{k}" for k in term_names(self.config))  # the task step's order
        # Memoryviews of MjData's buffers (which it keeps for its lifetime): element reads and
        # writes of Python floats through them cost a fraction of numpy's.
        self._ctrl = memoryview(self.data.ctrl)
        self._xfrc = memoryview(self.data.xfrc_applied[self._body])
        self._qpos = memoryview(self.data.qpos)
        self._qvel = memoryview(self.data.qvel)
        self._warnings = tuple(self.data.warning[w] for w in _BAD_STATE_WARNINGS)  # live views

        task = self.config.task
        self._fixed = check_flyable(dataset.load(trajectory), task) if trajectory is not None else None
        # Fails at construction on a bad name or file, or an unflyable trajectory named on its own.
        self._pool, self.skipped_trajectories = ([trajectory], {}) if self._fixed is not None else \
            flyable_pool(trajectories, task)
        self._pool, self._procedural_fraction = dataset.split_pool(self._pool)
        self._layout = ObsLayout.from_task(task)

        self.observation_space, self.action_space = spaces(self.config)

        self.trajectory = self._fixed or self._draw_trajectory()
        self._set_points()
        self._task = None
        self._step_refused = "call reset() before step()"  # None while an episode runs
        self._random_start = None
        self._renderer = None
        self._viewer = None
        self._width, self._height = width, height

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = check_reset_options(options, RESET_OPTIONS + (DR_RESET_OPTIONS if self._dr is not None else ()))
        if "trajectory" in options and options["trajectory"] is not None:
            self.trajectory = check_flyable(dataset.load(options["trajectory"]), self.config.task)
        elif self._fixed is not None:
            self.trajectory = self._fixed
        else:
            self.trajectory = self._draw_trajectory()
        self._set_points()
        task, rng = self.config.task, self.np_random
        noise_draws = rng.uniform(-1.0, 1.0, START_NOISE_DRAWS) if task.reset_noise > 0 else None
        start_draws = rng.uniform(size=RANDOM_START_DRAWS) if task.random_start > 0 else None
        speed_draw = rng.uniform() if task.reference_mode == "timed" else None
        state, first, speed, at_random = episode_start(self._points, self._n_points, task, noise_draws, start_draws,
                                                       speed_draw, xp=np)
        first, speed = int(first), float(speed)
        # reported in step infos only when random starts are on
        self._random_start = bool(at_random) if start_draws is not None else None
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[0:3] = state.pos
        self.data.qpos[3:7] = state.quat
        self.data.qvel[0:3] = state.vel
        self.data.qvel[3:6] = state.ang_vel
        mujoco.mj_forward(self.model, self.data)
        state = QuadState(*(v.tolist() for v in state))
        self._task = initial_task_state(state.pos, speed, first, xp=scalar,
                                        error_integral=self.config.task.observe_error_integral)
        self._step_refused = None
        obs = reset_observation(self._point_list, self._n_points, state, self.config, speed, first, xp=scalar)
        info = {"trajectory": self.trajectory.name, "target_index": first, "tracking_error": 0.0}
        if self.config.task.reference_mode == "timed":
            info["reference_speed"] = speed
        if self._dr is not None:
            params = options.get("domain_params")
            if params is None:
                params = dr.draw_params(self.np_random.uniform(size=dr.N_DR_UNIFORMS), self._dr, xp=np)
            else:
                params = dr.check_params(params, self._dr)
            dr_state = dr.initial_dr_state(params, self._dr, self.vehicle, xp=np)
            # Python numbers for the float path; the action queue stays a numpy array.
            self._dr_state = dr_state._replace(params=dr.DRParams(*(np.asarray(v).tolist() for v in params)),
                                               motor=dr_state.motor.tolist())
            obs = self._noisy(obs)
            info.update(dr.params_info(params))
        return np.array(obs, np.float32), info

    def _set_points(self):
        self._points = np.asarray(self.trajectory.points)
        self._point_list = self._points.tolist()
        self._n_points = len(self._point_list)

    def _draw_trajectory(self) -> "dataset.Trajectory":
        rng = self.np_random
        if self._procedural_fraction and (not self._pool or rng.uniform() < self._procedural_fraction):
            points, family = draw_procedural(rng)
            return dataset.Trajectory(PROCEDURAL, points, ("procedural", family))
        return dataset.load(self._pool[rng.integers(len(self._pool))])

    def _noisy(self, obs: list) -> list:
        normals = self.np_random.standard_normal(dr.N_DR_NORMALS).tolist()
        noise = dr.observation_noise(normals, self._dr, self._layout, xp=scalar)
        return clip_each([o + n for o, n in zip(obs, noise)], -OBS_BOUND, OBS_BOUND, xp=scalar)

    def step(self, action):
        if self._step_refused:
            raise RuntimeError(self._step_refused)
        if type(action) is np.ndarray and action.shape == (ACTION_SIZE,) and action.dtype.kind == "f":
            values = action.tolist()  # the common case, without a copy through numpy
        else:
            values = check_action(action).tolist()
        action, nonfinite_action = sanitize_action(values, xp=scalar)
        if self._dr is None:
            state, finite = self._simulate(action)
        else:
            applied, self._dr_state = dr.delayed_action(np.array(action), self._dr_state, xp=np)
            state, finite = self._simulate(applied.tolist())
        task, obs, reward, terms, terminated, truncated, metrics = self._task_step(
            self._point_list, self._n_points, self._task, state, finite, xp=scalar, action=action)
        if self._dr is not None:
            obs = self._noisy(obs)
        self._task = task
        if terminated or truncated:  # Gymnasium: stepping on after the end is undefined; refused here
            self._step_refused = ("the episode has ended (terminated or truncated): call reset() before "
                                  "stepping again")
        info = dict(zip(self._reward_keys, terms.values()))  # Python numbers throughout
        info.update(metrics)
        info["trajectory"] = self.trajectory.name
        info["target_index"] = task.target_idx
        info["nonfinite_action"] = nonfinite_action
        info["nonfinite_state"] = not finite
        if self._random_start is not None:
            info["random_start"] = self._random_start  # this episode started at a random point
        if self.render_mode == "human":
            self.render()
        return np.array(obs, np.float32), reward, terminated, truncated, info

    def _simulate(self, action: list) -> tuple[QuadState, bool]:
        """The physics boundary: n_substeps of (controller, drag) -> mj_step, on Python floats;
        with domain randomisation, of :func:`quad_envs.task.randomization.make_randomized_actuation`.

        Returns the new state (fields as lists) and whether it is finite and trusted."""
        model, data, ctrl, xfrc, qpos, qvel = self.model, self.data, self._ctrl, self._xfrc, self._qpos, self._qvel
        decode, apply = self._actuation
        command, mj_step = decode(action), mujoco.mj_step
        state = state_from_qpos_qvel(qpos.tolist(), qvel.tolist())
        dr_state = self._dr_state
        for _ in range(self._n_substeps):
            if dr_state is None:
                c, f = apply(command, state, xp=scalar)
            else:
                (c, f), dr_state = self._apply_dr(command, state, dr_state, self._task.step, xp=scalar)
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = c
            xfrc[0], xfrc[1], xfrc[2], xfrc[3], xfrc[4], xfrc[5] = f
            mj_step(model, data)
            q, v = qpos.tolist(), qvel.tolist()
            state = state_from_qpos_qvel(q, v)
        self._dr_state = dr_state
        w0, w1, w2, w3 = self._warnings  # MuJoCo flagged a bad state this episode (mj_resetData clears them)
        # A sum is finite only if every entry is (MuJoCo resets past 1e10, far from overflow).
        return state, math.isfinite(sum(q) + sum(v)) and not (w0.number or w1.number or w2.number or w3.number)

    def state(self) -> QuadState:
        """A copy of the rigid-body state (never a view into MjData)."""
        return state_from_qpos_qvel(self.data.qpos.copy(), self.data.qvel.copy())

    # ------------------------------------------------------------- rendering
    def render(self):
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        if self.render_mode == "human":
            return self._render_human()
        return None

    def _render_rgb(self):
        from quad_envs.runtimes.rendering import PathRenderer

        if self._renderer is None:
            self._renderer = PathRenderer(self.model, self._width, self._height)
        return self._renderer.render(self.data, self._points, int(self._task.target_idx) if self._task else 1)

    def _render_human(self):
        from quad_envs.runtimes.rendering import open_viewer, draw_path

        if self._viewer is None:
            self._viewer = open_viewer(self.model, self.data)
        with self._viewer.lock():
            self._viewer.user_scn.ngeom = 0
            draw_path(self._viewer.user_scn, self._points, int(self._task.target_idx) if self._task else 1)
        self._viewer.sync()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

"""QuadTrack-v0: the trajectory-tracking task stepped in CPU MuJoCo, as a Gymnasium env.

Safe behaviour on bad actions: an action must be real numbers of shape (4,) (a list, or a
numpy array of an integer or float dtype); any other shape or dtype (bool, complex, (4, 1)) is
refused with a ValueError saying what was expected. Entries are clipped to [-1, 1]; NaN
becomes 0 and +-inf becomes +-1 (see :func:`quad_envs.task.control.sanitize_action`), and
``info["nonfinite_action"]`` is True for that step. A non-finite physics state, or one MuJoCo
flagged unstable (its warning counters: it would silently reset the body to qpos0), terminates
the episode with ``info["nonfinite_state"]`` True and a zeroed observation.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import mujoco
import numpy as np

from quad_envs import dataset as trajectory_data
from quad_envs.runtimes.pools import DR_RESET_OPTIONS, RESET_OPTIONS, check_flyable, check_reset_options, flyable_pool
from quad_envs.runtimes.spaces import spaces
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import ACTION_SIZE, make_actuation, sanitize_action
from quad_envs.task.model import QuadState, VehicleParams, load_model, state_from_qpos_qvel
from quad_envs.dataset.procedural import PROCEDURAL
from quad_envs.dataset.procedural import draw as draw_procedural
from quad_envs.task import randomization as dr
from quad_envs.task.observation import OBS_BOUND, ObsLayout
from quad_envs.task.timed import draw_speed
from quad_envs.task.tracking import (RANDOM_START_DRAWS, START_NOISE_DRAWS, initial_task_state, make_task_step,
                                     random_start, reset_observation, start_state)

# MuJoCo's warnings that mean the state is not trustworthy (mj_step then resets it to qpos0).
_BAD_STATE_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                             mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL))


def check_action(action) -> np.ndarray:
    """The action as a float64 array of shape (4,), or a ValueError saying what was expected."""
    a = np.asarray(action)
    if a.shape != (ACTION_SIZE,) or a.dtype.kind not in "fiu":
        raise ValueError(f"action must be {ACTION_SIZE} real numbers, shape ({ACTION_SIZE},); "
                         f"got shape {a.shape} of dtype {a.dtype}")
    return a.astype(np.float64)


class QuadTrackEnv(gym.Env):
    """Follow a 3D waypoint trajectory with a Crazyflie-class quadrotor.

    Args:
        trajectory: fix one trajectory (dataset name or CSV path) for every episode.
        trajectories: otherwise the pool to draw from at each reset: a tag ("all",
            "common", "train", "held_out", a family), a name, a path, ``"procedural"`` (a new
            random path each reset), a mix such as ``"train+procedural"``, or a list.
        config: an :class:`EnvConfig`; keyword overrides (see
            :func:`quad_envs.task.config.make_config`) change parts of it: ``action_mode`` ("ctbr",
            "rotor_thrust", "body_torque"), ``reward_variant`` ("report", "reference_code",
            "shaped"), ``max_steps``, ``n_targets``, ``reset_noise``,
            ``observe_previous_target``, ``end_on_completion``, ``domain_randomization`` (None,
            "train", "eval", a DRConfig), ``reference_mode`` ("waypoints", "timed"),
            ``reference_speed`` (m/s or a (lo, hi) range).
        render_mode: None, "rgb_array" (off-screen) or "human" (MuJoCo viewer).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 100}

    def __init__(
        self,
        trajectory: str | None = None,
        trajectories: str | Sequence[str] | None = "all",
        config: EnvConfig | None = None,
        *,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        **overrides,
    ):
        self.config = make_config(config, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.model = load_model(self.config.timing.sim_dt)
        self.data = mujoco.MjData(self.model)
        self.vehicle = VehicleParams.from_model(self.model)
        self.ctrl_dt = self.vehicle.sim_dt * self.config.timing.n_substeps
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.ctrl_dt)))
        self._actuate = make_actuation(self.config, self.vehicle)
        self._task_step = make_task_step(self.config, self.ctrl_dt)
        self._dr = dr.resolve_dr(self.config.domain_randomization)
        if self._dr is not None:
            self._actuate_dr = dr.make_randomized_actuation(
                self._actuate, self._dr, self.config.task.drag_coefficient, self.vehicle, self.vehicle.sim_dt)
        self._dr_state = None
        self._n_substeps = self.config.timing.n_substeps
        self._body = self.vehicle.body_id

        task = self.config.task
        self._fixed = check_flyable(trajectory_data.load(trajectory), task) if trajectory is not None else None
        # Fails at construction on a bad name or file, or an unflyable trajectory named on its own.
        self._pool, self.skipped_trajectories = ([trajectory], {}) if self._fixed is not None else \
            flyable_pool(trajectories, task)
        self._pool, self._procedural_fraction = trajectory_data.split_pool(self._pool)
        self._layout = ObsLayout.from_task(task)

        self.observation_space, self.action_space = spaces(self.config)

        self.trajectory = self._fixed or self._draw_trajectory()
        self._points = np.asarray(self.trajectory.points)
        self._task = None
        self._renderer = None
        self._viewer = None
        self._width, self._height = width, height

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = check_reset_options(options, RESET_OPTIONS + (DR_RESET_OPTIONS if self._dr is not None else ()))
        if "trajectory" in options and options["trajectory"] is not None:
            self.trajectory = check_flyable(trajectory_data.load(options["trajectory"]), self.config.task)
        elif self._fixed is not None:
            self.trajectory = self._fixed
        else:
            self.trajectory = self._draw_trajectory()
        self._points = np.asarray(self.trajectory.points)
        noise = self.config.task.reset_noise
        draws = self.np_random.uniform(-1.0, 1.0, START_NOISE_DRAWS) if noise > 0 else None
        first, start_pos, start_vel = 1, self._points[0], None
        if self.config.task.random_start > 0:
            k, start_pos, start_vel = random_start(self._points, len(self._points),
                                                   self.np_random.uniform(size=RANDOM_START_DRAWS), self.config.task, xp=np)
            first = int(k) + 1
        state = start_state(start_pos.astype(np.float64), noise, draws, xp=np)
        if start_vel is not None:
            state = state._replace(vel=state.vel + start_vel)
        speed = 0.0
        if self.config.task.reference_mode == "timed":
            speed = float(draw_speed(self.np_random.uniform(), self.config.task.reference_speed))
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[0:3] = state.pos
        self.data.qpos[3:7] = state.quat
        self.data.qvel[0:3] = state.vel
        self.data.qvel[3:6] = state.ang_vel
        mujoco.mj_forward(self.model, self.data)
        self._task = initial_task_state(state.pos.copy(), speed, first, xp=np)
        obs = reset_observation(self._points, len(self._points), state, self.config, speed, first, xp=np)
        info = {"trajectory": self.trajectory.name, "target_index": first, "tracking_error": 0.0}
        if self.config.task.reference_mode == "timed":
            info["reference_speed"] = speed
        if self._dr is not None:
            params = options.get("domain_params")
            if params is None:
                params = dr.draw_params(self.np_random.uniform(size=dr.N_DR_UNIFORMS), self._dr, xp=np)
            elif not isinstance(params, dr.DRParams):
                raise ValueError(f"reset option domain_params must be a DRParams, got {type(params).__name__}")
            self._dr_state = dr.initial_dr_state(params, self._dr, self.vehicle, xp=np)
            obs = self._noisy(obs)
            info.update(dr.params_info(params))
        return obs.astype(np.float32), info

    def _draw_trajectory(self) -> "trajectory_data.Trajectory":
        rng = self.np_random
        if self._procedural_fraction and (not self._pool or rng.uniform() < self._procedural_fraction):
            points, family = draw_procedural(rng)
            return trajectory_data.Trajectory(PROCEDURAL, points, ("procedural", family))
        return trajectory_data.load(self._pool[rng.integers(len(self._pool))])

    def _noisy(self, obs):
        noise = dr.observation_noise(self.np_random.standard_normal(dr.N_DR_NORMALS), self._dr, self._layout, xp=np)
        return np.clip(obs + noise, -OBS_BOUND, OBS_BOUND)

    def step(self, action):
        if self._task is None:
            raise RuntimeError("call reset() before step()")
        action, nonfinite_action = sanitize_action(check_action(action), xp=np)
        if self._dr is not None:
            action, self._dr_state = dr.delayed_action(action, self._dr_state, xp=np)
        finite = self._simulate(action)
        state = self.state()
        res = self._task_step(self._points, len(self._points), self._task, state, finite, xp=np)
        if self._dr is not None:
            res = res._replace(obs=self._noisy(res.obs))
        self._task = res.task
        info = {f"reward_{k}": float(v) for k, v in res.terms.items()}
        info.update({k: (bool(v) if v.dtype == bool else float(v)) for k, v in res.metrics.items()})
        info.update(
            trajectory=self.trajectory.name,
            target_index=int(res.task.target_idx),
            nonfinite_action=bool(nonfinite_action),
            nonfinite_state=not finite,
        )
        if self.render_mode == "human":
            self.render()
        return res.obs.astype(np.float32), float(res.reward), bool(res.terminated), bool(res.truncated), info

    def _simulate(self, action) -> bool:
        """The physics boundary: n_substeps of (controller, drag) -> mj_step; with domain
        randomisation, of :func:`quad_envs.task.randomization.make_randomized_actuation`."""
        model, data = self.model, self.data
        xfrc = data.xfrc_applied[self._body]
        step = self._task.step
        for _ in range(self._n_substeps):
            if self._dr is None:
                inputs = self._actuate(action, self.state(), xp=np)
            else:
                inputs, self._dr_state = self._actuate_dr(action, self.state(), self._dr_state, step, xp=np)
            data.ctrl[:] = inputs.ctrl
            xfrc[:] = inputs.xfrc
            mujoco.mj_step(model, data)
        return bool(np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()) and not self._mujoco_warned()

    def _mujoco_warned(self) -> bool:
        """MuJoCo flagged the state as bad this episode (mj_resetData clears the counters)."""
        warning = self.data.warning
        return any(warning[w].number for w in _BAD_STATE_WARNINGS)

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

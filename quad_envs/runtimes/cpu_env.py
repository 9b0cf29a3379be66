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
from quad_envs.runtimes.pools import check_flyable, check_reset_options, flyable_pool
from quad_envs.runtimes.spaces import spaces
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import ACTION_SIZE, make_actuation, sanitize_action
from quad_envs.task.model import QuadState, VehicleParams, load_model, state_from_qpos_qvel
from quad_envs.task.tracking import START_NOISE_DRAWS, initial_task_state, make_task_step, reset_observation, start_state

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
            "common", "train", "held_out", a family), a name, a path, or a list.
        config: an :class:`EnvConfig`; keyword overrides (see
            :func:`quad_envs.task.config.make_config`) change parts of it: ``action_mode`` ("ctbr",
            "rotor_thrust", "body_torque"), ``reward_variant`` ("report", "reference_code",
            "shaped"), ``max_steps``, ``n_targets``, ``reset_noise``,
            ``observe_previous_target``, ``end_on_completion``.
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
        self._task_step = make_task_step(self.config)
        self._n_substeps = self.config.timing.n_substeps
        self._body = self.vehicle.body_id

        task = self.config.task
        self._fixed = check_flyable(trajectory_data.load(trajectory), task) if trajectory is not None else None
        # Fails at construction on a bad name or file, or an unflyable trajectory named on its own.
        self._pool, self.skipped_trajectories = ([trajectory], {}) if self._fixed is not None else \
            flyable_pool(trajectories, task)

        self.observation_space, self.action_space = spaces(self.config)

        self.trajectory = self._fixed or trajectory_data.load(self._pool[0])
        self._points = np.asarray(self.trajectory.points)
        self._task = None
        self._renderer = None
        self._viewer = None
        self._width, self._height = width, height

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = check_reset_options(options)
        if "trajectory" in options and options["trajectory"] is not None:
            self.trajectory = check_flyable(trajectory_data.load(options["trajectory"]), self.config.task)
        elif self._fixed is not None:
            self.trajectory = self._fixed
        else:
            self.trajectory = trajectory_data.load(self._pool[self.np_random.integers(len(self._pool))])
        self._points = np.asarray(self.trajectory.points)
        noise = self.config.task.reset_noise
        draws = self.np_random.uniform(-1.0, 1.0, START_NOISE_DRAWS) if noise > 0 else None
        state = start_state(self._points[0].astype(np.float64), noise, draws, xp=np)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[0:3] = state.pos
        self.data.qpos[3:7] = state.quat
        self.data.qvel[0:3] = state.vel
        self.data.qvel[3:6] = state.ang_vel
        mujoco.mj_forward(self.model, self.data)
        self._task = initial_task_state(state.pos.copy(), xp=np)
        obs = reset_observation(self._points, len(self._points), state, self.config, xp=np)
        info = {"trajectory": self.trajectory.name, "target_index": 1, "tracking_error": 0.0}
        return obs.astype(np.float32), info

    def step(self, action):
        if self._task is None:
            raise RuntimeError("call reset() before step()")
        action, nonfinite_action = sanitize_action(check_action(action), xp=np)
        finite = self._simulate(action)
        state = self.state()
        res = self._task_step(self._points, len(self._points), self._task, state, finite, xp=np)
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
        """The physics boundary: n_substeps of (controller, drag) -> mj_step."""
        model, data = self.model, self.data
        xfrc = data.xfrc_applied[self._body]
        for _ in range(self._n_substeps):
            inputs = self._actuate(action, self.state(), xp=np)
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

"""The classical controller of the timed reference: position tracking with feed-forward.

The named policy ``baseline_timed`` (``quadtrack-bench --policy baseline_timed
--reference-mode timed``). ``baseline`` reads the targets as waypoints to reach; in the timed
mode they are the schedule's next points, ``SCHEDULE_DT`` apart (:mod:`quad_envs.task.timed`),
and the task is to be at the scheduled point now. This controller tracks that point as the
geometric / differential-flatness tracking controllers do (Lee, Leok and McClamroch 2010;
Mellinger and Kumar 2011):

1. **Reference.** A quadratic in time through the observed points (at ``dt, 2 dt, 3 dt``;
   least squares for more) gives, at the current time, the scheduled point relative to the
   drone (the position error ``e_p``), the reference velocity ``v_r`` and acceleration ``a_r``
   (:func:`schedule_state`). The velocity is taken ``LEAD`` s ahead: the acceleration the
   drone is given arrives ~0.1 s later (the attitude must turn first).
2. **Desired acceleration** ``a = a_r + K_POS e_p + K_VEL (v_r - v) + drag / m`` (the env's
   quadratic air drag, ``TaskConfig.drag_coefficient``, at the drone's velocity).
3. **Attitude and thrust** as ``baseline`` (:func:`quad_envs.agents.baseline.ctbr_action`):
   thrust along ``a + g``, yaw held at 0, attitude error on SO(3) to a body-rate command,
   thrust ``m (a + g) . z_body``. The tilt cap ``MAX_TILT`` leaves thrust for attitude control
   at the sideways limit of the rotors.

It reads the vehicle as ``baseline`` does (:meth:`BaselineController.from_env_config`) and
keeps no state: an action is a function of the observation alone. A config in the waypoint
mode is refused (``baseline`` flies that), and so is an observation whose reference-mode entry
(``observe_reference_mode``) says waypoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_envs.agents.baseline import K_ATT, K_RATE_DAMP, BaselineController, ctbr_action
from quad_envs.task.config import EnvConfig
from quad_envs.task.control import quat_to_rotmat
from quad_envs.task.observation import ObsLayout
from quad_envs.task.timed import SCHEDULE_DT

K_POS = 20.0
"""Horizontal position gain (1/s^2)."""
K_VEL = 8.0
"""Velocity gain (1/s). With K_POS: natural frequency 4.5 rad/s, damping 0.9; the attitude
must turn before the drone accelerates sideways, which bounds these."""
K_POS_Z = 60.0
"""Vertical position gain (1/s^2): the thrust acts at once, so the vertical loop is stiffer."""
K_VEL_Z = 14.0
"""Vertical velocity gain (1/s)."""
FEED_FORWARD = 1.0
"""Weight of the reference acceleration (0 turns the feed-forward off)."""
LEAD = 0.0
"""The reference velocity is taken this far ahead of now (s)."""
MAX_ACCEL = 20.0
"""Largest commanded acceleration before gravity is added (m/s^2)."""
MAX_ATT_DECEL = 50.0
"""Angular deceleration (rad/s^2) the attitude loop plans for (``ctbr_action``)."""
RATE_FEED_FORWARD = 0.0
"""Weight of the desired attitude's own rate (from the desired acceleration's rate of change)."""
MAX_TILT = np.radians(60.0)
"""Largest tilt of the commanded thrust from vertical (rad)."""
END_TOL = 1e-6
"""Consecutive observed points closer than this (m) are the schedule held at the path's end."""


@dataclass(frozen=True)
class TimedGains:
    """The gains of :class:`TimedBaselineController` (defaults: the module constants)."""

    k_pos: float = K_POS
    k_vel: float = K_VEL
    k_pos_z: float = K_POS_Z
    k_vel_z: float = K_VEL_Z
    feed_forward: float = FEED_FORWARD
    lead: float = LEAD
    max_accel: float = MAX_ACCEL
    max_tilt: float = MAX_TILT
    max_att_decel: float | None = MAX_ATT_DECEL
    rate_feed_forward: float = RATE_FEED_FORWARD
    k_att: float = K_ATT
    k_rate_damp: float = K_RATE_DAMP


def schedule_state(targets, dt: float = SCHEDULE_DT, at: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(scheduled point now relative to the drone (m), reference velocity at ``at`` s from now
    (m/s), reference acceleration (m/s^2), whether the path's end is in view) from the observed
    schedule points ``targets`` (k, 3), relative to the drone, at ``dt, 2 dt, ..., k dt`` from
    now: the least-squares polynomial in time of degree min(k - 1, 2) through them (one point:
    no velocity, two: no acceleration). Exact on a line and on the ramp from rest; on a curve
    the acceleration is the mean over the points' span, which also smooths the polyline's
    corners (a constant-turn model through the points is exact on a circle but follows the
    corners: it flew worse).

    At the path's end the schedule holds its last point; the fit would read that as braking.
    When the last observed points repeat (the end is in view), the caller should not trust
    the fit (:meth:`TimedBaselineController.acceleration` keeps the drone's velocity)."""
    p = np.asarray(targets, dtype=float).reshape(-1, 3)
    k = len(p)
    at_end = k > 1 and bool(np.linalg.norm(p[-1] - p[-2]) < END_TOL)
    times = dt * np.arange(1, k + 1)
    degree = min(k - 1, 2)
    basis = np.vander(times, degree + 1, increasing=True)  # 1, t, t^2
    coef = np.linalg.lstsq(basis, p, rcond=None)[0]
    c0, c1, c2 = np.vstack([coef, np.zeros((3 - len(coef), 3))])
    return c0, c1 + 2.0 * c2 * at, 2.0 * c2, at_end


@dataclass(frozen=True)
class TimedBaselineController:
    """Observation (timed mode) -> CTBR action; no state. Build with :meth:`from_env_config`."""

    mass: float
    gravity: float
    f_max: float
    rate_kp: np.ndarray
    max_body_rate: np.ndarray
    drag_coefficient: float
    layout: ObsLayout
    schedule_dt: float = SCHEDULE_DT
    gains: TimedGains = TimedGains()

    @classmethod
    def from_env_config(cls, config: EnvConfig | None = None, model=None,
                        gains: TimedGains | None = None) -> "TimedBaselineController":
        """The vehicle as ``baseline`` reads it (the MJCF, ``config``'s rate loop and
        observation layout); ``config`` must be in the timed mode."""
        config = config or EnvConfig()
        if config.task.reference_mode != "timed":
            raise ValueError("baseline_timed tracks the timed reference (reference_mode='timed', "
                             f"--reference-mode timed); this config is in the {config.task.reference_mode!r} mode, "
                             "which 'baseline' flies")
        base = BaselineController.from_env_config(config, model)
        return cls(mass=base.mass, gravity=base.gravity, f_max=base.f_max, rate_kp=base.rate_kp,
                   max_body_rate=base.max_body_rate, drag_coefficient=float(config.task.drag_coefficient),
                   layout=base.layout, gains=gains or TimedGains())

    def acceleration(self, targets, vel, quat=None) -> tuple[np.ndarray, np.ndarray | None]:
        """(desired acceleration (m/s^2, world, gravity not included), its rate of change
        (m/s^3) or None) from the observed schedule points (relative to the drone), the drone's
        velocity and unit quaternion (for the rate: the drone's present acceleration is taken as
        its thrust axis times the commanded thrust)."""
        g = self.gains
        vel = np.asarray(vel, dtype=float)
        e_pos, v_ref, a_ref, at_end = schedule_state(targets, self.schedule_dt, g.lead)
        if at_end:  # the episode ends when the schedule gets there: fly on, aim at the next point
            e_pos, v_ref, a_ref = np.asarray(targets[0], dtype=float) - vel * self.schedule_dt, vel, np.zeros(3)
        k_pos = np.array([g.k_pos, g.k_pos, g.k_pos_z])
        k_vel = np.array([g.k_vel, g.k_vel, g.k_vel_z])
        drag = self.drag_coefficient * vel * np.abs(vel) / self.mass
        acc = g.feed_forward * a_ref + k_pos * e_pos + k_vel * (v_ref - vel) + drag
        if not g.rate_feed_forward or quat is None:
            return acc, None
        gravity = np.array([0.0, 0.0, self.gravity])
        z_b = quat_to_rotmat(np.asarray(quat, dtype=float), xp=np)[:, 2]
        a_now = float((acc + gravity) @ z_b) * z_b - gravity
        return acc, g.rate_feed_forward * (k_pos * (v_ref - vel) + k_vel * (a_ref - a_now))

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1)
        if obs.shape != (self.layout.size,):
            raise ValueError(f"baseline_timed expects observations of size {self.layout.size}, got shape {obs.shape}")
        if self.layout.observe_reference_mode and obs[-1] < 0.5:
            raise ValueError("baseline_timed got a waypoint-mode observation (its reference-mode entry is 0); "
                             "'baseline' flies waypoints")
        parts = self.layout.decode(obs)
        quat = parts.quat / max(np.linalg.norm(parts.quat), 1e-9)
        acc, acc_rate = self.acceleration(parts.targets, parts.vel, quat)
        g = self.gains
        return ctbr_action(acc, quat, parts.ang_vel, self, g.max_accel, g.max_tilt, g.max_att_decel, acc_rate,
                           g.k_att, g.k_rate_damp)


def named_policy(env_config: EnvConfig | None = None) -> TimedBaselineController:
    """The ``baseline_timed`` entry of the benchmark's named policies (``quadtrack.policies``)."""
    return TimedBaselineController.from_env_config(env_config)

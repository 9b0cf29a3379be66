"""The classical controller of the timed reference: position tracking with feed-forward.

The named policy ``baseline_timed`` (``quadtrack-bench --policy baseline_timed
--reference-mode timed``) is this controller in the timed mode and ``baseline`` in the
waypoint mode (:func:`named_policy` picks by the config's ``reference_mode``). ``baseline``
reads the targets as waypoints to reach; in the timed mode they are the schedule's next
points, ``SCHEDULE_DT`` (0.1 s) apart (:mod:`quad_envs.task.timed`), and the task is to be at
the scheduled point now. This controller tracks that point with feed-forward, as the geometric
/ differential-flatness tracking controllers do (Lee, Leok and McClamroch 2010; Mellinger and
Kumar 2011):

1. **Reference.** A quadratic in time through the observed points (:func:`schedule_state`)
   gives the scheduled point now relative to the drone (the position error ``e_p``), the
   reference velocity ``v_r`` and acceleration ``a_r``. When the last points repeat (the
   schedule holds the path's end, where the episode ends) the drone flies on at its velocity.
2. **Desired acceleration** ``a = a_r + K_POS e_p + K_VEL (v_r - v) + drag / m`` (vertical:
   ``K_POS_Z``, ``K_VEL_Z``; drag: the env's ``TaskConfig.drag_coefficient`` at the drone's
   velocity).
3. **Attitude and thrust** by ``baseline``'s
   :func:`quad_envs.agents.baseline.ctbr_action`: body z along ``a + g``, yaw held at 0,
   attitude error on SO(3) to a body-rate command. Two of its options are on: the desired
   rate is capped so the rotation can still be stopped at ``MAX_ATT_DECEL`` (the env's rate
   loop, ``tau = J Kp (w_des - w)`` with Kp = 5 /s and 10 rad/s at action 1, gives about
   50 rad/s^2 from rest: big attitude changes saturate it and overshoot without the cap), and
   the thrust gives the asked-for vertical acceleration however the drone is tilted
   (``hold_height``: while the attitude lags, the drone does not sink). Tilt at most
   ``MAX_TILT``, and below the tilt at which full thrust only just holds the height.

It reads the vehicle as ``baseline`` does (:meth:`BaselineController.from_env_config`) and
keeps no state: an action is a function of the observation alone.
:meth:`TimedBaselineController.from_env_config` refuses a config in the waypoint mode, and the
controller an observation whose reference-mode entry (``observe_reference_mode``) says
waypoints: there the targets are waypoints to reach, not a schedule. The start is what limits
it at 2 m/s: the schedule leaves at 5 m/s^2 from rest while the attitude needs ~0.15 s to tilt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_envs.agents.baseline import BaselineController, ctbr_action
from quad_envs.task.config import EnvConfig
from quad_envs.task.observation import ObsLayout
from quad_envs.task.timed import SCHEDULE_DT

K_POS = 26.0
"""Horizontal position gain (1/s^2)."""
K_VEL = 8.5
"""Horizontal velocity gain (1/s). With K_POS: natural frequency 5.1 rad/s, damping 0.83. The
attitude must turn before the drone accelerates sideways, which bounds these: at 9 /s the
loop rings on sin at 1 m/s, at 7 /s the error on the curves at 2 m/s doubles."""
K_POS_Z = 60.0
"""Vertical position gain (1/s^2): the thrust acts at once, so the vertical loop is stiffer."""
K_VEL_Z = 14.0
"""Vertical velocity gain (1/s)."""
FEED_FORWARD = 1.0
"""Weight of the reference acceleration (0 turns the feed-forward off)."""
MAX_ACCEL = 20.0
"""Largest commanded acceleration before gravity is added (m/s^2)."""
MAX_ATT_DECEL = 30.0
"""Angular deceleration (rad/s^2) the attitude loop plans for (``ctbr_action``), below the
~50 rad/s^2 the env's rate loop gives from rest."""
MAX_TILT = np.radians(60.0)
"""Largest tilt of the commanded thrust from vertical (rad); the controller also keeps below
the tilt at which the rotors at full thrust only just hold the height
(:attr:`TimedBaselineController.height_tilt_limit`, 62.7 deg for the shipped model)."""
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
    max_accel: float = MAX_ACCEL
    max_tilt: float = MAX_TILT
    max_att_decel: float | None = MAX_ATT_DECEL
    hold_height: bool = True


def schedule_state(targets, dt: float = SCHEDULE_DT) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(scheduled point now relative to the drone (m), reference velocity now (m/s), reference
    acceleration (m/s^2), whether the path's end is in view) from the observed schedule points
    ``targets`` (k, 3), relative to the drone, at ``dt, 2 dt, ..., k dt`` from now: the
    least-squares polynomial in time of degree min(k - 1, 2) through them, at time 0 (one
    point: no velocity, two: no acceleration).

    Exact on a line and on the ramp from rest. On a curve the acceleration is the mean over
    the points' span (0.1-0.3 s ahead: a lead that covers the attitude's lag) and smooths the
    polyline's corners. The fit also reads a turn partly as braking; a circle through the
    points, exact on a circle, flew worse (it follows every corner of the polyline).

    At the path's end the schedule holds its last point, which the fit would read as braking:
    when the last observed points repeat, ``at_end`` is True and the caller should not trust
    the fit (:meth:`TimedBaselineController.acceleration` keeps the drone's velocity)."""
    p = np.asarray(targets, dtype=float).reshape(-1, 3)
    k = len(p)
    at_end = k > 1 and bool(np.linalg.norm(p[-1] - p[-2]) < END_TOL)
    times = dt * np.arange(1, k + 1)
    degree = min(k - 1, 2)
    basis = np.vander(times, degree + 1, increasing=True)  # 1, t, t^2
    coef = np.linalg.lstsq(basis, p, rcond=None)[0]
    c0, c1, c2 = np.vstack([coef, np.zeros((3 - len(coef), 3))])
    return c0, c1, 2.0 * c2, at_end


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

    @property
    def height_tilt_limit(self) -> float:
        """The tilt (rad) at which all four rotors at their limit just carry the weight."""
        return float(np.arccos(min(self.mass * self.gravity / (4.0 * self.f_max), 1.0)))

    def acceleration(self, targets, vel) -> np.ndarray:
        """Desired acceleration (m/s^2, world, gravity not included) from the observed schedule
        points (relative to the drone) and the drone's velocity."""
        g = self.gains
        vel = np.asarray(vel, dtype=float)
        e_pos, v_ref, a_ref, at_end = schedule_state(targets, self.schedule_dt)
        if at_end:  # the episode ends when the schedule gets there: fly on, aim at the next point
            e_pos, v_ref, a_ref = np.asarray(targets[0], dtype=float) - vel * self.schedule_dt, vel, np.zeros(3)
        k_pos = np.array([g.k_pos, g.k_pos, g.k_pos_z])
        k_vel = np.array([g.k_vel, g.k_vel, g.k_vel_z])
        drag = self.drag_coefficient * vel * np.abs(vel) / self.mass
        return g.feed_forward * a_ref + k_pos * e_pos + k_vel * (v_ref - vel) + drag

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1)
        if obs.shape != (self.layout.size,):
            raise ValueError(f"baseline_timed expects observations of size {self.layout.size}, got shape {obs.shape}")
        if self.layout.observe_reference_mode and obs[-1] < 0.5:
            raise ValueError("baseline_timed got a waypoint-mode observation (its reference-mode entry is 0); "
                             "'baseline' flies waypoints")
        parts = self.layout.decode(obs)
        quat = parts.quat / max(np.linalg.norm(parts.quat), 1e-9)
        acc = self.acceleration(parts.targets, parts.vel)
        g = self.gains
        return ctbr_action(acc, quat, parts.ang_vel, self, g.max_accel, min(g.max_tilt, self.height_tilt_limit),
                           g.max_att_decel, g.hold_height)


def named_policy(env_config: EnvConfig | None = None):
    """The ``baseline_timed`` entry of the benchmark's named policies (``quadtrack.policies``):
    this controller for a config in the timed mode, ``baseline`` (:class:`BaselineController`,
    the same results) for one in the waypoint mode."""
    config = env_config or EnvConfig()
    if config.task.reference_mode == "timed":
        return TimedBaselineController.from_env_config(config)
    return BaselineController.from_env_config(config)

"""The one observation layout: builds the observation (for the envs) and decodes it (for the
baseline, export and any policy), so no caller slices it by hand.

Layout (``n_targets`` = k = 3 gives 19 numbers)::

    targets        [0 : 3k]        target_i - position for the k future targets, times pos_scale (1/3)
    quat           [3k : 3k+4]     orientation quaternion w, x, y, z
    vel            [3k+4 : 3k+7]   world linear velocity times vel_scale (1/2)
    ang_vel        [3k+7 : 3k+10]  body angular velocity times ang_vel_scale (1/pi)
    previous       [3k+10 : 3k+13] previous target - position, times pos_scale (only with
                                   observe_previous_target; the reference observes it not)
    error_integral [next 3]        low-pass of the error vector x ERROR_INTEGRAL_SCALE (only with
                                   observe_error_integral)
    previous_action [next 4]       the policy's last action as the env applied it (clipped to
                                   [-1, 1], NaN -> 0), zeros at reset (only with
                                   observe_previous_action)
    feed_forward   [next 6]        the timed reference's velocity x vel_scale and acceleration x
                                   FEED_FORWARD_ACCEL_SCALE now, world frame; zeros on waypoints
                                   (only with observe_feed_forward)
    reference_mode [last]          1.0 for the timed reference, 0.0 for waypoints (only with
                                   observe_reference_mode)

each entry clipped to [-OBS_BOUND, OBS_BOUND]; non-finite entries become 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quad_envs.task.control import ACTION_SIZE
from quad_envs.task.xp import clip_each, known_true, namespace, parts

OBS_BOUND = 10.0
"""Every observation entry is clipped to [-OBS_BOUND, OBS_BOUND]; non-finite entries become 0."""


class ObsParts(NamedTuple):
    """An observation decoded into physical units."""

    targets: object  # (..., k, 3) target - position, m
    quat: object  # (..., 4) w x y z, as observed (not renormalised)
    vel: object  # (..., 3) world velocity, m/s
    ang_vel: object  # (..., 3) body rates, rad/s
    previous: object  # (..., 3) previous target - position, m; None when not observed


ERROR_INTEGRAL_SCALE = 10.0
"""Observed units per metre of the error integral (``TaskConfig.observe_error_integral``)."""
FEED_FORWARD_ACCEL_SCALE = 0.1
"""Observed units per m/s^2 of the reference's acceleration (``TaskConfig.observe_feed_forward``)."""
FEED_FORWARD_SIZE = 6


@dataclass(frozen=True)
class ObsLayout:
    """Where each part of the observation lives, and its scale."""

    n_targets: int = 3
    observe_previous_target: bool = False
    pos_scale: float = 1.0 / 3.0
    vel_scale: float = 0.5
    ang_vel_scale: float = 1.0 / math.pi
    observe_reference_mode: bool = False
    timed: bool = False
    """The reference mode the observation's mode entry shows (with ``observe_reference_mode``)."""
    observe_error_integral: bool = False
    observe_previous_action: bool = False
    observe_feed_forward: bool = False

    def __post_init__(self):
        if int(self.n_targets) < 1:
            raise ValueError(f"n_targets must be >= 1, got {self.n_targets}")

    @classmethod
    def from_task(cls, task) -> "ObsLayout":
        """The layout of a :class:`quad_envs.task.config.TaskConfig`."""
        return cls(task.n_targets, task.observe_previous_target, task.obs_pos_scale, task.obs_vel_scale,
                   task.obs_ang_vel_scale, task.observe_reference_mode, task.reference_mode == "timed",
                   task.observe_error_integral, task.observe_previous_action, task.observe_feed_forward)

    # -------------------------------------------------------------- slices
    @property
    def targets(self) -> slice:
        return slice(0, 3 * self.n_targets)

    @property
    def quat(self) -> slice:
        k = 3 * self.n_targets
        return slice(k, k + 4)

    @property
    def vel(self) -> slice:
        k = 3 * self.n_targets
        return slice(k + 4, k + 7)

    @property
    def ang_vel(self) -> slice:
        k = 3 * self.n_targets
        return slice(k + 7, k + 10)

    @property
    def previous(self) -> slice | None:
        k = 3 * self.n_targets
        return slice(k + 10, k + 13) if self.observe_previous_target else None

    @property
    def _integral_start(self) -> int:
        return 3 * self.n_targets + 10 + (3 if self.observe_previous_target else 0)

    @property
    def _action_start(self) -> int:
        return self._integral_start + (3 if self.observe_error_integral else 0)

    @property
    def error_integral(self) -> slice | None:
        k = self._integral_start
        return slice(k, k + 3) if self.observe_error_integral else None

    @property
    def previous_action(self) -> slice | None:
        k = self._action_start
        return slice(k, k + ACTION_SIZE) if self.observe_previous_action else None

    @property
    def _feed_forward_start(self) -> int:
        return self._action_start + (ACTION_SIZE if self.observe_previous_action else 0)

    @property
    def feed_forward(self) -> slice | None:
        k = self._feed_forward_start
        return slice(k, k + FEED_FORWARD_SIZE) if self.observe_feed_forward else None

    @property
    def size(self) -> int:
        return (self._feed_forward_start + (FEED_FORWARD_SIZE if self.observe_feed_forward else 0)
                + int(self.observe_reference_mode))

    # -------------------------------------------------------------- build / decode
    def build(self, targets_rel, quat, vel, ang_vel, previous_rel=None, *, xp, finite=None, mode_value=None,
              error_integral=None, previous_action=None, feed_forward=None) -> list:
        """The clipped observation as a list of entries, from physical parts as components
        (:mod:`quad_envs.task.xp`): ``targets_rel`` is k triples (or a (k, 3) array). Non-finite
        entries become 0, a check skipped when ``finite`` is the Python bool True (the inputs
        are known finite).
        ``mode_value`` overrides the reference-mode entry (observation noise passes 0);
        ``error_integral`` (m, with ``observe_error_integral``) is observed x ERROR_INTEGRAL_SCALE;
        ``previous_action`` (4 components or a (..., 4) array, with ``observe_previous_action``;
        None reads as zeros, the value at reset) as given; ``feed_forward`` (6 components:
        velocity in m/s, acceleration in m/s^2, with ``observe_feed_forward``; None reads as zeros,
        the waypoint mode's) scaled."""
        ps, vs, ws = self.pos_scale, self.vel_scale, self.ang_vel_scale
        entries = []
        for r in targets_rel:
            entries += (r[0] * ps, r[1] * ps, r[2] * ps)
        entries.extend(quat)  # (+= would add a numpy array elementwise)
        entries += (vel[0] * vs, vel[1] * vs, vel[2] * vs, ang_vel[0] * ws, ang_vel[1] * ws, ang_vel[2] * ws)
        if self.observe_previous_target:
            entries += (previous_rel[0] * ps, previous_rel[1] * ps, previous_rel[2] * ps)
        if self.observe_error_integral:
            entries += tuple(e * ERROR_INTEGRAL_SCALE for e in error_integral)
        if self.observe_previous_action:
            zero = entries[0] * 0.0  # same type and batch shape as the others
            entries += tuple(zero + a for a in parts(previous_action)) if previous_action is not None else (zero,) * ACTION_SIZE
        if self.observe_feed_forward:
            zero = entries[0] * 0.0
            if feed_forward is None:
                entries += (zero,) * FEED_FORWARD_SIZE
            else:
                entries += tuple(zero + f * vs for f in feed_forward[:3])
                entries += tuple(zero + f * FEED_FORWARD_ACCEL_SCALE for f in feed_forward[3:])
        if not known_true(finite):
            where, isfinite = xp.where, xp.isfinite
            entries = [where(isfinite(o), o, 0.0) for o in entries]
        if self.observe_reference_mode:
            flag = (1.0 if self.timed else 0.0) if mode_value is None else mode_value
            entries.append(entries[0] * 0.0 + flag)  # same type and batch shape as the others
        return clip_each(entries, -OBS_BOUND, OBS_BOUND, xp=xp)

    def decode(self, obs) -> ObsParts:
        """Named parts in physical units from an observation of shape (..., size)."""
        xp = namespace(obs)
        obs = xp.asarray(obs)
        if obs.shape[-1:] != (self.size,):
            raise ValueError(f"expected observations of size {self.size} ({self}), got shape {obs.shape}")
        lead = obs.shape[:-1]
        prev = None if self.previous is None else obs[..., self.previous] / self.pos_scale
        return ObsParts(
            targets=obs[..., self.targets].reshape(lead + (self.n_targets, 3)) / self.pos_scale,
            quat=obs[..., self.quat],
            vel=obs[..., self.vel] / self.vel_scale,
            ang_vel=obs[..., self.ang_vel] / self.ang_vel_scale,
            previous=prev,
        )


__all__ = ["ERROR_INTEGRAL_SCALE", "FEED_FORWARD_ACCEL_SCALE", "FEED_FORWARD_SIZE", "OBS_BOUND", "ObsLayout", "ObsParts"]

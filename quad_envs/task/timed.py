"""The time-parametrised reference (``TaskConfig.reference_mode = "timed"``).

The target is the point that moves along the waypoint path (straight segments between
waypoints) at the episode's ``reference_speed`` (m/s; a (lo, hi) range is drawn per episode),
starting at point 0 at t = 0. The observation holds the next ``n_targets`` points of that
schedule, ``SCHEDULE_DT`` (0.1 s) apart, as OmniDrones' Track task does: same size and layout
as the waypoint mode. The tracking error is the distance to the current scheduled point; the
episode ends, completed, when the schedule reaches the last waypoint (or terminates when the
drone is farther than ``corridor_radius`` from the scheduled point or below the floor).

The report's reward has no timed form; the timed mode uses its own terms (``TIMED_SCALES``):
``proximity`` = sum_i 1 / (1 + d_i^2) over the observed schedule points, ``on_schedule`` =
1 / (1 + (e / capture_radius)^2) with e the tracking error, and ``crash`` = 1 on failure,
weighted 1, 1 and -10.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from quad_envs.task.model import QuadState

SCHEDULE_DT = 0.1
"""Time between consecutive observed schedule points (s)."""

TIMED_SCALES = {"proximity": 1.0, "on_schedule": 1.0, "crash": -10.0}


def speed_range(reference_speed) -> tuple[float, float]:
    """(lo, hi) of a speed or a range; clear errors for bad values."""
    lo, hi = (reference_speed, reference_speed) if np.isscalar(reference_speed) else tuple(reference_speed)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= 0 or hi <= 0:
        raise ValueError(f"reference_speed must be positive m/s, got {reference_speed!r}")
    if lo > hi:
        raise ValueError(f"reference_speed range is inverted: ({lo}, {hi})")
    return float(lo), float(hi)


def draw_speed(u, reference_speed):
    lo, hi = speed_range(reference_speed)
    return lo + (hi - lo) * u


def point_at(points, n_points, arc, *, xp):
    """Points at arc lengths ``arc`` (any shape) along the path; clamps at the last waypoint.

    Returns (points (..., 3), index of the segment's end waypoint)."""
    seg = xp.sqrt(((points[1:] - points[:-1]) ** 2).sum(-1))
    cum = xp.concatenate([xp.zeros(1, dtype=seg.dtype), xp.cumsum(seg)])
    arc = xp.minimum(arc, cum[n_points - 1])
    i = xp.clip(xp.searchsorted(cum, arc, side="right") - 1, 0, n_points - 2)
    frac = (arc - cum[i]) / xp.maximum(seg[i], 1e-12)
    return points[i] + frac[..., None] * (points[i + 1] - points[i]), i + 1, cum[n_points - 1]


def make_timed_task_step(config, ctrl_dt: float, observation: Callable) -> Callable:
    """``task_step`` of the timed mode, same signature as the waypoint mode's."""
    from quad_envs.task.tracking import StepResult, TaskState

    t = config.task
    n_targets = t.n_targets
    max_steps = config.timing.max_steps
    offsets_s = SCHEDULE_DT * np.arange(1, n_targets + 1)

    def task_step(points, n_points, task: TaskState, state: QuadState, finite, *, xp) -> StepResult:
        step = task.step + 1
        arc_now = task.speed * (step * ctrl_dt)
        now, idx, total = point_at(points, n_points, arc_now, xp=xp)
        ahead, _, _ = point_at(points, n_points, arc_now + task.speed * offsets_s, xp=xp)
        offset = now - state.pos
        err = xp.sqrt(offset @ offset)
        d = xp.sqrt(((ahead - state.pos) ** 2).sum(-1))
        below_floor = state.pos[2] < t.floor_height
        out = err > t.corridor_radius
        failed = out | below_floor | xp.logical_not(finite)
        terms = {
            "proximity": TIMED_SCALES["proximity"] * (1.0 / (1.0 + d * d)).sum(),
            "on_schedule": TIMED_SCALES["on_schedule"] / (1.0 + (err / t.capture_radius) ** 2),
            "crash": TIMED_SCALES["crash"] * xp.where(failed, 1.0, 0.0),
        }
        speed = xp.sqrt(state.vel @ state.vel)
        if finite is not True:
            terms = {k: xp.where(finite, v, 0.0) for k, v in terms.items()}
            err, speed = xp.where(finite, err, 0.0), xp.where(finite, speed, 0.0)
        reward = sum(terms.values())
        completed = task.completed | (arc_now >= total)
        terminated = failed | completed
        truncated = (step >= max_steps) & ~terminated
        new_task = TaskState(xp.asarray(idx).astype(xp.int32), state.pos, step, completed, task.speed, task.last_advance)
        obs = observation(ahead, now, state, config, xp=xp)
        metrics = {
            "tracking_error": err,
            "distance_to_target": err,
            "speed": speed,
            "captured": (err < t.capture_radius) & finite,
            "below_floor": below_floor,
            "out_of_corridor": out,
            "completed": completed,
        }
        return StepResult(new_task, obs, reward, terms, terminated, truncated, metrics)

    return task_step


def timed_reset_targets(points, n_points, speed, n_targets, *, xp):
    """The observed schedule points at t = 0, and the current one (point 0)."""
    ahead, _, _ = point_at(points, n_points, speed * SCHEDULE_DT * np.arange(1, n_targets + 1), xp=xp)
    return ahead, points[0]

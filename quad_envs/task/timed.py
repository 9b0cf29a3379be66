"""The time-parametrised reference (``TaskConfig.reference_mode = "timed"``).

The target is the point that moves along the waypoint path (straight segments between
waypoints) at the episode's ``reference_speed`` (m/s; a (lo, hi) range is drawn per episode),
starting at rest at point 0 at t = 0 and speeding up at ``reference_accel`` (m/s^2) until it
flies at that speed (:func:`schedule_arc`). The observation holds the next ``n_targets`` points of that
schedule, ``SCHEDULE_DT`` (0.1 s) apart, as OmniDrones' Track task does: same size and layout
as the waypoint mode. They stop at the last waypoint, or with ``observe_schedule_past_end`` go
on along the last segment at the schedule's speed (:func:`observed_schedule_point`). The tracking error is the distance to the current scheduled point; the
episode ends, completed, when the schedule reaches the last waypoint (or terminates when the
drone is farther than ``corridor_radius`` from the scheduled point or below the floor).

The report's reward has no timed form; the timed mode uses its own terms (``TIMED_SCALES``):
``proximity`` = sum_i 1 / (1 + d_i^2) over the observed schedule points, ``on_schedule`` =
1 / (1 + (e / capture_radius)^2) and ``schedule_error`` = e (m), with e the tracking error,
``yaw`` = 4 q_z^2 (about the yaw angle^2 near level, as the waypoint mode's), ``across_track`` = the
error's component across the current segment (m, :func:`across_track_error`), ``body_rate`` =
|angular velocity|^2 (rad^2/s^2) and ``crash`` = 1 on failure, weighted 1, 1, 0, 0, 0, 0 and -10.
Weights given in ``RewardConfig.scales`` for terms of the same name (``proximity``, ``yaw``,
``crash``) replace these, and ``timed.TERM`` keys weight any of them in the timed mode alone
(:func:`timed_scales`).

Written on components as the waypoint mode (:mod:`quad_envs.task.xp`): the CPU env runs it on
Python floats, the MJX env on JAX arrays.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from quad_envs.task.config import TIMED_PREFIX, TIMED_SCALES, speed_range
from quad_envs.task.control import yaw_squared
from quad_envs.task.model import QuadState
from quad_envs.task.observation import ObsLayout
from quad_envs.task.step_records import StepResult, TaskState, error_integral_step, finish_step, state_components
from quad_envs.task.xp import parts, scalar

SCHEDULE_DT = 0.1
"""Time between consecutive observed schedule points (s)."""

def timed_scales(config) -> dict[str, float]:
    """The timed mode's weights: ``TIMED_SCALES``, then the shared names ``config.reward.scales``
    gives (``proximity``, ``yaw``, ``crash``), then its ``timed.TERM`` keys."""
    given = config.reward.scales or {}
    return {k: float(given.get(TIMED_PREFIX + k, given.get(k, v))) for k, v in TIMED_SCALES.items()}


def schedule_arc(t, speed, accel, *, xp):
    """Arc length of the reference at time ``t`` (s): ``accel * t^2 / 2`` while it speeds up to
    ``speed`` (for ``speed / accel`` s), then ``speed`` m/s; ``accel = inf`` gives ``speed * t``."""
    ramp = xp.maximum(speed / accel, 1e-9)
    tr = xp.minimum(t, ramp)
    return speed * (tr * tr / (2.0 * ramp) + t - tr)


def draw_speed(u, reference_speed):
    lo, hi = speed_range(reference_speed)
    return lo + (hi - lo) * u


_table_cache: list = [None, None]  # [points list, (seg, cum)]: one CPU env's current path


def path_table(points, *, xp):
    """(segment lengths (P-1,), cumulative arc length at each point (P,)) of the path.

    On Python floats (a list of [x, y, z]) the numpy form, once per path: the last path's
    table is kept."""
    if xp is scalar:
        if _table_cache[0] is not points:
            seg, cum = path_table(np.asarray(points, dtype=float), xp=np)
            _table_cache[:] = [points, (seg.tolist(), cum.tolist())]
        return _table_cache[1]
    seg = xp.sqrt(((points[1:] - points[:-1]) ** 2).sum(-1))
    return seg, xp.concatenate([xp.zeros(1, dtype=seg.dtype), xp.cumsum(seg)])


def table_from_arc(arc, *, xp):
    """:func:`path_table` from the cumulative arc lengths alone (precomputed once per path: on
    JAX arrays the cumulative sum costs more than the rest of the step)."""
    return arc[1:] - arc[:-1], arc


def point_at(points, table, n_points, arc, *, xp):
    """The point at arc length ``arc`` along the path (components), clamped at the last
    waypoint, and the index of its segment's end waypoint; ``table`` from :func:`path_table`."""
    seg, cum = table
    arc = xp.minimum(arc, cum[n_points - 1])
    i = xp.clip(xp.searchsorted(cum, arc, side="right") - 1, 0, n_points - 2)
    frac = (arc - cum[i]) / xp.maximum(seg[i], 1e-12)
    a, b = parts(points[i]), parts(points[i + 1])
    return [ak + frac * (bk - ak) for ak, bk in zip(a, b)], i + 1  # a + frac (b - a)


def vertex_curvature(points, seg, n_points, j, *, xp):
    """The path's curvature vector at waypoint ``j`` (1/m, towards the inside of the turn): the
    turn of the unit direction there over the mean length of its two segments (1/R at every
    waypoint of a polyline circle); 0 at the first and last waypoints."""
    last = n_points - 1
    jm, jp = xp.clip(j - 1, 0, last), xp.clip(j + 1, 0, last)
    a, b, c = parts(points[jm]), parts(points[j]), parts(points[jp])
    l1, l2 = xp.maximum(seg[jm], 1e-12), xp.maximum(seg[xp.minimum(j, last - 1)], 1e-12)
    k = xp.where((j >= 1) & (j < last), 2.0 / (l1 + l2), 0.0)
    return [((ck - bk) / l2 - (bk - ak) / l1) * k for ak, bk, ck in zip(a, b, c)]


def segment_tangent(points, seg, end, *, xp):
    """Unit direction (components) of the path segment that ends at waypoint ``end``."""
    length = xp.maximum(seg[end - 1], 1e-12)
    a, b = parts(points[end - 1]), parts(points[end])
    return [(bk - ak) / length for ak, bk in zip(a, b)]


def observed_schedule_point(points, table, n_points, arc, end_tangent, *, xp):
    """The schedule point at arc length ``arc`` (components): :func:`point_at`, or with
    ``end_tangent`` (the last segment's direction, ``TaskConfig.observe_schedule_past_end``) the
    point that goes on along it, ``arc`` - the path's length past the last waypoint."""
    q, _ = point_at(points, table, n_points, arc, xp=xp)
    if end_tangent is None:
        return q
    over = xp.maximum(arc - table[1][n_points - 1], 0.0)
    return [qk + over * uk for qk, uk in zip(q, end_tangent)]


def end_tangent_of(points, table, n_points, past_end, *, xp):
    """The last segment's direction if ``past_end``, else None (:func:`observed_schedule_point`)."""
    return segment_tangent(points, table[0], n_points - 1, xp=xp) if past_end else None


def schedule_feed_forward(points, table, n_points, t, speed, accel, *, xp):
    """The feed-forward entries (``TaskConfig.observe_feed_forward``) at time ``t`` (s), 6
    components: the reference's velocity (its rate d arc / dt along the current segment), then
    its acceleration, the rate's change along the segment plus rate^2 x the path's curvature
    (:func:`vertex_curvature`, blended between the segment's two waypoints); zeros once the
    schedule holds the last waypoint."""
    seg, cum = table
    ramp = xp.maximum(speed / accel, 1e-9)
    arc = schedule_arc(t, speed, accel, xp=xp)
    end = point_at(points, table, n_points, arc, xp=xp)[1]
    i = end - 1
    length = xp.maximum(seg[i], 1e-12)
    frac = xp.clip((arc - cum[i]) / length, 0.0, 1.0)
    moving = xp.where(arc < cum[n_points - 1], 1.0, 0.0)
    rate = speed * xp.minimum(t / ramp, 1.0) * moving
    along = xp.where(t < ramp, accel, 0.0) * moving
    tangent = segment_tangent(points, seg, end, xp=xp)
    k0, k1 = vertex_curvature(points, seg, n_points, i, xp=xp), vertex_curvature(points, seg, n_points, end, xp=xp)
    return ([rate * u for u in tangent]
            + [along * u + rate * rate * ((1.0 - frac) * c0 + frac * c1) for u, c0, c1 in zip(tangent, k0, k1)])


def across_track_error(points, seg, end, e, err, *, xp):
    """The part of the error vector ``e`` (components, norm ``err``) across the path segment that
    ends at waypoint ``end``: sqrt(err^2 - (e . tangent)^2) (m)."""
    along = sum(ek * uk for ek, uk in zip(e, segment_tangent(points, seg, end, xp=xp)))
    return xp.sqrt(xp.maximum(err * err - along * along, 0.0))


def make_timed_task_step(config, ctrl_dt: float) -> Callable:
    """``task_step`` of the timed mode, same signature as the waypoint mode's."""
    t = config.task
    max_steps = config.timing.max_steps
    offsets_s = [SCHEDULE_DT * k for k in range(1, t.n_targets + 1)]
    build = ObsLayout.from_task(t).build
    observe_ff, past_end = bool(t.observe_feed_forward), bool(t.observe_schedule_past_end)
    floor_height, corridor_radius, capture_radius = t.floor_height, t.corridor_radius, t.capture_radius
    accel = float(t.reference_accel)
    weights = timed_scales(config)
    integrate = error_integral_step(config, ctrl_dt)
    w_prox, w_sched, w_err, w_yaw, w_across, w_rate, w_crash = (
        weights[k] for k in ("proximity", "on_schedule", "schedule_error", "yaw", "across_track", "body_rate", "crash"))

    def task_step(points, n_points, task: TaskState, state: QuadState, finite, *, xp, path_arc=None,
                  action=None) -> StepResult:
        state = state_components(state)
        px, py, pz = state.pos
        table = path_table(points, xp=xp) if path_arc is None else table_from_arc(path_arc, xp=xp)
        step = task.step + 1
        t_now = step * ctrl_dt
        arc_now = schedule_arc(t_now, task.speed, accel, xp=xp)
        now, idx = point_at(points, table, n_points, arc_now, xp=xp)
        sqrt = xp.sqrt
        ex, ey, ez = now[0] - px, now[1] - py, now[2] - pz
        err = sqrt(ex * ex + ey * ey + ez * ez)
        rel, proximity = [], 0.0
        end_tangent = end_tangent_of(points, table, n_points, past_end, xp=xp)
        for o in offsets_s:
            q = observed_schedule_point(points, table, n_points, schedule_arc(t_now + o, task.speed, accel, xp=xp),
                                        end_tangent, xp=xp)
            ox, oy, oz = q[0] - px, q[1] - py, q[2] - pz
            rel.append((ox, oy, oz))
            proximity = proximity + 1.0 / (1.0 + (ox * ox + oy * oy + oz * oz))
        below_floor = pz < floor_height
        out = err > corridor_radius
        failed = out | below_floor | xp.logical_not(finite)
        ff = schedule_feed_forward(points, table, n_points, t_now, task.speed, accel, xp=xp) if observe_ff else None
        e = err / capture_radius
        zero = 0.0 * err
        wx, wy, wz = state.ang_vel
        terms = {
            "proximity": w_prox * proximity,
            "on_schedule": w_sched / (1.0 + e * e),
            "schedule_error": w_err * err,
            "yaw": w_yaw * yaw_squared(state.quat),
            # the two terms most runs leave at weight 0 cost nothing then
            "across_track": w_across * across_track_error(points, table[0], idx, (ex, ey, ez), err, xp=xp)
            if w_across else zero,
            "body_rate": w_rate * (wx * wx + wy * wy + wz * wz) if w_rate else zero,
            "crash": w_crash * xp.where(failed, 1.0, 0.0),
        }
        vx, vy, vz = state.vel
        speed = sqrt(vx * vx + vy * vy + vz * vz)
        completed = task.completed | (arc_now >= table[1][n_points - 1])
        terminated = failed | completed
        integral = integrate(task.err_integral, (ex, ey, ez), xp=xp)
        new_task = TaskState(xp.int32(idx), xp.stack(state.pos, axis=-1), step, completed, task.speed, task.last_advance,
                             integral)
        obs = xp.stack(build(rel, state.quat, state.vel, state.ang_vel, (ex, ey, ez), xp=xp, finite=finite,
                             error_integral=None if integral is None else parts(integral),
                             previous_action=action, feed_forward=ff), axis=-1)
        return finish_step(new_task, obs, terms, terminated, finite, err=err, distance=err, speed=speed,
                           captured=err < capture_radius, below_floor=below_floor, out_of_corridor=out,
                           max_steps=max_steps, xp=xp)

    return task_step


def timed_reset_targets(points, n_points, speed, n_targets, accel, *, xp, path_arc=None, feed_forward=False,
                        past_end=False):
    """The observed schedule points at t = 0 (components; ``past_end``: they go on past the last
    waypoint), the current one (point 0) and, with ``feed_forward``, the feed-forward entries
    (:func:`schedule_feed_forward`; else None); ``path_arc``: the path's cumulative arc lengths,
    if known."""
    table = path_table(points, xp=xp) if path_arc is None else table_from_arc(path_arc, xp=xp)
    end_tangent = end_tangent_of(points, table, n_points, past_end, xp=xp)
    ahead = [observed_schedule_point(points, table, n_points, schedule_arc(SCHEDULE_DT * k, speed, accel, xp=xp),
                                     end_tangent, xp=xp) for k in range(1, n_targets + 1)]
    ff = schedule_feed_forward(points, table, n_points, 0.0 * speed, speed, accel, xp=xp) if feed_forward else None
    return ahead, points[0], ff

"""The tracking task as pure functions: targets, observation, reward terms, termination,
tracking error. Written once; the CPU env calls them with numpy, the MJX env with JAX
(per env, under ``vmap``). Choices (reward variant, corridor rule) are made when
:func:`make_task_step` builds the step, not at every step.

The observation layout lives in :mod:`quad_envs.task.observation` (:class:`ObsLayout`).
Array namespace: as in :mod:`quad_envs.task.control`, ``xp`` is a required keyword argument
of every function that calls into it.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from quad_envs.task.config import REWARD_SCALES, EnvConfig
from quad_envs.task.control import body_z_up, yaw_squared
from quad_envs.task.model import QuadState
from quad_envs.task.observation import OBS_BOUND, ObsLayout  # noqa: F401 (OBS_BOUND re-exported)
from quad_envs.task.step_records import StepResult, TaskState, error_integral_step, finish_step, state_components
from quad_envs.task.timed import TIMED_SCALES, draw_speed, make_timed_task_step, timed_reset_targets
from quad_envs.task.xp import clamped_rows, known_false, parts


STEP_METRICS = ("tracking_error", "distance_to_target", "speed", "captured", "below_floor", "out_of_corridor",
                "completed")
"""Keys of :attr:`StepResult.metrics`."""
METRIC_KEYS = STEP_METRICS + ("nonfinite_action", "nonfinite_state")
"""Every per-step metric the runtimes report: the task's, and the two flags the runtime adds."""
BOOL_METRICS = frozenset({"captured", "below_floor", "out_of_corridor", "completed", "nonfinite_action",
                          "nonfinite_state"})

START_NOISE_DRAWS = 11
"""Uniform draws in [-1, 1] that :func:`start_state` turns into a perturbed start."""

APPROACH_EPS = 1e-4
"""A distance "decreased" when it fell by more than this in one step (m): 1 cm/s at 100 Hz."""
PATH_WIDTH = 0.02
"""Tracking error (m) at which ``path_progress`` pays half of ``progress``."""


def start_state(start_pos, noise: float, draws, *, xp) -> QuadState:
    """At the first waypoint, level, at rest; with ``noise`` > 0 perturbed by it times
    ``draws`` (START_NOISE_DRAWS uniform numbers in [-1, 1]): position, velocity and body
    rates by up to ``noise``, roll and pitch quaternion components by up to ``noise``."""
    start_pos = xp.asarray(start_pos)
    quat = xp.asarray([1.0, 0.0, 0.0, 0.0], dtype=start_pos.dtype)
    zero = xp.zeros(3, dtype=start_pos.dtype)
    if noise <= 0:
        return QuadState(start_pos, quat, zero, zero)
    u = xp.asarray(draws, dtype=start_pos.dtype) * noise
    quat = xp.concatenate([quat[:1], u[9:11], quat[3:]])
    return QuadState(start_pos + u[0:3], quat / xp.sqrt(quat @ quat), u[3:6], u[6:9])


RANDOM_START_DRAWS = 3
"""Uniform draws in [0, 1) that :func:`random_start` turns into a start waypoint and speed."""


def random_start_used(draws, task):
    """Whether the draws of :func:`random_start` start the episode at a random point (with
    probability ``task.random_start``) rather than at point 0 at rest."""
    return draws[0] < task.random_start


def random_start(points, n_points, draws, task, *, xp):
    """(index of the start waypoint k, its position, start velocity) of a random start (see
    ``TaskConfig.random_start``): waypoint k in 0..n_points-2 with probability
    ``task.random_start``, else point 0 at rest. The first target is then point k + 1."""
    use = random_start_used(draws, task)
    k = xp.where(use, xp.minimum(xp.floor(draws[1] * (n_points - 1)), n_points - 2), 0).astype(xp.int32)
    start, ahead = points[k], points[k + 1]
    direction = (ahead - start) / xp.maximum(xp.sqrt((ahead - start) @ (ahead - start)), 1e-9)
    speed = xp.where(use, draws[2] * task.random_start_speed, 0.0)
    return k, start, speed * direction


class EpisodeStart(NamedTuple):
    """How an episode starts (:func:`episode_start`)."""

    state: QuadState  # arrays
    first_target: object  # index of the first target point
    speed: object  # the timed reference's speed (m/s); 0.0 in the waypoint mode
    random_start: object  # the episode starts at a random point (random_start_used)


def episode_start(points, n_points, task, noise_draws, start_draws, speed_draw, *, xp) -> EpisodeStart:
    """The start-state recipe of both runtimes (``task`` a TaskConfig), from the episode's
    random numbers, which each runtime draws its own way: ``noise_draws`` for
    :func:`start_state` (None when ``task.reset_noise`` is 0), ``start_draws`` for
    :func:`random_start` (None when ``task.random_start`` is 0), ``speed_draw`` a uniform in
    [0, 1) for the timed reference's speed (None in the waypoint mode)."""
    first, start_pos, start_vel, at_random = 1, points[0], None, False
    if start_draws is not None:
        k, start_pos, start_vel = random_start(points, n_points, start_draws, task, xp=xp)
        first, at_random = k + 1, random_start_used(start_draws, task)
    state = start_state(start_pos, task.reset_noise, noise_draws, xp=xp)
    if start_vel is not None:
        state = state._replace(vel=state.vel + start_vel)
    speed = 0.0 if speed_draw is None else draw_speed(speed_draw, task.reference_speed)
    return EpisodeStart(state, first, speed, at_random)


def unflyable_reason(points, task) -> str | None:
    """Why the task's own rules make a trajectory unflyable (``task`` a TaskConfig), or None.

    A waypoint below ``floor_height`` ends every episode in a crash before it is reached; if
    every waypoint lies within ``capture_radius`` of the start, the drone "completes" it
    without flying (fewer than 2 distinct points)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    low = np.flatnonzero(pts[:, 2] < task.floor_height)
    if len(low):
        k = int(low[0])
        return (f"{len(low)} of its {len(pts)} points lie below the {task.floor_height:g} m floor (point {k} at "
                f"z = {pts[k, 2]:g} m), where an episode ends in a crash")
    if np.all(np.linalg.norm(pts - pts[0], axis=1) < task.capture_radius):
        return (f"fewer than 2 distinct points: all {len(pts)} lie within the {task.capture_radius:g} m capture "
                "radius of the first")
    return None


def target_rows(points, n_points, target_idx, n_targets, *, xp) -> list:
    """The ``n_targets`` future target points as components, from ``points`` (an array, or for
    one env on the CPU a list of [x, y, z]); indices clamp at the last point."""
    return clamped_rows(points, target_idx, n_targets, n_points - 1, xp=xp)


def line_and_segment_offsets(pos, a, b, *, xp):
    """``pos`` minus its nearest point on the line through a and b, and on the segment a-b
    (3-vectors as components).

    With ab = b - a, ap = pos - a and t = (ap . ab) / |ab|^2, the line's nearest point is
    a + t ab, the segment's a + clip(t, 0, 1) ab. If a == b both are pos - a.
    """
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    apx, apy, apz = pos[0] - a[0], pos[1] - a[1], pos[2] - a[2]
    t = (apx * abx + apy * aby + apz * abz) / xp.maximum(abx * abx + aby * aby + abz * abz, 1e-12)
    t_seg = xp.clip(t, 0.0, 1.0)
    line = (apx - t * abx, apy - t * aby, apz - t * abz)  # ap - t ab
    return line, (apx - t_seg * abx, apy - t_seg * aby, apz - t_seg * abz)


def _norm(v, *, xp):
    return xp.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def line_and_segment_distance(pos, a, b, *, xp):
    """Distances from ``pos`` to the line through a and b, and to the segment a-b (see
    :func:`line_and_segment_offsets`)."""
    line, seg = line_and_segment_offsets(pos, a, b, xp=xp)
    return _norm(line, xp=xp), _norm(seg, xp=xp)


def tracking_error(pos, previous_target, first_target, *, xp):
    """Table II's metric: perpendicular distance to the line previous -> first target (m).
    The points are 3-vectors: components, or arrays with the vector on the last axis."""
    return line_and_segment_distance(parts(xp.asarray(pos, dtype=float)), parts(xp.asarray(previous_target, dtype=float)),
                                     parts(xp.asarray(first_target, dtype=float)), xp=xp)[0]


def observation(targets, previous, state: QuadState, config: EnvConfig, *, xp, finite=None, feed_forward=None):
    """The observation of ``targets`` (k points: components, or the rows of a (k, 3) array) and
    the ``previous`` target from ``state`` (arrays or lists), with the timed reference's
    ``feed_forward`` entries (None: zeros); see :meth:`ObsLayout.build`."""
    layout = ObsLayout.from_task(config.task)
    state = state_components(state)
    px, py, pz = state.pos
    rel = [(q[0] - px, q[1] - py, q[2] - pz) for q in targets]
    prev_rel = (previous[0] - px, previous[1] - py, previous[2] - pz)
    zero = px * 0.0  # the error integral starts at 0
    return xp.stack(layout.build(rel, state.quat, state.vel, state.ang_vel, prev_rel, xp=xp, finite=finite,
                                 error_integral=(zero, zero, zero),
                                 feed_forward=feed_forward), axis=-1)


def initial_task_state(start_pos, speed=0.0, target_idx=1, *, xp, error_integral: bool = False) -> TaskState:
    """The task state at reset; ``error_integral``: hold the low-pass of
    ``TaskConfig.observe_error_integral``, from 0."""
    dtype = getattr(start_pos, "dtype", float)
    return TaskState(
        target_idx=xp.asarray(target_idx, dtype=xp.int32),
        prev_pos=start_pos,
        step=xp.asarray(0, dtype=xp.int32),
        completed=xp.asarray(False),
        speed=xp.asarray(speed, dtype=dtype),
        last_advance=xp.asarray(0, dtype=xp.int32),
        err_integral=xp.stack([xp.asarray(0.0, dtype=dtype)] * 3, axis=-1) if error_integral else None,
    )


def reset_observation(points, n_points, state: QuadState, config: EnvConfig, speed=None, target_idx=1, *, xp,
                      path_arc=None):
    """The observation at reset; the timed mode needs the episode's reference ``speed`` (and
    takes the path's cumulative arc lengths ``path_arc`` if known), a random start its first
    target's index."""
    if config.task.reference_mode == "timed":
        targets, previous, ff = timed_reset_targets(points, n_points, speed, config.task.n_targets,
                                                    float(config.task.reference_accel), xp=xp, path_arc=path_arc,
                                                    feed_forward=config.task.observe_feed_forward,
                                                    past_end=config.task.observe_schedule_past_end)
        return observation(targets, previous, state, config, xp=xp, feed_forward=ff)
    targets = target_rows(points, n_points, target_idx, config.task.n_targets, xp=xp)
    return observation(targets, points[target_idx - 1], state, config, xp=xp)


class TermInputs(NamedTuple):
    """What a reward variant's terms may read (vectors as components)."""

    d: list  # distances to the n_targets targets
    first: object  # the first target
    state: QuadState
    prev_pos: object  # position at the previous policy step
    err: object  # tracking error (m)
    speed: object  # |velocity| (m/s)
    failed: object  # the episode ends in a crash this step


def term_names(config: EnvConfig) -> tuple[str, ...]:
    """Names of the reward terms the step returns."""
    if config.task.reference_mode == "timed":
        return tuple(TIMED_SCALES)
    return tuple(config.reward.resolved_scales())


def _proximity(d):
    """R1 = sum 1 / (1 + d_i^2) over the targets' distances."""
    total = 1.0 / (1.0 + d[0] * d[0])
    for di in d[1:]:
        total = total + 1.0 / (1.0 + di * di)
    return total


def _make_reward_terms(config: EnvConfig) -> Callable:
    """``terms(inputs, *, xp)``: the unweighted terms of the configured variant, as a dict."""
    variant = config.reward.variant
    radius = config.task.capture_radius

    def report_core(i: TermInputs, xp):
        # "Decreased" means by more than APPROACH_EPS, so float32 noise cannot flip the term.
        d, first, state, prev = i[:4]
        proximity = _proximity(d)
        pos = state.pos
        ox, oy, oz = first[0] - prev[0], first[1] - prev[1], first[2] - prev[2]
        approach = xp.where(d[0] < xp.sqrt(ox * ox + oy * oy + oz * oz) - APPROACH_EPS, proximity, 0.0)
        closer_each_axis = ((abs(first[0] - pos[0]) < abs(ox) - APPROACH_EPS)
                            & (abs(first[1] - pos[1]) < abs(oy) - APPROACH_EPS)
                            & (abs(first[2] - pos[2]) < abs(oz) - APPROACH_EPS))
        return proximity, approach, xp.where(closer_each_axis, proximity, 0.0)

    if variant == "report":

        def terms(i: TermInputs, *, xp):
            proximity, approach, approach_axes = report_core(i, xp)
            return {
                "proximity": proximity,
                "approach": approach,
                "approach_axes": approach_axes,
                "access": xp.where(i.d[0] < radius, 1.0, 0.0),
                "speed": (proximity + approach + approach_axes) * i.speed,
            }

    elif variant == "reference_code":

        def terms(i: TermInputs, *, xp):
            up = body_z_up(i.state.quat)
            linear = 1.0 / (1.0 + 10.0 * i.d[0])
            for di in i.d[1:]:
                linear = linear + 1.0 / (1.0 + 10.0 * di)
            wz = i.state.ang_vel[2]
            return {
                "proximity_linear": linear / 6.0,
                "upright": 1.0 / (1.0 + (1.0 - up) ** 2),
                "spin": 1.0 / (1.0 + wz * wz),
            }

    else:  # shaped

        def terms(i: TermInputs, *, xp):
            first, prev = i.first, i.prev_pos
            ox, oy, oz = first[0] - prev[0], first[1] - prev[1], first[2] - prev[2]
            wx, wy, wz = i.state.ang_vel
            progress = xp.clip(xp.sqrt(ox * ox + oy * oy + oz * oz) - i.d[0], -0.2, 0.2)
            e = i.err / PATH_WIDTH
            on_path = 1.0 / (1.0 + e * e)
            return {
                "proximity": _proximity(i.d),
                "access": xp.where(i.d[0] < radius, 1.0, 0.0),
                "progress": progress,
                "path_progress": xp.where(progress > 0, progress * on_path, progress),
                "cross_track": i.err,
                "rate_penalty": wx * wx + wy * wy + wz * wz,
                "yaw": yaw_squared(i.state.quat),
                "crash": xp.where(i.failed, 1.0, 0.0),
            }

    return terms


def make_task_step(config: EnvConfig, ctrl_dt: float | None = None) -> Callable:
    """Build ``task_step(points, n_points, task, state, finite, *, xp, action=None) -> StepResult``;
    ``action`` is the step's clean action, observed with ``observe_previous_action``.

    The timed reference mode (:mod:`quad_envs.task.timed`) needs the policy step ``ctrl_dt``;
    it runs on arrays (numpy or JAX).

    Called after the physics of one policy step. ``finite`` says whether the physics state
    is finite. Reward, tracking error and termination refer to the targets the step flew
    towards; the targets then advance if the first one was reached, and the observation
    shows the new ones. The waypoint mode is written on components (:mod:`quad_envs.task.xp`):
    on arrays (numpy, JAX) it returns arrays; with the :data:`~quad_envs.task.xp.scalar`
    namespace ``points`` is a list of [x, y, z], the state and ``task.prev_pos`` hold lists,
    and the result holds Python numbers and an observation list.
    """
    if config.task.reference_mode == "timed":
        if ctrl_dt is None:
            raise ValueError("the timed reference mode needs ctrl_dt")
        return make_timed_task_step(config, ctrl_dt)
    t = config.task
    n_targets = t.n_targets
    max_steps = config.timing.max_steps
    scales = config.reward.resolved_scales()
    weights = tuple((k, float(scales[k])) for k in REWARD_SCALES[config.reward.variant])
    reward_terms = _make_reward_terms(config)
    segment_corridor = t.corridor_mode == "segment"
    end_on_completion = t.end_on_completion
    floor_height, corridor_radius, capture_radius = t.floor_height, t.corridor_radius, t.capture_radius
    stall_steps = t.stall_steps
    layout = ObsLayout.from_task(t)
    build = layout.build
    observe_previous = t.observe_previous_target
    integrate = error_integral_step(config, ctrl_dt)

    def task_step(points, n_points, task: TaskState, state: QuadState, finite, *, xp, path_arc=None,
                  action=None) -> StepResult:
        state = state_components(state)  # path_arc: used by the timed mode only
        pos, quat, vel, ang_vel = state
        px, py, pz = pos
        idx, prev_pos, step, was_completed, ref_speed, last_advance, err_integral = task
        sqrt = xp.sqrt
        targets = target_rows(points, n_points, idx, n_targets, xp=xp)
        offsets, d = [], []
        for q in targets:
            ox, oy, oz = q[0] - px, q[1] - py, q[2] - pz
            offsets.append((ox, oy, oz))
            d.append(sqrt(ox * ox + oy * oy + oz * oz))
        first = targets[0]
        previous = parts(points[idx - 1])
        d0 = d[0]
        off_line, off_seg = line_and_segment_offsets(pos, previous, first, xp=xp)
        err, seg = _norm(off_line, xp=xp), _norm(off_seg, xp=xp)
        corridor = seg if segment_corridor else d0
        below_floor = pz < floor_height
        out_of_corridor = corridor > corridor_radius
        failed = out_of_corridor | below_floor | xp.logical_not(finite)
        if stall_steps:  # training option: no target reached for stall_steps steps ends the episode as failed
            failed = failed | ((step + 1 - last_advance > stall_steps) & xp.logical_not(was_completed))
        vx, vy, vz = vel
        speed = sqrt(vx * vx + vy * vy + vz * vz)

        raw = reward_terms(TermInputs(d, first, state, parts(prev_pos), err, speed, failed), xp=xp)
        terms = {}
        for k, w in weights:
            terms[k] = w * raw[k]

        captured = d0 < capture_radius
        last = n_points - 1
        completed = was_completed | (captured & (idx >= last))
        terminated = (failed | completed) if end_on_completion else failed
        new_idx = xp.int32(xp.where(captured, xp.minimum(idx + 1, last), idx))
        step = step + 1
        last_advance = xp.int32(xp.where(captured, step, last_advance))
        err_integral = integrate(err_integral, [-o for o in off_line], xp=xp)  # nearest point - position
        new_task = TaskState(new_idx, xp.stack(pos, axis=-1), step, completed, ref_speed, last_advance, err_integral)
        if not known_false(captured):  # the targets may have advanced: observe the new ones
            offsets = [(q[0] - px, q[1] - py, q[2] - pz) for q in target_rows(points, n_points, new_idx, n_targets, xp=xp)]
            previous = parts(points[new_idx - 1])
        previous_rel = (previous[0] - px, previous[1] - py, previous[2] - pz) if observe_previous else None
        obs = xp.stack(build(offsets, quat, vel, ang_vel, previous_rel, xp=xp, finite=finite,
                             error_integral=None if err_integral is None else parts(err_integral),
                             previous_action=action), axis=-1)
        return finish_step(new_task, obs, terms, terminated, finite, err=err, distance=d0, speed=speed, captured=captured,
                           below_floor=below_floor, out_of_corridor=out_of_corridor, max_steps=max_steps, xp=xp)

    return task_step

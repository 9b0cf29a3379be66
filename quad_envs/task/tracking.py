"""The tracking task as pure functions: targets, observation, reward terms, termination,
tracking error. Written once; the CPU env calls them with numpy, the MJX env with JAX
(per env, under ``vmap``). Choices (reward variant, corridor rule) are made when
:func:`make_task_step` builds the step, not at every step.

Observation layout (``n_targets`` = 3 gives 19 numbers)::

    [0 : 3k]      target_i - position for the k future targets, times obs_pos_scale (1/3)
    [3k : 3k+4]   orientation quaternion w, x, y, z
    [3k+4 : 3k+7] world linear velocity times obs_vel_scale (1/2)
    [3k+7 : 3k+10] body angular velocity times obs_ang_vel_scale (1/pi)
    [3k+10 : 3k+13] previous target - position, times obs_pos_scale (only with
                   TaskConfig.observe_previous_target; the reference observes it not)

each clipped to [-OBS_BOUND, OBS_BOUND] (10).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from quad_envs.task.config import REWARD_SCALES, EnvConfig
from quad_envs.task.control import body_z_up
from quad_envs.task.model import QuadState
from quad_envs.task.timed import TIMED_SCALES, make_timed_task_step, timed_reset_targets
from quad_envs.task.xp import namespace


class TaskState(NamedTuple):
    target_idx: object  # index of the first target point (starts at 1)
    prev_pos: object  # (3,) position at the previous policy step
    step: object  # policy steps taken this episode
    completed: object  # the last waypoint has been reached
    speed: object = 0.0  # timed mode: the reference's speed along the path (m/s)


class StepResult(NamedTuple):
    task: TaskState
    obs: object
    reward: object
    terms: dict  # weighted reward terms, reward == sum(terms.values())
    terminated: object
    truncated: object
    metrics: dict


OBS_BOUND = 10.0
"""Every observation entry is clipped to [-OBS_BOUND, OBS_BOUND]; non-finite entries become 0."""

APPROACH_EPS = 1e-4
"""A distance "decreased" when it fell by more than this in one step (m): 1 cm/s at 100 Hz."""


def obs_size(n_targets: int, observe_previous_target: bool = False) -> int:
    return 3 * n_targets + 10 + (3 if observe_previous_target else 0)


def target_points(points, n_points, target_idx, n_targets, xp):
    """(n_targets, 3) future targets; indices clamp at the last point."""
    return points[xp.minimum(target_idx + np.arange(n_targets), n_points - 1)]


def line_and_segment_distance(pos, a, b, xp):
    """Distances from ``pos`` to the line through a and b, and to the segment a-b.

    If a == b both are the distance to a.
    """
    ab = b - a
    ap = pos - a
    t = (ap @ ab) / xp.maximum(ab @ ab, 1e-12)
    line = ap - t * ab
    seg = ap - xp.minimum(xp.maximum(t, 0.0), 1.0) * ab
    return xp.sqrt(line @ line), xp.sqrt(seg @ seg)


def tracking_error(pos, previous_target, first_target, xp=None):
    """Table II's metric: perpendicular distance to the line previous -> first target (m)."""
    if xp is None:
        xp = namespace(pos, previous_target, first_target)
    pos, a, b = (xp.asarray(v, dtype=float) for v in (pos, previous_target, first_target))
    return line_and_segment_distance(pos, a, b, xp)[0]


def observation(targets, previous, state: QuadState, config: EnvConfig, xp):
    t = config.task
    parts = [(targets - state.pos).reshape(-1) * t.obs_pos_scale, state.quat, state.vel * t.obs_vel_scale,
             state.ang_vel * t.obs_ang_vel_scale]
    if t.observe_previous_target:
        parts.append((previous - state.pos) * t.obs_pos_scale)
    obs = xp.concatenate(parts)
    return xp.minimum(xp.maximum(xp.where(xp.isfinite(obs), obs, 0.0), -OBS_BOUND), OBS_BOUND)


def initial_task_state(start_pos, xp, speed=0.0) -> TaskState:
    return TaskState(
        target_idx=xp.asarray(1, dtype=xp.int32),
        prev_pos=start_pos,
        step=xp.asarray(0, dtype=xp.int32),
        completed=xp.asarray(False),
        speed=xp.asarray(speed, dtype=start_pos.dtype),
    )


def reset_observation(points, n_points, state: QuadState, config: EnvConfig, xp, speed=None):
    if config.task.reference_mode == "timed":
        targets, previous = timed_reset_targets(points, n_points, speed, config.task.n_targets, xp)
        return observation(targets, previous, state, config, xp)
    targets = target_points(points, n_points, 1, config.task.n_targets, xp)
    return observation(targets, points[0], state, config, xp)


def term_names(config: EnvConfig) -> tuple[str, ...]:
    """Names of the reward terms the step returns."""
    if config.task.reference_mode == "timed":
        return tuple(TIMED_SCALES)
    return tuple(config.reward.resolved_scales())


def _make_reward_terms(config: EnvConfig) -> Callable:
    """Unweighted terms of the configured variant, as a dict of scalars."""
    variant = config.reward.variant
    radius = config.task.capture_radius

    def report_core(d, first, pos, prev_pos, xp):
        # "Decreased" means by more than APPROACH_EPS, so float32 noise cannot flip the term.
        proximity = (1.0 / (1.0 + d * d)).sum()
        prev_offset = first - prev_pos
        approach = xp.where(d[0] < xp.sqrt(prev_offset @ prev_offset) - APPROACH_EPS, proximity, 0.0)
        closer_each_axis = (abs(first - pos) < abs(prev_offset) - APPROACH_EPS).all()
        return proximity, approach, xp.where(closer_each_axis, proximity, 0.0)

    if variant == "report":

        def terms(d, first, state, prev_pos, err, terminated, xp):
            proximity, approach, approach_axes = report_core(d, first, state.pos, prev_pos, xp)
            speed = xp.sqrt(state.vel @ state.vel)
            return {
                "proximity": proximity,
                "approach": approach,
                "approach_axes": approach_axes,
                "access": xp.where(d[0] < radius, 1.0, 0.0),
                "speed": (proximity + approach + approach_axes) * speed,
            }

    elif variant == "reference_code":

        def terms(d, first, state, prev_pos, err, terminated, xp):
            up = body_z_up(state.quat)
            return {
                "proximity_linear": (1.0 / (1.0 + 10.0 * d)).sum() / 6.0,
                "upright": 1.0 / (1.0 + (1.0 - up) ** 2),
                "spin": 1.0 / (1.0 + state.ang_vel[2] ** 2),
            }

    else:  # shaped

        def terms(d, first, state, prev_pos, err, terminated, xp):
            prev_offset = first - prev_pos
            d_prev = xp.sqrt(prev_offset @ prev_offset)
            return {
                "proximity": (1.0 / (1.0 + d * d)).sum(),
                "access": xp.where(d[0] < radius, 1.0, 0.0),
                "progress": xp.clip(d_prev - d[0], -0.2, 0.2),
                "cross_track": err,
                "rate_penalty": state.ang_vel @ state.ang_vel,
                "crash": xp.where(terminated, 1.0, 0.0),
            }

    return terms


def make_task_step(config: EnvConfig, ctrl_dt: float | None = None) -> Callable:
    """Build ``task_step(points, n_points, task, state, finite, xp) -> StepResult``.

    The timed reference mode (:mod:`quad_envs.task.timed`) needs the policy step ``ctrl_dt``.

    Called after the physics of one policy step. ``finite`` says whether the physics state
    is finite. Reward, tracking error and termination refer to the targets the step flew
    towards; the targets then advance if the first one was reached, and the observation
    shows the new ones.
    """
    if config.task.reference_mode == "timed":
        if ctrl_dt is None:
            raise ValueError("the timed reference mode needs ctrl_dt")
        return make_timed_task_step(config, ctrl_dt, observation)
    t = config.task
    n_targets = t.n_targets
    max_steps = config.timing.max_steps
    scales = config.reward.resolved_scales()
    term_names = tuple(REWARD_SCALES[config.reward.variant])
    reward_terms = _make_reward_terms(config)
    segment_corridor = t.corridor_mode == "segment"
    end_on_completion = t.end_on_completion

    def task_step(points, n_points, task: TaskState, state: QuadState, finite, xp) -> StepResult:
        idx = task.target_idx
        targets = target_points(points, n_points, idx, n_targets, xp)
        previous = points[idx - 1]
        first = targets[0]
        offsets = targets - state.pos
        d = xp.sqrt((offsets * offsets).sum(-1))
        err, seg = line_and_segment_distance(state.pos, previous, first, xp)
        corridor = seg if segment_corridor else d[0]
        below_floor = state.pos[2] < t.floor_height
        failed = (corridor > t.corridor_radius) | below_floor | xp.logical_not(finite)

        raw = reward_terms(d, first, state, task.prev_pos, err, failed, xp)
        terms = {k: scales[k] * raw[k] for k in term_names}
        if finite is not True:  # zero everything a non-finite state touched (a plain True skips it)
            terms = {k: xp.where(finite, v, 0.0) for k, v in terms.items()}
            err, d0, speed = (xp.where(finite, v, 0.0) for v in (err, d[0], xp.sqrt(state.vel @ state.vel)))
        else:
            d0, speed = d[0], xp.sqrt(state.vel @ state.vel)
        reward = sum(terms.values())

        captured = d[0] < t.capture_radius
        last = n_points - 1
        completed = task.completed | (captured & (idx >= last))
        terminated = (failed | completed) if end_on_completion else failed
        new_idx = xp.where(captured, xp.minimum(idx + 1, last), idx).astype(xp.int32)
        step = task.step + 1
        truncated = (step >= max_steps) & ~terminated

        new_task = TaskState(new_idx, state.pos, step, completed, task.speed)
        obs = observation(target_points(points, n_points, new_idx, n_targets, xp), points[new_idx - 1], state, config, xp)
        metrics = {
            "tracking_error": err,
            "distance_to_target": d0,
            "speed": speed,
            "captured": captured & finite,
            "below_floor": below_floor,
            "out_of_corridor": corridor > t.corridor_radius,
            "completed": completed,
        }
        return StepResult(new_task, obs, reward, terms, terminated, truncated, metrics)

    return task_step

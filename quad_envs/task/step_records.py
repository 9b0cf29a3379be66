"""What a task step carries: the task's own state, the step's result, and a vehicle state as
components; and the end of the step that both reference modes (:mod:`quad_envs.task.tracking`,
:mod:`quad_envs.task.timed`) share, :func:`finish_step`."""

from __future__ import annotations

from typing import NamedTuple

from quad_envs.task.model import QuadState
from quad_envs.task.xp import known_true, parts


class TaskState(NamedTuple):
    target_idx: object  # index of the first target point (starts at 1)
    prev_pos: object  # (3,) position at the previous policy step
    step: object  # policy steps taken this episode
    completed: object  # the last waypoint has been reached
    speed: object = 0.0  # timed mode: the reference's speed along the path (m/s)
    last_advance: object = 0  # the step at which the targets last advanced (0 at the start)
    err_integral: object = None  # (3,) leaky mean of the error vector (observe_error_integral), else None


class StepResult(NamedTuple):
    task: TaskState
    obs: object
    reward: object
    terms: dict  # weighted reward terms, reward == sum(terms.values())
    terminated: object
    truncated: object
    metrics: dict


def state_components(state: QuadState) -> QuadState:
    """The state with each field as components (a no-op for a state of lists): the task step
    takes a state of lists (one CPU env) or of arrays (numpy, JAX)."""
    if isinstance(state.pos, list):
        return state
    return QuadState(*(parts(v) for v in state))


def finish_step(task: TaskState, obs, terms: dict, terminated, finite, *, err, distance, speed, captured, below_floor,
                out_of_corridor, max_steps: int, xp) -> StepResult:
    """The step's result from what a reference mode measured (``task`` is the new task state):
    what a non-finite state touched (the terms, ``err``, ``distance``, ``speed``, ``captured``)
    is zeroed, the reward is the sum of the terms, and the episode is truncated at
    ``max_steps`` unless it terminated."""
    if not known_true(finite):
        where = xp.where
        terms = {k: where(finite, v, 0.0) for k, v in terms.items()}
        err, distance, speed = where(finite, err, 0.0), where(finite, distance, 0.0), where(finite, speed, 0.0)
        captured = captured & finite
    metrics = {
        "tracking_error": err,
        "distance_to_target": distance,
        "speed": speed,
        "captured": captured,
        "below_floor": below_floor,
        "out_of_corridor": out_of_corridor,
        "completed": task.completed,
    }
    truncated = (task.step >= max_steps) & xp.logical_not(terminated)
    return StepResult(task, obs, sum(terms.values()), terms, terminated, truncated, metrics)


def error_integral_step(config, ctrl_dt: float | None):
    """``update(task.err_integral, error_vector, *, xp)``: one policy step of the low-pass of
    ``TaskConfig.observe_error_integral`` (None when it is off: the state keeps None)."""
    if not config.task.observe_error_integral:
        return lambda integral, error, *, xp: integral
    if ctrl_dt is None:
        raise ValueError("observe_error_integral needs the policy step ctrl_dt")
    k = min(1.0, float(ctrl_dt) / float(config.task.error_integral_tau))

    def update(integral, error, *, xp):
        return xp.stack([m + k * (e - m) for m, e in zip(parts(integral), error)], axis=-1)

    return update

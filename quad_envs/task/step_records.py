"""What a task step carries: the task's own state, the step's result, and a vehicle state as
components. Both reference modes (:mod:`quad_envs.task.tracking`, :mod:`quad_envs.task.timed`)
build them."""

from __future__ import annotations

from typing import NamedTuple

from quad_envs.task.model import QuadState
from quad_envs.task.xp import parts


class TaskState(NamedTuple):
    target_idx: object  # index of the first target point (starts at 1)
    prev_pos: object  # (3,) position at the previous policy step
    step: object  # policy steps taken this episode
    completed: object  # the last waypoint has been reached
    speed: object = 0.0  # timed mode: the reference's speed along the path (m/s)
    last_advance: object = 0  # the step at which the targets last advanced (0 at the start)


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

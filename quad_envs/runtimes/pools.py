"""Which trajectories a runtime flies: a dataset selection, checked against the task's rules."""

from __future__ import annotations

import os
import warnings
from typing import Sequence

from quad_envs import dataset
from quad_envs.task.config import TaskConfig
from quad_envs.task.tracking import unflyable_reason

RESET_OPTIONS = ("trajectory",)
"""Keys ``reset(options=...)`` accepts: ``{"trajectory": name_or_path}`` flies that one."""

DR_RESET_OPTIONS = ("domain_params",)
"""Further keys the CPU env accepts under domain randomisation: ``{"domain_params": DRParams}``
fixes the episode's draw (see :mod:`quad_envs.task.randomization`)."""


def check_reset_options(options, accepted: Sequence[str] = RESET_OPTIONS) -> dict:
    """``options`` as a dict, refusing keys not in ``accepted``."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"unknown reset options {unknown}; QuadTrack understands {list(accepted)} here")
    return options


def check_seed(seed) -> int | None:
    """A reset seed by Gymnasium's rule, which the CPU env applies (``gymnasium.Env.reset``):
    None or a Python int >= 0; else ``gymnasium.error.Error`` in one line (-1, 3.7, "5")."""
    if seed is not None:
        from gymnasium.utils.seeding import np_random

        np_random(seed)  # raises on a bad seed
    return seed


def check_flyable(trajectory: dataset.Trajectory, task: TaskConfig) -> dataset.Trajectory:
    """The trajectory, or a ValueError saying why the task's rules make it unflyable."""
    reason = unflyable_reason(trajectory.points, task)
    if reason is not None:
        raise ValueError(f"trajectory {trajectory.name!r} cannot be flown: {reason}")
    return trajectory


def flyable_pool(spec: str | Sequence[str] | None, task: TaskConfig) -> tuple[list[str], dict[str, str]]:
    """(entries, skipped) for a selection (see :func:`quad_envs.dataset.resolve_trajectories`).

    A trajectory named on its own (a dataset name or a CSV path, alone, in a list or in a ``+``
    mix) that the task cannot fly is refused with the reason; one that only came with a tag
    ("all", a family, ...) is left out of the pool and listed in ``skipped`` (name -> reason)
    with a warning. An empty pool is refused.
    """
    items = [spec] if spec is None or isinstance(spec, (str, os.PathLike)) else list(spec)
    items = [dataset.path_spec(i) if isinstance(i, os.PathLike) else i for i in items]
    items = [part for item in items for part in (dataset.mix_parts(item) if isinstance(item, str) else [item])]
    entries: list[str] = []
    skipped: dict[str, str] = {}
    for item in items:
        resolved = dataset.resolve_trajectories(item)
        explicit = len(resolved) == 1 and resolved[0] == item
        for entry in resolved:
            if entry == dataset.PROCEDURAL:  # drawn at reset, flyable by construction
                entries.append(entry)
                continue
            trajectory = dataset.load(entry)
            reason = unflyable_reason(trajectory.points, task)
            if reason is None:
                entries.append(entry)
            elif explicit:
                raise ValueError(f"trajectory {trajectory.name!r} cannot be flown: {reason}")
            else:
                skipped[trajectory.name] = reason
    if skipped:
        warnings.warn("left out of the pool, unflyable under the task's rules: "
                      + "; ".join(f"{k} ({v})" for k, v in skipped.items()), stacklevel=3)
    if not entries:
        raise ValueError(f"no flyable trajectory in {spec!r}" + (f" (left out: {sorted(skipped)})" if skipped else ""))
    return entries, skipped

"""Which timed-reference goals the vehicle can fly at all: the sideways acceleration a path
takes at a commanded speed against the most the vehicle's rotors give.

Flying a curve of curvature kappa at speed v takes v^2 kappa sideways; at constant height the
rotors give at most sqrt((4 f_max / m)^2 - g^2) (:func:`sideways_accel_limit`: 19.1 m/s^2 for
the shipped MJCF, thrust to weight 2.18), less whatever attitude control needs. The curvature
is the dataset's ``curvature_profile`` (resampled every 0.1 m, smoothed over 0.1 m). Where a
path takes more, no controller stays on it: it flies a wider arc, off the scheduled point.
``quadtrack-bench --reference-mode timed`` and ``benchmarks/timed_feasibility.py`` both use
this module.

A path is also out of reach when the timed reference cannot get to its end within the episode:
the schedule speeds up from rest at ``reference_accel`` to the commanded speed
(:func:`schedule_duration`), and the episode is truncated after ``max_steps`` policy steps (16 s
by default), so at 1 m/s the longest paths of the common set (spiral_v, swirl, tornado) end
truncated whoever flies them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quad_envs import dataset
from quad_envs.task.model import VehicleParams, load_model
from quad_envs.task.timed import path_table

WITHIN_CM = 3.0
"""A timed (trajectory, speed) pair counts as flown well when it completed with a mean schedule
error of at most this (cm): "completed within 3 cm"."""


def sideways_accel_limit(vehicle: VehicleParams | None = None) -> float:
    """Largest horizontal acceleration at constant height, all rotors at their limit (m/s^2);
    ``vehicle`` defaults to the shipped MJCF's."""
    vehicle = VehicleParams.from_model(load_model()) if vehicle is None else vehicle
    return vehicle.max_sideways_accel


def schedule_duration(length_m: float, speed: float, accel: float = math.inf) -> float:
    """Seconds the timed reference takes to reach the end of a path ``length_m`` long: from rest
    at ``accel`` (m/s^2; inf: no ramp) up to ``speed`` (m/s), then at ``speed``
    (the inverse of :func:`quad_envs.task.timed.schedule_arc`)."""
    ramp_s = float(speed) / float(accel)
    if length_m <= 0.5 * speed * ramp_s:
        return math.sqrt(2.0 * length_m / accel)
    return length_m / speed + 0.5 * ramp_s


def path_feasibility(points, speed: float, a_max: float, time_limit_s: float | None = None,
                     accel: float = math.inf) -> dict[str, Any]:
    """At ``speed`` (m/s): the largest sideways acceleration the path takes (m/s^2), the share of
    its length within ``a_max``, the seconds the schedule takes to its end (``schedule_s``, with a
    ramp at ``accel``), whether that is within the episode's ``time_limit_s`` (``within_time``;
    None: no limit), and ``feasible``: within the acceleration limit along its whole length and
    within the time."""
    s, kappa = dataset.curvature_profile(points)
    weights = np.gradient(s) if len(s) > 1 else np.ones_like(s)
    lateral = float(speed) ** 2 * kappa
    over = float(weights[lateral > a_max].sum() / weights.sum()) if weights.sum() > 0 else 0.0
    _, arc = path_table(np.asarray(points, dtype=float), xp=np)  # the arc the timed env completes on
    duration = schedule_duration(float(arc[-1]), float(speed), float(accel))
    within_time = time_limit_s is None or duration <= float(time_limit_s)
    return {"max_sideways_accel": float(lateral.max()) if len(lateral) else 0.0,
            "share_within_limit": 1.0 - over, "schedule_s": duration, "within_time": bool(within_time),
            "feasible": over == 0.0 and bool(within_time)}


def timed_limits(env_config: dict | None, ctrl_dt: float | None = None) -> tuple[float, float]:
    """(episode length in s, reference_accel in m/s^2) of an env flown, from its config as a
    dict (a result's ``env_config``) and its policy step ``ctrl_dt`` (None: the shipped MJCF's
    timestep times the config's substeps); the task's defaults where the config says nothing."""
    from quad_envs.task.config import TaskConfig, Timing

    cfg = env_config or {}
    timing = cfg.get("timing") or {}
    max_steps = timing.get("max_steps", Timing().max_steps)
    if ctrl_dt is None:
        sim_dt = timing.get("sim_dt") or VehicleParams.from_model(load_model()).sim_dt
        ctrl_dt = sim_dt * timing.get("n_substeps", Timing().n_substeps)
    accel = (cfg.get("task") or {}).get("reference_accel", TaskConfig().reference_accel)
    return int(max_steps) * float(ctrl_dt), float(accel)

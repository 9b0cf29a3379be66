"""Which timed-reference goals the vehicle can fly at all: the sideways acceleration a path
takes at a commanded speed against the most the vehicle's rotors give.

Flying a curve of curvature kappa at speed v takes v^2 kappa sideways; at constant height the
rotors give at most sqrt((4 f_max / m)^2 - g^2) (:func:`sideways_accel_limit`: 19.1 m/s^2 for
the shipped MJCF, thrust to weight 2.18), less whatever attitude control needs. The curvature
is the dataset's ``curvature_profile`` (resampled every 0.1 m, smoothed over 0.1 m). Where a
path takes more, no controller stays on it: it flies a wider arc, off the scheduled point.
``quadtrack-bench --reference-mode timed`` and ``benchmarks/timed_feasibility.py`` both use
this module.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quad_envs import dataset
from quad_envs.task.model import VehicleParams, load_model

WITHIN_CM = 3.0
"""A timed (trajectory, speed) pair counts as flown well when it completed with a mean schedule
error of at most this (cm): "completed within 3 cm"."""


def sideways_accel_limit(vehicle: VehicleParams | None = None) -> float:
    """Largest horizontal acceleration at constant height, all rotors at their limit (m/s^2);
    ``vehicle`` defaults to the shipped MJCF's."""
    vehicle = VehicleParams.from_model(load_model()) if vehicle is None else vehicle
    return vehicle.max_sideways_accel


def path_feasibility(points, speed: float, a_max: float) -> dict[str, Any]:
    """At ``speed`` (m/s): the largest sideways acceleration the path takes (m/s^2), the share of
    its length within ``a_max``, and ``feasible`` (within the limit along its whole length)."""
    s, kappa = dataset.curvature_profile(points)
    weights = np.gradient(s) if len(s) > 1 else np.ones_like(s)
    accel = float(speed) ** 2 * kappa
    over = float(weights[accel > a_max].sum() / weights.sum()) if weights.sum() > 0 else 0.0
    return {"max_sideways_accel": float(accel.max()) if len(accel) else 0.0,
            "share_within_limit": 1.0 - over, "feasible": over == 0.0}

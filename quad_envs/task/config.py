"""Frozen configuration of the QuadTrack task.

Physical constants of the vehicle are not here: they are read from the MJCF model once
(see :class:`quad_envs.task.model.VehicleParams`). Everything here is a choice of the task.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np

from quad_envs.task.dr_config import (DR_PRESETS, MAX_ACTION_DELAY, MIN_SCALE, DRConfig,  # noqa: F401 (re-exported)
                                      dr_from_spec, resolve_dr)

ACTION_MODES = ("ctbr", "rotor_thrust", "body_torque")
REWARD_VARIANTS = ("report", "reference_code", "shaped")
CORRIDOR_MODES = ("segment", "first_target")
MAX_RESET_NOISE = 0.5
"""Largest ``reset_noise`` (m): the corridor's radius, past which a start may lie outside it."""
REFERENCE_MODES = ("waypoints", "timed")


def check_int(name: str, value, lo: int | None = None) -> int:
    """``value`` as an int if it is an integral number (an int, a numpy integer or a whole float;
    never a bool or a string) of at least ``lo``; else a one-line ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value != int(value):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if lo is not None and value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def check_bool(name: str, value) -> bool:
    """``value`` if it is a bool (Python or numpy); else a one-line ValueError naming ``name``
    (the string "false" is not False)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


class FrozenScales(Mapping):
    """A read-only, hashable copy of a {term: weight} mapping (configs are frozen and hashable)."""

    def __init__(self, items: Mapping[str, float]):
        self._d = {str(k): float(v) for k, v in dict(items).items()}

    def __getitem__(self, key: str) -> float:
        return self._d[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(frozenset(self._d.items()))

    def __repr__(self) -> str:
        return f"FrozenScales({self._d!r})"


# Weights of each reward variant's unweighted terms: reward = sum(scales[k] * term[k]).
REWARD_SCALES = {
    # Report, eqs. 3-7: R1 + R2 + R3 + 10 * [within 5 cm] + (R1 + R2 + R3) * |v|.
    "report": {"proximity": 1.0, "approach": 1.0, "approach_axes": 1.0, "access": 10.0, "speed": 1.0},
    # Reference code: sum 1/(1 + 10 d_i) / 6 + uprightness + spin.
    "reference_code": {"proximity_linear": 1.0, "upright": 1.0, "spin": 1.0},
    # QuadTrack's shaped variant for fast universal tracking: progress along the path and
    # waypoint captures dominate, small proximity shaping, cross-track and crash penalties
    # (see docs/env.md).
    "shaped": {
        "proximity": 0.2,
        "access": 5.0,
        "progress": 50.0,
        "path_progress": 0.0,
        "cross_track": -5.0,
        "rate_penalty": -0.002,
        "yaw": 0.0,
        "crash": -10.0,
    },
}

# The timed reference's terms (quad_envs.task.timed), whatever the variant.
TIMED_SCALES = {"proximity": 1.0, "on_schedule": 1.0, "schedule_error": 0.0, "yaw": 0.0, "across_track": 0.0,
                "body_rate": 0.0, "crash": -10.0}
TIMED_PREFIX = "timed."
"""``RewardConfig.scales`` keys ``timed.TERM`` weight the timed mode's ``TERM`` alone."""


@dataclass(frozen=True)
class Timing:
    """Policy and physics timing. ``sim_dt`` None takes the MJCF's ``<option timestep>``."""

    n_substeps: int = 2
    """Physics steps per policy step; the CTBR rate loop runs at every one."""
    sim_dt: float | None = None
    """Physics step in seconds (None: the model's timestep, 0.005 s)."""
    max_steps: int = 1600
    """Policy steps before an episode is truncated (1600 x 0.01 s = 16 s)."""


@dataclass(frozen=True)
class ControllerConfig:
    """CTBR rate controller: tau = J Kp (w_des - w) + w x (J w), then the airmode mixer."""

    kp: tuple[float, float, float] = (5.0, 5.0, 5.0)
    """Proportional gain on the body-rate error, per axis (1/s)."""
    max_body_rate: tuple[float, float, float] = (10.0, 10.0, 5.0)
    """Body rate (rad/s) commanded by an action of +-1 on roll, pitch, yaw.

    The reference leaves actions unscaled (+-1 rad/s), which caps roll and pitch at
    about 57 deg/s; 10 rad/s roll/pitch (Crazyflie firmware allows ~12.5) lets the drone
    bank into 2-3 m/s turns within 0.1-0.2 s, yaw needs less."""
    body_torque_limit: float = 0.005
    """``body_torque`` mode: torque in N m for an action of +-1 (reference code), on the default
    vehicle; other vehicles scale it by their mean inertia over the Crazyflie's."""
    body_thrust_limit: float = 2.0
    """``body_torque`` mode: collective thrust in N for an action of +1 (reference code), on the
    default vehicle; other vehicles scale it by their mass over the Crazyflie's."""


@dataclass(frozen=True)
class TaskConfig:
    """Targets, observation, termination and disturbances."""

    n_targets: int = 3
    """Future target points in the observation (3 x 3 + 10 = 19 numbers by default)."""
    capture_radius: float = 0.05
    """Targets advance by one point when the drone is this close to the first target (m)."""
    corridor_radius: float = 0.5
    """Terminate when farther than this from the corridor (m)."""
    corridor_mode: str = "segment"
    """'segment': distance to the segment previous -> first target (QuadTrack default);
    'first_target': distance to the first target (the reference rule, ends line_fold at once)."""
    end_on_completion: bool = False
    """End the episode (``terminated``, not a crash) once the last waypoint is reached. The
    reference holds the final point until the step limit; for training, ending there keeps the
    batch about flying rather than hovering at the end."""
    floor_height: float = 0.8
    """Terminate below this height (m)."""
    drag_coefficient: float = 0.001
    """Air drag f = -k sign(v) v^2 per world axis (N s^2 / m^2)."""
    observe_previous_target: bool = False
    """Append previous target - position (3 numbers) to the observation: the start of the
    segment the tracking error is measured from, which the reference's 19 numbers lack."""
    observe_error_integral: bool = False
    """Append the leaky mean of the error vector (3 numbers): target point - position, low-passed
    with time constant ``error_integral_tau``, x 10 (a steady 5 cm offset reads 0.5). The error is
    the tracking error's: to the nearest point of the line previous -> first target (waypoints),
    or to the scheduled point (timed). An integral action for a memoryless policy: a constant
    force (wind) leaves a constant offset, which this entry accumulates."""
    observe_previous_action: bool = False
    """Append the policy's previous action (4 numbers) as the env applied it: clipped to [-1, 1],
    NaN as 0, zeros at reset; before any action delay. Lets a memoryless policy see what it
    commanded while motor lag and delay have not yet shown it in the state."""
    observe_feed_forward: bool = False
    """Append the timed reference's velocity and acceleration now (6 numbers, world frame; zeros
    in the waypoint mode; :func:`quad_envs.task.timed.schedule_feed_forward`): the feed-forward a
    tracking controller adds, which the policy otherwise infers from the observed schedule points."""
    observe_schedule_past_end: bool = False
    """Timed mode: the observed schedule points go on past the last waypoint along the last
    segment, at the schedule's speed, instead of stopping there; the tracking error, the rewarded
    error and the completion rule are unchanged (:func:`quad_envs.task.timed.observed_schedule_point`).
    Without it the last 0.3 s of the schedule look like a stop to the policy."""
    error_integral_tau: float = 0.5
    """Time constant of ``observe_error_integral``'s low-pass (s)."""
    obs_pos_scale: float = 1.0 / 3.0
    obs_vel_scale: float = 0.5
    obs_ang_vel_scale: float = 1.0 / math.pi
    reference_mode: str = "waypoints"
    """'waypoints': targets advance when reached (the reference); 'timed': the target moves
    along the path at ``reference_speed`` (see :mod:`quad_envs.task.timed`)."""
    reference_speed: float | tuple[float, float] = 1.0
    """Timed mode: speed of the reference along the path (m/s), or a (lo, hi) range drawn
    per episode."""
    reference_accel: float = 5.0
    """Timed mode: the reference starts at rest and speeds up at this rate (m/s^2) to
    ``reference_speed``; ``math.inf`` starts it at full speed. A drone starting at rest cannot
    follow a step to 4 m/s within the 0.5 m corridor (see docs/env.md)."""
    observe_reference_mode: bool = False
    """Append the reference mode to the observation (1 number: 1.0 timed, 0.0 waypoints), for
    a policy trained on both modes, whose targets look alike but mean different things."""
    reset_noise: float = 0.0
    """Half-width of a uniform start-position perturbation (m), and of the velocity (m/s), body
    rate (rad/s) and roll/pitch quaternion-component perturbations; in [0, MAX_RESET_NOISE].
    0 gives the reference start: at the first point, level, at rest."""
    random_start: float = 0.0
    """Waypoint mode, for training: the probability that an episode starts at a waypoint drawn
    uniformly from the path (any but the last), flying towards the next one at a speed drawn
    uniformly in [0, ``random_start_speed``]. 0 (default) is the reference start at point 0."""
    random_start_speed: float = 1.0
    """Largest speed of a random start (m/s)."""
    stall_steps: int = 0
    """Waypoint mode, for training: end the episode as failed (paying the crash term) when the
    targets have not advanced for this many steps; 0 (default) never does."""


@dataclass(frozen=True)
class RewardConfig:
    variant: str = "report"
    scales: Mapping[str, float] | None = None
    """Weights that override the variant's defaults (``REWARD_SCALES[variant]``) term by term:
    a term not named keeps its default weight, so ``{"access": 0.0}`` only drops the capture
    bonus. A term the variant lacks is refused. ``timed.TERM`` keys weight a term of the timed
    reference (:data:`TIMED_SCALES`) in that mode alone. Stored as a frozen copy: changing the
    caller's dict afterwards changes nothing."""

    def __post_init__(self):
        if self.variant not in REWARD_VARIANTS:
            raise ValueError(f"reward variant must be one of {REWARD_VARIANTS}, got {self.variant!r}")
        if self.scales is None:
            return
        if not isinstance(self.scales, Mapping):
            raise ValueError(f"reward scales must be a mapping of term -> weight, got {type(self.scales).__name__}")
        timed = {k for k in self.scales if isinstance(k, str) and k.startswith(TIMED_PREFIX)}
        unknown = sorted(set(self.scales) - timed - set(REWARD_SCALES[self.variant]), key=str)
        if unknown:
            raise ValueError(f"unknown reward terms {unknown} for variant {self.variant!r} "
                             f"(its terms: {sorted(REWARD_SCALES[self.variant])}; the timed reference's: "
                             f"{', '.join(TIMED_PREFIX + k for k in TIMED_SCALES)})")
        unknown = sorted(k for k in timed if k[len(TIMED_PREFIX):] not in TIMED_SCALES)
        if unknown:
            raise ValueError(f"unknown timed reward terms {unknown} (the timed reference's terms: "
                             f"{', '.join(TIMED_PREFIX + k for k in TIMED_SCALES)})")
        bad = {k: v for k, v in self.scales.items()
               if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)}
        if bad:
            raise ValueError(f"reward scales must be finite numbers, got {bad}")
        object.__setattr__(self, "scales", FrozenScales(self.scales))

    def resolved_scales(self) -> Mapping[str, float]:
        """The weight of every term of the variant: its defaults, overridden by ``scales`` (its
        ``timed.TERM`` keys aside, which weight the timed mode)."""
        own = {k: v for k, v in (self.scales or {}).items() if not k.startswith(TIMED_PREFIX)}
        return FrozenScales({**REWARD_SCALES[self.variant], **own})


def speed_range(reference_speed) -> tuple[float, float]:
    """(lo, hi) of a speed or a range; clear errors for bad values."""
    value = reference_speed
    pair = tuple(value) if not isinstance(value, str) and np.ndim(value) == 1 else (value, value)
    if len(pair) != 2 or not all(isinstance(v, (int, float, np.integer, np.floating))
                                 and not isinstance(v, (bool, np.bool_)) for v in pair):
        raise ValueError(f"reference_speed must be a number (m/s) or a (lo, hi) pair of numbers, got {value!r}")
    lo, hi = pair
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= 0 or hi <= 0:
        raise ValueError(f"reference_speed must be positive m/s, got {reference_speed!r}")
    if lo > hi:
        raise ValueError(f"reference_speed range is inverted: ({lo}, {hi})")
    return float(lo), float(hi)


@dataclass(frozen=True)
class EnvConfig:
    action_mode: str = "ctbr"
    timing: Timing = field(default_factory=Timing)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    domain_randomization: object = None
    """None, "train", "eval" or a :class:`DRConfig`."""
    vehicle: str = "crazyflie"
    """The quadrotor flown: a built-in name ("crazyflie", "hummingbird", "racer"; see
    :data:`quad_envs.task.model.VEHICLES`) or the path of a user's MJCF in the convention of
    docs/env.md ("Vehicles"). Its constants are read from the model; the file is checked when
    an env loads it."""

    def __post_init__(self):
        if not isinstance(self.vehicle, str) or not self.vehicle:
            raise ValueError(f"vehicle must be a built-in name or the path of an MJCF file, got {self.vehicle!r}")

        if self.task.reference_mode not in REFERENCE_MODES:
            raise ValueError(f"reference_mode must be one of {REFERENCE_MODES}, got {self.task.reference_mode!r}")
        speed_range(self.task.reference_speed)
        acc = self.task.reference_accel
        if isinstance(acc, bool) or not isinstance(acc, (int, float)) or not acc > 0 or acc != acc:
            raise ValueError(f"reference_accel must be a number > 0 (m/s^2; inf: no ramp), got {acc!r}")
        dr = resolve_dr(self.domain_randomization)
        custom = isinstance(self.domain_randomization, DRConfig) or "," in str(self.domain_randomization)
        if dr is not None and custom:  # a custom draw: it must act within the episode
            dr.check_episode(check_int("max_steps", self.timing.max_steps, 1))
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.task.corridor_mode not in CORRIDOR_MODES:
            raise ValueError(f"corridor_mode must be one of {CORRIDOR_MODES}, got {self.task.corridor_mode!r}")
        for name, value in (("n_substeps", self.timing.n_substeps), ("max_steps", self.timing.max_steps),
                            ("n_targets", self.task.n_targets)):
            check_int(name, value, 1)
        for name in ("end_on_completion", "observe_previous_target", "observe_reference_mode", "observe_error_integral",
                     "observe_previous_action", "observe_feed_forward", "observe_schedule_past_end"):
            check_bool(name, getattr(self.task, name))
        tau = self.task.error_integral_tau
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"error_integral_tau must be a positive finite number of seconds, got {tau!r}")
        rs, rs_speed = self.task.random_start, self.task.random_start_speed
        if isinstance(rs, bool) or not isinstance(rs, (int, float)) or not 0.0 <= rs <= 1.0:
            raise ValueError(f"random_start must be a probability in [0, 1], got {rs!r}")
        if isinstance(rs_speed, bool) or not isinstance(rs_speed, (int, float)) or not 0.0 <= rs_speed <= 10.0:
            raise ValueError(f"random_start_speed must be a number in [0, 10] (m/s), got {rs_speed!r}")
        cap = self.task.capture_radius
        if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not 0.0 < cap < self.task.corridor_radius:
            raise ValueError(f"capture_radius must be a number in (0, corridor_radius = {self.task.corridor_radius}) "
                             f"(m), got {cap!r}")
        stall = self.task.stall_steps
        if isinstance(stall, bool) or not isinstance(stall, int) or stall < 0:
            raise ValueError(f"stall_steps must be an integer >= 0, got {stall!r}")
        if rs > 0 and self.task.reference_mode == "timed":
            raise ValueError("random_start applies to the waypoint reference mode, not 'timed'")
        noise = self.task.reset_noise
        if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0.0 <= noise <= MAX_RESET_NOISE:
            raise ValueError(f"reset_noise must be a number in [0, {MAX_RESET_NOISE}] (m), got {noise!r}")


def _keep(name, value):
    return value


def _at_least(lo: int):
    return lambda name, value: check_int(name, value, lo)


def _speed(name, value):
    return tuple(value) if np.ndim(value) == 1 else value  # speed_range refuses what is neither a number nor a pair


CONFIG_SHORTCUTS = {
    # keyword: (the part of EnvConfig it sets, None for EnvConfig itself; its check / conversion)
    "action_mode": (None, _keep),
    "max_steps": ("timing", _at_least(1)),
    "n_targets": ("task", _at_least(1)),
    "reset_noise": ("task", lambda name, value: float(value)),
    "observe_previous_target": ("task", check_bool),
    "end_on_completion": ("task", check_bool),
    "random_start": ("task", _keep),
    "random_start_speed": ("task", _keep),
    "stall_steps": ("task", _at_least(0)),
    "capture_radius": ("task", _keep),
    "corridor_mode": ("task", _keep),
    "reference_mode": ("task", _keep),
    "reference_speed": ("task", _speed),
    "reference_accel": ("task", _keep),
    "observe_reference_mode": ("task", check_bool),
    "observe_error_integral": ("task", check_bool),
    "observe_previous_action": ("task", check_bool),
    "observe_feed_forward": ("task", check_bool),
    "observe_schedule_past_end": ("task", check_bool),
    "vehicle": (None, lambda name, value: str(value)),  # a pathlib.Path becomes its text
}
"""The keyword shortcuts of :func:`make_config` (and of the env constructors): each sets the
field of its name; None keeps the base config's value."""


def make_config(config: EnvConfig | None = None, *, reward_variant: str | None = None,
                reward_scales: Mapping[str, float] | None = None, domain_randomization=False,
                **shortcuts) -> EnvConfig:
    """An EnvConfig from a base config and the env constructors' keyword shortcuts
    (:data:`CONFIG_SHORTCUTS`; None keeps the base's value).

    ``reward_variant`` keeps the base config's custom scales (refused if the new variant lacks
    one of their terms); ``reward_scales`` overrides weights term by term (see RewardConfig).
    ``domain_randomization`` None switches it off; left out, the base's is kept.
    """
    unknown = next((k for k in shortcuts if k not in CONFIG_SHORTCUTS), None)
    if unknown is not None:
        raise TypeError(f"make_config() got an unexpected keyword argument {unknown!r}")

    def changes(part) -> dict:
        return {k: check(k, shortcuts[k]) for k, (where, check) in CONFIG_SHORTCUTS.items()
                if where == part and shortcuts.get(k) is not None}

    cfg = config or EnvConfig()
    own = changes(None)
    if "action_mode" in own:
        cfg = dataclasses.replace(cfg, action_mode=own["action_mode"])
    if reward_variant is not None or reward_scales is not None:
        variant = cfg.reward.variant if reward_variant is None else reward_variant
        scales = {**(cfg.reward.scales or {}), **(reward_scales or {})} or None
        cfg = dataclasses.replace(cfg, reward=RewardConfig(variant=variant, scales=scales))
    timing = changes("timing")
    if timing:
        cfg = dataclasses.replace(cfg, timing=dataclasses.replace(cfg.timing, **timing))
    task = changes("task")
    if "vehicle" in own:
        cfg = dataclasses.replace(cfg, vehicle=own["vehicle"])
    if domain_randomization is not False:
        cfg = dataclasses.replace(cfg, domain_randomization=domain_randomization)
    if task:
        cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, **task))
    return cfg

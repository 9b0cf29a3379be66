"""Domain randomisation: per-episode draws of the vehicle and its surroundings.

``EnvConfig.domain_randomization`` is None (off), ``"train"``, ``"eval"`` (a wider set, so
that evaluation measures robustness beyond training) or a :class:`DRConfig`. Per episode:

- mass and inertia scales (the true vehicle; the controller keeps the nominal values);
- a scale on every rotor's thrust (so on the maximum thrust);
- a scale on the drag coefficient;
- a first-order motor lag of time constant ``motor_tau`` (0 = today's instant rotors);
- an action delay of 0..N policy steps (the env starts with zero actions in the queue);
- observation noise (Gaussian, std per part: position, velocity, attitude, body rates);
- a constant external force (wind) and a push of ``push_steps`` policy steps at a random step.

Scales, motor lag, delay and noise mean the same on every vehicle. The forces (``wind_force``,
``push_force``) are given for the default vehicle (the Crazyflie's 0.028 kg) and applied times
``vehicle.mass / default mass``: the same acceleration on any vehicle (:func:`force_scale`).

The physics is one pure function, :func:`make_randomized_actuation` (written on components,
:mod:`quad_envs.task.xp`), called by the CPU env on Python floats and by the MJX env on JAX
arrays: rotor thrusts pass through the motor lag to the actuators, and one world wrench on the body turns MuJoCo's nominal rigid body into the drawn one. With mass
scale s_m, inertia scale s_J (one scalar, so w x Jw scales with it) and thrust scale s_T::

    xfrc_force  = (s_T F_rotor + F_drag + F_ext) / s_m - F_rotor
    xfrc_torque = (s_T tau_rotor + tau_body) / s_J - tau_rotor

which gives exactly a = F_true / (s_m m) - g and s_J J dw/dt + w x (s_J J w) = tau_true.
All randomness enters through uniforms (:data:`N_DR_UNIFORMS`) and normals, so both runtimes
give the same episode for the same numbers (the parity test passes them in).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

from quad_envs.task.config import DR_PRESETS, MAX_ACTION_DELAY, MIN_SCALE, DRConfig, resolve_dr  # noqa: F401 (DR_PRESETS, resolve_dr re-exported)
from quad_envs.task.control import Actuation, drag_force, quat_to_rotmat
from quad_envs.task.model import default_vehicle
from quad_envs.task.observation import ObsLayout
from quad_envs.task.xp import parts


class DRParams(NamedTuple):
    """One episode's draw (numpy or JAX scalars/arrays)."""

    mass_scale: object
    inertia_scale: object
    thrust_scale: object
    drag_scale: object
    motor_tau: object
    action_delay: object  # int
    wind: object  # (3,) N, world frame
    push: object  # (3,) N, world frame
    push_start: object  # int, policy step


class DRState(NamedTuple):
    params: DRParams
    motor: object  # (4,) rotor thrusts the motors deliver now (N)
    queue: object  # (max_delay, 4) actions not yet applied, newest first


N_DR_UNIFORMS = 14
N_DR_NORMALS = 13


def _direction(u_z, u_phi, *, xp):
    z = 2.0 * u_z - 1.0
    r = xp.sqrt(xp.maximum(1.0 - z * z, 0.0))
    phi = 2.0 * math.pi * u_phi
    return xp.stack([r * xp.cos(phi), r * xp.sin(phi), z])


RANGED = ("mass_scale", "inertia_scale", "thrust_scale", "drag_scale", "motor_tau", "action_delay", "wind_force",
          "push_force", "push_window")
"""The :class:`DRConfig` fields that :func:`draw_params` draws from, each a (lo, hi) pair."""


def draw_params(u, cfg: DRConfig, *, xp) -> DRParams:
    """An episode's parameters from ``N_DR_UNIFORMS`` uniforms in [0, 1)."""
    return _draw(u, {name: getattr(cfg, name) for name in RANGED}, xp=xp)


def draw_params_between(u, start: DRConfig, end: DRConfig, level, *, xp) -> DRParams:
    """The draw from the ranges ``level`` of the way from ``start``'s to ``end``'s (0: start's,
    1: end's; ``level`` may be traced): each range end moves linearly, the action delay's and the
    push window's too, their draws rounded down to whole steps as in :func:`draw_params`."""
    ranges = {name: tuple(a + level * (b - a) for a, b in zip(getattr(start, name), getattr(end, name)))
              for name in RANGED}
    return _draw(u, ranges, xp=xp)


def curriculum_ranges(start: DRConfig | None, end: DRConfig) -> tuple[DRConfig, DRConfig]:
    """(start, the one whose action queue fits both) of a curriculum from ``start`` (nominal when
    None) to ``end``; ValueError when they differ in what stays fixed (push_steps)."""
    start = start or DRConfig()
    if end.push_steps != start.push_steps:
        raise ValueError(f"a DR curriculum keeps push_steps ({start.push_steps}); its end has {end.push_steps}")
    return start, max(start, end, key=lambda c: c.max_delay)


def _draw(u, r: dict, *, xp) -> DRParams:
    def between(i, lo_hi):
        return lo_hi[0] + (lo_hi[1] - lo_hi[0]) * u[i]

    lo, hi = r["action_delay"]
    delay = xp.minimum(xp.floor(lo + (hi - lo + 1) * u[5]), xp.floor(hi)).astype(xp.int32)
    wlo, whi = r["push_window"]
    return DRParams(
        mass_scale=between(0, r["mass_scale"]), inertia_scale=between(1, r["inertia_scale"]),
        thrust_scale=between(2, r["thrust_scale"]), drag_scale=between(3, r["drag_scale"]),
        motor_tau=between(4, r["motor_tau"]), action_delay=delay,
        wind=between(6, r["wind_force"]) * _direction(u[7], u[8], xp=xp),
        push=between(9, r["push_force"]) * _direction(u[10], u[11], xp=xp),
        push_start=xp.floor(wlo + (whi - wlo) * u[12]).astype(xp.int32),
    )


def check_params(params, cfg: DRConfig) -> DRParams:
    """A draw given to ``reset(options={"domain_params": ...})``, checked field by field with a
    one-line ValueError naming the field: finite numbers, scales >= :data:`MIN_SCALE`, drag
    scale and motor lag >= 0, wind and push 3-vectors, a whole action delay within the queue the
    env allocates (0 .. ``cfg``'s largest delay) and a whole push start >= 0."""
    if not isinstance(params, DRParams):
        raise ValueError(f"reset option domain_params must be a DRParams, got {type(params).__name__}")

    def value(name, shape=()):
        v = np.asarray(getattr(params, name))
        if v.shape != shape or v.dtype.kind not in "fiu" or not np.isfinite(v).all():
            what = "a finite number" if shape == () else f"{shape[0]} finite numbers"
            raise ValueError(f"domain_params.{name} must be {what}, got {getattr(params, name)!r}")
        return v

    def at_least(name, lo):
        if value(name) < lo:
            raise ValueError(f"domain_params.{name} must be >= {lo:g}, got {getattr(params, name)!r}")

    for name in ("mass_scale", "inertia_scale", "thrust_scale"):
        at_least(name, MIN_SCALE)
    for name in ("drag_scale", "motor_tau"):
        at_least(name, 0.0)
    value("wind", (3,))
    value("push", (3,))
    steps = {}
    for name, hi in (("action_delay", cfg.max_delay), ("push_start", None)):
        v = value(name)
        if v != np.floor(v) or v < 0 or (hi is not None and v > hi):
            bound = f"a whole number in [0, {hi}] (this env's largest delay, DRConfig.action_delay)" if hi is not None \
                else "a whole number >= 0"
            raise ValueError(f"domain_params.{name} must be {bound}, got {getattr(params, name)!r}")
        steps[name] = int(v)
    return params._replace(**steps)


def initial_dr_state(params: DRParams, cfg: DRConfig, vehicle, *, xp) -> DRState:
    """Motors start at the nominal hover thrust; the action queue holds zeros. (``zeros + c``,
    not ``full(4, c)``: JAX types the latter weakly and the step's output strongly, and the
    change compiles the jitted rollout a second time.)"""
    return DRState(params, xp.zeros(4) + vehicle.hover_thrust / 4.0, xp.zeros((cfg.max_delay, 4)))


def delayed_action(action, dr: DRState, *, xp):
    """(action applied this step, new state): the queue shifts by one; delay d applies the
    action given d steps ago."""
    history = xp.concatenate([action[None], dr.queue], axis=0)
    applied = history[dr.params.action_delay]
    return applied, dr._replace(queue=history[:-1])


def force_scale(vehicle) -> float:
    """What the DR forces (given for the default vehicle) are multiplied by on ``vehicle``:
    its mass over the default vehicle's (exactly 1.0 on the default)."""
    return float(vehicle.mass) / float(default_vehicle().mass)


def make_randomized_actuation(actuation: Actuation, cfg: DRConfig, k_drag: float, vehicle, sim_dt: float) -> Callable:
    """Wrap ``actuation.apply`` (from :func:`quad_envs.task.control.make_actuation`) on
    components: ``(command, state, dr, step, *, xp) -> ((ctrl, xfrc), new DRState)``, ``step``
    the policy step; ``dr.params`` and ``dr.motor`` hold numbers or arrays."""
    apply = actuation.apply
    k_force = force_scale(vehicle)
    torque_rows = [[float(x) for x in row] for row in vehicle.mixer[:3]]
    push_steps = int(cfg.push_steps)

    def apply_dr(command, state, dr: DRState, step, *, xp):
        p = dr.params
        ctrl, xfrc = apply(command, state, xp=xp)
        alpha = 1.0 - xp.exp(-sim_dt / xp.maximum(p.motor_tau, 1e-9))
        motor = [m + alpha * (c - m) for m, c in zip(parts(dr.motor), ctrl)]  # first-order lag towards ctrl
        m0, m1, m2, m3 = motor
        rot = quat_to_rotmat(state.quat)
        total = m0 + m1 + m2 + m3
        f_rotor = [r[2] * total for r in rot]
        tb0, tb1, tb2 = (row[0] * m0 + row[1] * m1 + row[2] * m2 + row[3] * m3 for row in torque_rows)
        tau_rotor = [r[0] * tb0 + r[1] * tb1 + r[2] * tb2 for r in rot]
        pushing = (step >= p.push_start) & (step < p.push_start + push_steps)
        push_on = xp.where(pushing, 1.0, 0.0)
        wind, push = parts(p.wind), parts(p.push)
        drag = drag_force(state.vel, k_drag)
        ds, ts, ms, js = p.drag_scale - 1.0, p.thrust_scale, p.mass_scale, p.inertia_scale
        # xfrc holds the nominal drag (and the body_torque mode's wrench), world frame.
        external = [wind[i] + push_on * push[i] for i in range(3)]
        if k_force != 1.0:
            external = [k_force * e for e in external]
        force = [(ts * f_rotor[i] + (xfrc[i] + ds * drag[i] + external[i])) / ms - f_rotor[i] for i in range(3)]
        torque = [(ts * tau_rotor[i] + xfrc[3 + i]) / js - tau_rotor[i] for i in range(3)]
        return (motor, force + torque), DRState(p, xp.stack(motor, axis=-1), dr.queue)

    return apply_dr


def observation_noise(normals, cfg: DRConfig, layout: ObsLayout, *, xp):
    """Additive observation noise in ``layout`` (an :class:`ObsLayout`), from ``N_DR_NORMALS``
    standard normals (an array or a list); one position error shifts every relative target
    (and the previous one)."""
    n = parts(normals)
    sp, sa, sv, sr = cfg.obs_noise_pos, cfg.obs_noise_att, cfg.obs_noise_vel, cfg.obs_noise_rate
    pos = (-n[0] * sp, -n[1] * sp, -n[2] * sp)
    noise = layout.build([pos] * layout.n_targets, [n[3] * sa, n[4] * sa, n[5] * sa, n[6] * sa],
                         (n[7] * sv, n[8] * sv, n[9] * sv), (n[10] * sr, n[11] * sr, n[12] * sr), pos, xp=xp,
                         finite=True, mode_value=0.0,  # normal draws are finite
                         error_integral=(0.0, 0.0, 0.0),  # a low-pass of the true error: its noise averages out
                         previous_action=(0.0, 0.0, 0.0, 0.0))  # the policy knows its own action
    return xp.stack(noise, axis=-1)


PRIVILEGED_QUEUE_ROWS = 2  # the eval ranges' largest action delay
PRIVILEGED_SIZE = 6 + 3 + 3 + 4 + 4 * PRIVILEGED_QUEUE_ROWS
"""Length of :func:`privileged_features`."""


def privileged_features(dr: DRState, step, push_steps: int, vehicle, *, xp):
    """What an asymmetric critic sees that the actor does not: the episode's draw and the hidden
    actuator state, on fixed scales (within about [-1, 1] over the eval ranges, so that no running
    statistics are needed): the scales' offsets from 1, motor lag, action delay, wind, the push
    acting at policy step ``step``, the motor thrusts relative to hover and the queued actions."""
    p = dr.params
    k = force_scale(vehicle)
    pushing = (step >= p.push_start) & (step < p.push_start + push_steps)
    scalars = xp.stack([(p.mass_scale - 1.0) / 0.2, (p.inertia_scale - 1.0) / 0.2, (p.thrust_scale - 1.0) / 0.1,
                        (p.drag_scale - 1.0) / 2.0, p.motor_tau / 0.03, p.action_delay / 2.0]).astype(xp.float32)
    wind = xp.asarray(p.wind, xp.float32) / (0.06 * k)
    push = xp.where(pushing, 1.0, 0.0) * xp.asarray(p.push, xp.float32) / (0.3 * k)
    motor = xp.asarray(dr.motor, xp.float32) / (vehicle.hover_thrust / 4.0) - 1.0
    queue = xp.asarray(dr.queue, xp.float32)[:PRIVILEGED_QUEUE_ROWS].reshape(-1)
    queue = xp.concatenate([queue, xp.zeros(4 * PRIVILEGED_QUEUE_ROWS - queue.shape[0], xp.float32)])
    return xp.concatenate([scalars, wind, push, motor, queue]).astype(xp.float32)


def params_info(params: DRParams) -> dict:
    """The drawn parameters as plain Python numbers, for ``info``."""
    out = {}
    for name in DRParams._fields:
        v = np.asarray(getattr(params, name))
        out[f"dr_{name}"] = v.tolist() if v.ndim else (int(v) if v.dtype.kind in "iu" else float(v))
    return out



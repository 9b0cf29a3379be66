"""CTBR controller, airmode mixer, air drag and action decoding: pure functions.

Each function has one form, written on components (see :mod:`quad_envs.task.xp`): it takes
and returns sequences of numbers (a 1-D array is one) or of batch arrays, which the CPU env
evaluates on Python floats (namespace :data:`~quad_envs.task.xp.scalar`) and the MJX env on
JAX arrays (``xp.parts`` and ``xp.as_array`` convert at its boundary). A function that needs
namespace calls takes ``xp`` as a required keyword argument; one that needs only arithmetic
operators takes none. The controller is usable on its own, on arrays with leading batch
dimensions (a real-drone bridge)::

    from quad_envs.task.control import CTBRController
    ctrl = CTBRController.from_model()               # reads the MJCF constants
    thrusts = ctrl.rotor_thrusts(action, ang_vel)    # action in [-1, 1]^4, body rates in rad/s
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from quad_envs.task.config import ControllerConfig, EnvConfig
from quad_envs.task.model import N_ROTORS, QuadState, VehicleParams, default_vehicle, load_model
from quad_envs.task.xp import as_array, clip_each, known_true, namespace, parts

ACTION_SIZE = 4
"""Numbers in an action, in every mode: 3 body rates (or torques) + collective thrust, or the
4 rotor thrusts."""

_INF = float("inf")


def check_action(action, num_envs: int | None = None) -> np.ndarray:
    """The action as a float64 array of shape (4,) (a batch of ``num_envs``: (num_envs, 4)), or
    a ValueError saying what was expected: real numbers, a list or an array of an integer or
    float dtype; bool, complex, strings and objects are refused, never converted."""
    shape = (ACTION_SIZE,) if num_envs is None else (num_envs, ACTION_SIZE)
    a = np.asarray(action)
    if a.shape != shape or a.dtype.kind not in "fiu":
        what = f"{ACTION_SIZE} real numbers" if num_envs is None else f"{num_envs} x {ACTION_SIZE} real numbers"
        raise ValueError(f"action must be {what}, shape {shape}; got shape {a.shape} of dtype {a.dtype}")
    return a.astype(np.float64)


def sanitize_action(action, *, xp):
    """The 4 action components clipped to [-1, 1]; NaN becomes 0 (the action-space centre),
    +-inf become +-1.

    Returns (clean components as a list, whether any entry was non-finite).
    """
    a0, a1, a2, a3 = action
    # |a| < inf is False for NaN and +-inf: a finiteness test without a call per entry.
    all_finite = (abs(a0) < _INF) & (abs(a1) < _INF) & (abs(a2) < _INF) & (abs(a3) < _INF)
    if not known_true(all_finite):
        action = [xp.where(a == a, a, 0.0) for a in action]  # NaN (a != a) -> 0
    return clip_each(action, -1.0, 1.0, xp=xp), xp.logical_not(all_finite)


def quat_to_rotmat(quat):
    """w x y z unit quaternion components -> the rows of the body-to-world rotation
    (``xp.as_array`` makes the (..., 3, 3) matrix)."""
    w, x, y, z = quat
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def body_z_up(quat):
    """World-z component of the body z axis (1 when level): the rotation's entry (2, 2)."""
    return 1 - 2 * (quat[1] * quat[1] + quat[2] * quat[2])


def yaw_squared(quat):
    """4 q_z^2: about the yaw angle^2 (rad^2) near level (the reward terms' ``yaw``)."""
    return 4.0 * quat[3] * quat[3]


def rate_control(rate_des, ang_vel, inertia, kp, gyro_coeff):
    """Proportional + feedback-linearising rate loop: tau = J Kp (w_des - w) + w x (J w).

    ``gyro_coeff`` is :attr:`VehicleParams.gyro_coeff`, the cross product for a diagonal J.
    """
    wx, wy, wz = ang_vel
    (jx, jy, jz), (kx, ky, kz), (gx, gy, gz) = inertia, kp, gyro_coeff
    return [
        jx * kx * (rate_des[0] - wx) + gx * wy * wz,
        jy * ky * (rate_des[1] - wy) + gy * wz * wx,
        jz * kz * (rate_des[2] - wz) + gz * wx * wy,
    ]


def _floats(v):
    return [float(x) for x in v]


def mix_airmode(torque, thrust, mixer_inv, f_max, *, xp):
    """Rotor thrusts f for a body wrench: solve the mixer, f = M^-1 [torque, thrust], then
    PX4-airmode saturation into [0, f_max].

    ``mixer_inv`` is 4 rows of 4 numbers. If the smallest rotor thrust is negative, all four
    shift up by it; if the largest then exceeds f_max, all shift down by the excess; finally
    each is clipped to [0, f_max].
    """
    # Written out per rotor (this runs at every physics substep; a loop costs Python calls).
    tx, ty, tz = torque
    m0, m1, m2, m3 = mixer_inv
    f0 = m0[0] * tx + m0[1] * ty + m0[2] * tz + m0[3] * thrust  # f_i = row i of M^-1 . [torque, thrust]
    f1 = m1[0] * tx + m1[1] * ty + m1[2] * tz + m1[3] * thrust
    f2 = m2[0] * tx + m2[1] * ty + m2[2] * tz + m2[3] * thrust
    f3 = m3[0] * tx + m3[1] * ty + m3[2] * tz + m3[3] * thrust
    minimum, maximum, clip = xp.minimum, xp.maximum, xp.clip
    low = minimum(minimum(minimum(f0, f1), minimum(f2, f3)), 0.0)  # min(min_i f_i, 0)
    f0, f1, f2, f3 = f0 - low, f1 - low, f2 - low, f3 - low
    excess = maximum(maximum(maximum(f0, f1), maximum(f2, f3)) - f_max, 0.0)  # max(max_i f_i - f_max, 0)
    return [clip(f0 - excess, 0.0, f_max), clip(f1 - excess, 0.0, f_max), clip(f2 - excess, 0.0, f_max),
            clip(f3 - excess, 0.0, f_max)]


def drag_force(vel, k):
    """Quadratic air drag per axis: f = -k sign(v) v^2 = -k v |v|."""
    vx, vy, vz = vel
    return [-k * vx * abs(vx), -k * vy * abs(vy), -k * vz * abs(vz)]


@dataclass(frozen=True)
class CTBRController:
    """The CTBR layer on its own: action in [-1, 1]^4 -> rotor thrusts (N)."""

    vehicle: VehicleParams
    config: ControllerConfig = ControllerConfig()

    @classmethod
    def from_model(cls, model=None, config: ControllerConfig | None = None) -> "CTBRController":
        return cls(VehicleParams.from_model(model or load_model()), config or ControllerConfig())

    def __post_init__(self):
        # Constants as Python floats: exact for float64, weakly typed (float32) under JAX.
        v = self.vehicle
        consts = {
            "_kp": _floats(self.config.kp),
            "_gyro": _floats(v.gyro_coeff),
            "_max_rate": _floats(self.config.max_body_rate),
            "_inertia": _floats(v.inertia),
            "_mixer_inv": [_floats(row) for row in v.mixer_inv],
            "_f_max": float(v.f_max),
            "_half_max_total": 0.5 * float(v.max_total_thrust),
        }
        for name, value in consts.items():
            object.__setattr__(self, name, value)

    def command(self, action):
        """[-1, 1]^4 components -> (desired body rates rad/s, collective thrust N)."""
        rx, ry, rz = self._max_rate
        return [action[0] * rx, action[1] * ry, action[2] * rz], (action[3] + 1.0) * self._half_max_total

    def thrusts_for(self, rate_des, thrust, ang_vel, *, xp):
        """Rotor thrusts for a (rate, thrust) command at the current body rates (components)."""
        torque = rate_control(rate_des, ang_vel, self._inertia, self._kp, self._gyro)
        return mix_airmode(torque, thrust, self._mixer_inv, self._f_max, xp=xp)

    def rotor_thrusts(self, action, ang_vel):
        """For outside callers on arrays: (..., 4) action in [-1, 1] and (..., 3) body rates
        (rad/s) -> (..., 4) rotor thrusts (N); the namespace is taken from the inputs."""
        xp = namespace(action, ang_vel)
        rate_des, thrust = self.command(parts(xp.asarray(action)))
        return as_array(self.thrusts_for(rate_des, thrust, parts(xp.asarray(ang_vel)), xp=xp), xp=xp)

    def hover_action(self) -> np.ndarray:
        """The action that commands zero rates and the thrust equal to the weight."""
        a_thrust = self.vehicle.hover_thrust / self.vehicle.max_total_thrust * 2.0 - 1.0
        return np.array([0.0, 0.0, 0.0, a_thrust])


def body_wrench_limits(config: EnvConfig, vehicle: VehicleParams) -> tuple[float, float]:
    """The ``body_torque`` mode's (torque N m, thrust N) at an action of 1: the config's limits,
    given for the default vehicle (the reference code's Crazyflie), times the vehicle's mean
    principal inertia and mass over the default's (exactly the config's on the default)."""
    ref = default_vehicle()
    tau, thrust = float(config.controller.body_torque_limit), float(config.controller.body_thrust_limit)
    j_ratio = float(np.mean(vehicle.inertia)) / float(np.mean(ref.inertia))
    m_ratio = float(vehicle.mass) / float(ref.mass)
    return (tau if j_ratio == 1.0 else tau * j_ratio), (thrust if m_ratio == 1.0 else thrust * m_ratio)


class Actuation(NamedTuple):
    """An action mode on components, in two stages (see :func:`make_actuation`)."""

    decode: Callable  # (action) -> command: what the action asks, fixed over a policy step
    apply: Callable  # (command, state, *, xp) -> (ctrl, xfrc): the inputs of one physics substep


def make_actuation(config: EnvConfig, vehicle: VehicleParams) -> Actuation:
    """Build, once, the chosen action mode on components: ``decode(action)`` turns the action
    (4, already sanitised) into its command once per policy step; ``apply(command, state, *,
    xp) -> (ctrl, xfrc)`` runs at every physics substep, the fields of ``state`` sequences of
    numbers or batch arrays. ``ctrl`` is a list of the 4 rotor thrusts, ``xfrc`` a list of the 6
    entries of the body's whole world wrench [force, torque]. Drag is added in every mode.
    """
    controller = CTBRController(vehicle, config.controller)
    k_drag = float(config.task.drag_coefficient)
    half_f_max = 0.5 * float(vehicle.f_max)
    inertia, kp, gyro, mixer_inv, f_max = (controller._inertia, controller._kp, controller._gyro,
                                           controller._mixer_inv, controller._f_max)
    # Commands are finite (the action is sanitised) and >= 0 where multiplied by 0.0 below: a zero
    # of the command's type and shape in every namespace, without a call.

    if config.action_mode == "ctbr":
        decode = controller.command

        def apply(command, state: QuadState, *, xp):
            rate_des, thrust = command
            torque = rate_control(rate_des, state.ang_vel, inertia, kp, gyro)
            zero = thrust * 0.0
            return (mix_airmode(torque, thrust, mixer_inv, f_max, xp=xp),
                    [*drag_force(state.vel, k_drag), zero, zero, zero])

    elif config.action_mode == "rotor_thrust":

        def decode(action):
            return [(a + 1.0) * half_f_max for a in action]

        def apply(ctrl, state: QuadState, *, xp):
            zero = ctrl[0] * 0.0
            return ctrl, [*drag_force(state.vel, k_drag), zero, zero, zero]

    else:  # body_torque: the reference code's direct body wrench, bypassing the rotors
        tau_lim, thrust_lim = body_wrench_limits(config, vehicle)
        half_thrust_lim = 0.5 * thrust_lim

        def decode(action):
            return action[0] * tau_lim, action[1] * tau_lim, action[2] * tau_lim, (action[3] + 1.0) * half_thrust_lim

        def apply(command, state: QuadState, *, xp):
            tx, ty, tz, thrust = command
            rot = quat_to_rotmat(state.quat)
            drag = drag_force(state.vel, k_drag)
            force = [row[2] * thrust + f for row, f in zip(rot, drag)]  # thrust along body z, plus drag
            torque = [row[0] * tx + row[1] * ty + row[2] * tz for row in rot]  # R tau_body
            zero = thrust * 0.0
            return [zero] * N_ROTORS, force + torque

    return Actuation(decode, apply)


"""CTBR controller, airmode mixer, air drag and action decoding: pure functions.

The ``xp`` convention of the task layer (here and in :mod:`quad_envs.task.tracking`): a
function that needs array-namespace calls takes ``xp`` (numpy or ``jax.numpy``) as a required
keyword argument; one that needs only arithmetic operators takes none. Every function accepts
leading batch dimensions, so the CPU env, the MJX env and outside users (a real-drone bridge)
call the same code. The controller is usable on its own::

    from quad_envs.task.control import CTBRController
    ctrl = CTBRController.from_model()               # reads the MJCF constants
    thrusts = ctrl.rotor_thrusts(action, ang_vel)    # action in [-1, 1]^4, body rates in rad/s
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from quad_envs.task.config import ControllerConfig, EnvConfig
from quad_envs.task.model import N_ROTORS, QuadState, VehicleParams
from quad_envs.task.xp import namespace

ACTION_SIZE = 4
"""Numbers in an action, in every mode: 3 body rates (or torques) + collective thrust, or the
4 rotor thrusts."""


def sanitize_action(action, *, xp):
    """Clip to [-1, 1]; NaN becomes 0 (the action-space centre), +-inf become +-1.

    Returns (clean action, whether any entry was non-finite).
    """
    action = xp.asarray(action)
    nonfinite = xp.logical_not(xp.isfinite(action)).any(axis=-1)
    clean = xp.minimum(xp.maximum(xp.where(action == action, action, 0.0), -1.0), 1.0)
    return clean, nonfinite


def quat_to_rotmat(quat, *, xp):
    """(..., 4) w x y z unit quaternion -> (..., 3, 3) body-to-world rotation."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def body_z_up(quat):
    """World-z component of the body z axis (1 when level)."""
    x, y = quat[..., 1], quat[..., 2]
    return 1 - 2 * (x * x + y * y)


_ROLL1 = np.array([1, 2, 0])
_ROLL2 = np.array([2, 0, 1])


def rate_control(rate_des, ang_vel, inertia, kp, gyro_coeff):
    """Proportional + feedback-linearising rate loop: tau = J Kp (w_des - w) + w x (J w).

    ``gyro_coeff`` is :attr:`VehicleParams.gyro_coeff`, the cross product for a diagonal J.
    """
    return inertia * kp * (rate_des - ang_vel) + gyro_coeff * ang_vel[..., _ROLL1] * ang_vel[..., _ROLL2]


def mix_airmode(torque, thrust, mixer_inv, f_max, *, xp):
    """Solve mixer f = [torque, thrust], then PX4-airmode saturation into [0, f_max].

    If the smallest rotor thrust is negative, all four shift up by it; if the largest then
    exceeds f_max, all shift down by the excess; finally each is clipped to [0, f_max].
    """
    f = torque @ mixer_inv[:, :3].T + thrust[..., None] * mixer_inv[:, 3]
    f = f - xp.minimum(f.min(axis=-1, keepdims=True), 0.0)
    f = f - xp.maximum(f.max(axis=-1, keepdims=True) - f_max, 0.0)
    return xp.minimum(xp.maximum(f, 0.0), f_max)


def drag_force(vel, k):
    """Quadratic air drag per axis: f = -k sign(v) v^2."""
    return -k * vel * abs(vel)


class SubstepInputs(NamedTuple):
    """What one physics substep applies: the runtimes copy these into MjData / mjx.Data."""

    ctrl: object  # (..., 4) rotor thrusts for the actuators
    xfrc: object  # (..., 6) world-frame [force, torque] on the body (drag, body wrench): xfrc_applied


@dataclass(frozen=True)
class CTBRController:
    """The CTBR layer on its own: action in [-1, 1]^4 -> rotor thrusts (N)."""

    vehicle: VehicleParams
    config: ControllerConfig = ControllerConfig()

    @classmethod
    def from_model(cls, model=None, config: ControllerConfig | None = None) -> "CTBRController":
        from quad_envs.task.model import load_model

        return cls(VehicleParams.from_model(model or load_model()), config or ControllerConfig())

    def command(self, action):
        """[-1, 1]^4 -> (desired body rates rad/s, collective thrust N)."""
        rate_des = action[..., :3] * self._max_rate
        thrust = (action[..., 3] + 1.0) * 0.5 * self.vehicle.max_total_thrust
        return rate_des, thrust

    def __post_init__(self):
        object.__setattr__(self, "_kp", np.asarray(self.config.kp, dtype=float))
        object.__setattr__(self, "_gyro", self.vehicle.gyro_coeff)
        object.__setattr__(self, "_max_rate", np.asarray(self.config.max_body_rate, dtype=float))

    def thrusts_for(self, rate_des, thrust, ang_vel, *, xp):
        """Rotor thrusts for a (rate, thrust) command at the current body rates."""
        v = self.vehicle
        torque = rate_control(rate_des, ang_vel, v.inertia, self._kp, self._gyro)
        return mix_airmode(torque, thrust, v.mixer_inv, v.f_max, xp=xp)

    def rotor_thrusts(self, action, ang_vel):
        """Convenience for outside callers: the namespace is taken from the inputs."""
        xp = namespace(action, ang_vel)
        rate_des, thrust = self.command(xp.asarray(action))
        return self.thrusts_for(rate_des, thrust, xp.asarray(ang_vel), xp=xp)

    def hover_action(self) -> np.ndarray:
        """The action that commands zero rates and the thrust equal to the weight."""
        a_thrust = self.vehicle.hover_thrust / self.vehicle.max_total_thrust * 2.0 - 1.0
        return np.array([0.0, 0.0, 0.0, a_thrust])


def make_actuation(config: EnvConfig, vehicle: VehicleParams) -> Callable:
    """Build, once, the function (action, state) -> SubstepInputs of the chosen action mode.

    The returned ``actuate(action, state, *, xp)`` runs at every physics substep; ``action`` is
    already sanitised. Drag is added in every mode; the result's ``xfrc`` is the body's whole
    world wrench, so the runtimes copy it as is.
    """
    controller = CTBRController(vehicle, config.controller)
    k_drag = config.task.drag_coefficient
    f_max = vehicle.f_max

    def with_drag(ctrl, state, xp, force=None, torque=None):
        drag = drag_force(state.vel, k_drag)
        force = drag if force is None else force + drag
        torque = xp.zeros_like(force) if torque is None else torque
        return SubstepInputs(ctrl, xp.concatenate([force, torque], axis=-1))

    if config.action_mode == "ctbr":

        def actuate(action, state: QuadState, *, xp):
            rate_des, thrust = controller.command(action)
            return with_drag(controller.thrusts_for(rate_des, thrust, state.ang_vel, xp=xp), state, xp)

    elif config.action_mode == "rotor_thrust":

        def actuate(action, state: QuadState, *, xp):
            return with_drag((action + 1.0) * 0.5 * f_max, state, xp)

    else:  # body_torque: the reference code's direct body wrench, bypassing the rotors
        tau_lim = config.controller.body_torque_limit
        thrust_lim = config.controller.body_thrust_limit

        def actuate(action, state: QuadState, *, xp):
            rot = quat_to_rotmat(state.quat, xp=xp)
            torque_body = action[..., :3] * tau_lim
            thrust = (action[..., 3] + 1.0) * 0.5 * thrust_lim
            force = rot[..., :, 2] * thrust[..., None]
            torque = (rot @ torque_body[..., None])[..., 0]
            ctrl = xp.zeros(action.shape[:-1] + (N_ROTORS,), dtype=action.dtype)
            return with_drag(ctrl, state, xp, force, torque)

    return actuate

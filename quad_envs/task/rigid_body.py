"""A hand-written rigid-body step of the same quadrotor dynamics MuJoCo integrates.

The MJX env runs it with ``physics="rigid_body"`` in place of ``mjx.step`` (the throughput
ceiling its benchmark compares against); the tests use it as an independent check of the
physics MuJoCo integrates.
Semi-implicit Euler as MuJoCo's Euler integrator: velocities first, then positions with the
new velocities; the quaternion turns by the body-frame angular velocity.
"""

from __future__ import annotations

from quad_envs.task.control import quat_to_rotmat
from quad_envs.task.model import VehicleParams
from quad_envs.task.xp import as_array, parts


def quat_mul(a, b, xp):
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def integrate_quat(quat, ang_vel_body, dt, xp):
    """quat * exp(w dt / 2), as mju_quatIntegrate."""
    angle = xp.sqrt((ang_vel_body * ang_vel_body).sum(-1, keepdims=True)) * dt
    axis = ang_vel_body / xp.maximum(xp.sqrt((ang_vel_body * ang_vel_body).sum(-1, keepdims=True)), 1e-12)
    dq = xp.concatenate([xp.cos(angle / 2), axis * xp.sin(angle / 2)], axis=-1)
    q = quat_mul(quat, dq, xp)
    return q / xp.sqrt((q * q).sum(-1, keepdims=True))


def rigid_body_step(qpos, qvel, ctrl, xfrc, vehicle: VehicleParams, dt: float, *, xp):
    """One Euler step of the free body under rotor thrusts ``ctrl`` and a world wrench
    ``xfrc`` = [force, torque] (6,), as MuJoCo's ``xfrc_applied``."""
    pos, quat, vel, w = qpos[..., 0:3], qpos[..., 3:7], qvel[..., 0:3], qvel[..., 3:6]
    rot = as_array(quat_to_rotmat(parts(quat)), xp=xp)
    body_wrench = ctrl @ vehicle.mixer.T  # [tau_x, tau_y, tau_z, thrust] in the body frame
    force, torque = xfrc[..., :3], xfrc[..., 3:]
    f_world = rot[..., :, 2] * body_wrench[..., 3:4] + force
    f_world = f_world + xp.asarray([0.0, 0.0, -vehicle.gravity]) * vehicle.mass
    tau_body = body_wrench[..., :3] + (xp.swapaxes(rot, -1, -2) @ torque[..., None])[..., 0]
    jw = vehicle.inertia * w
    w_cross_jw = xp.stack(
        [w[..., 1] * jw[..., 2] - w[..., 2] * jw[..., 1],
         w[..., 2] * jw[..., 0] - w[..., 0] * jw[..., 2],
         w[..., 0] * jw[..., 1] - w[..., 1] * jw[..., 0]],
        axis=-1,
    )
    w_new = w + dt * (tau_body - w_cross_jw) / vehicle.inertia
    vel_new = vel + dt * f_world / vehicle.mass
    pos_new = pos + dt * vel_new
    quat_new = integrate_quat(quat, w_new, dt, xp)
    return xp.concatenate([pos_new, quat_new], axis=-1), xp.concatenate([vel_new, w_new], axis=-1)

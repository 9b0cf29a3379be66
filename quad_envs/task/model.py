"""The MJCF quadrotor: loading it, the constants read from it, and the named state.

This is the one place that knows the qpos / qvel layout of the free joint:
qpos = [position (3, world), quaternion (4, w x y z)], qvel = [velocity (3, world),
angular velocity (3, body frame)].
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from quad_envs._resources import data_file

MODEL_FILE = "quadrotor.xml"
BODY_NAME = "quadrotor"
ROTOR_NAMES = ("rotor0", "rotor1", "rotor2", "rotor3")
N_ROTORS = len(ROTOR_NAMES)


def model_path() -> Path:
    return data_file("quad_envs.assets", "assets", MODEL_FILE)


def load_model(sim_dt: float | None = None) -> mujoco.MjModel:
    """A fresh compiled MjModel of the quadrotor; ``sim_dt`` overrides the physics step."""
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    if sim_dt is not None:
        if not (np.isfinite(sim_dt) and sim_dt > 0):
            raise ValueError(f"sim_dt must be a positive number, got {sim_dt}")
        model.opt.timestep = float(sim_dt)
    return model


class QuadState(NamedTuple):
    """Rigid-body state, numpy or JAX arrays with optional leading batch dims."""

    pos: object  # (..., 3) world position of the centre of mass
    quat: object  # (..., 4) orientation, MuJoCo order w, x, y, z
    vel: object  # (..., 3) world-frame linear velocity
    ang_vel: object  # (..., 3) body-frame angular velocity


_new_tuple = tuple.__new__


def state_from_qpos_qvel(qpos, qvel) -> QuadState:
    """Named fields of qpos / qvel: arrays (leading batch dims allowed) or flat lists."""
    if type(qpos) is list:  # one CPU env: tuple.__new__ skips the NamedTuple's Python-level __new__
        return _new_tuple(QuadState, (qpos[0:3], qpos[3:7], qvel[0:3], qvel[3:6]))
    return QuadState(qpos[..., 0:3], qpos[..., 3:7], qvel[..., 0:3], qvel[..., 3:6])


def qpos_qvel_from_state(state: QuadState, *, xp):
    return (
        xp.concatenate([state.pos, state.quat], axis=-1),
        xp.concatenate([state.vel, state.ang_vel], axis=-1),
    )


@dataclass(frozen=True)
class VehicleParams:
    """Constants the controller needs, read once from the compiled model."""

    mass: float
    inertia: np.ndarray  # (3,) principal moments, body frame
    gravity: float  # magnitude, along -z
    rotor_xy: np.ndarray  # (4, 2) rotor positions in the body frame
    f_max: float  # thrust limit of one rotor (N)
    mixer: np.ndarray  # (4, 4) rotor thrusts -> [tau_x, tau_y, tau_z, thrust]
    mixer_inv: np.ndarray  # (4, 4)
    body_id: int
    sim_dt: float

    @property
    def arm(self) -> float:
        return float(np.mean(np.abs(self.rotor_xy)))

    @property
    def max_total_thrust(self) -> float:
        """All rotors at their limit (N)."""
        return N_ROTORS * self.f_max

    @property
    def hover_thrust(self) -> float:
        return self.mass * self.gravity

    @property
    def gyro_coeff(self) -> np.ndarray:
        """w x (J w) = gyro_coeff * (w_y w_z, w_z w_x, w_x w_y) for a diagonal J."""
        jx, jy, jz = self.inertia
        return np.array([jz - jy, jx - jz, jy - jx])

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "VehicleParams":
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
        if body_id < 0:
            raise ValueError(f"model has no body named {BODY_NAME!r}")
        if not np.allclose(np.abs(model.body_iquat[body_id]), [1, 0, 0, 0]):
            raise ValueError("the rate controller assumes the body's principal axes are its frame axes")
        rotor_xy, yaw, fmax = [], [], []
        for name in ROTOR_NAMES:
            act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if act < 0:
                raise ValueError(f"model has no actuator named {name!r}")
            site = model.actuator_trnid[act, 0]
            if model.site_bodyid[site] != body_id:
                raise ValueError(f"actuator {name} does not act on body {BODY_NAME}")
            gear = model.actuator_gear[act]
            if not np.isclose(gear[2], 1.0) or np.any(gear[[0, 1, 3, 4]] != 0):
                raise ValueError(f"actuator {name} must push along site z with gear 0 0 1 0 0 c")
            rotor_xy.append(model.site_pos[site, :2] - model.body_ipos[body_id, :2])
            yaw.append(gear[5])
            fmax.append(model.actuator_ctrlrange[act, 1])
        if not np.allclose(fmax, fmax[0]):
            raise ValueError("all rotors must share one thrust limit")
        rotor_xy = np.array(rotor_xy)
        yaw = np.array(yaw)
        mixer = np.stack([rotor_xy[:, 1], -rotor_xy[:, 0], yaw, np.ones(N_ROTORS)])
        return cls(
            mass=float(model.body_subtreemass[body_id]),
            inertia=np.array(model.body_inertia[body_id]),
            gravity=float(-model.opt.gravity[2]),
            rotor_xy=rotor_xy,
            f_max=float(fmax[0]),
            mixer=mixer,
            mixer_inv=np.linalg.inv(mixer),
            body_id=int(body_id),
            sim_dt=float(model.opt.timestep),
        )

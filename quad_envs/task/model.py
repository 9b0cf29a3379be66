"""The MJCF quadrotor: loading it, the constants read from it, and the named state.

This is the one place that knows the qpos / qvel layout of the free joint:
qpos = [position (3, world), quaternion (4, w x y z)], qvel = [velocity (3, world),
angular velocity (3, body frame)].

Vehicles: ``vehicle`` is a built-in name (:data:`VEHICLES`: ``"crazyflie"``, the default,
``"hummingbird"``, ``"racer"``) or the path of a user's MJCF. Every model is checked against
the convention of docs/env.md ("Vehicles") when it is loaded (:func:`VehicleParams.from_model`):
a model that breaks it gets a :class:`VehicleModelError`, one line naming the file and the fault.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from quad_envs._files import sha256_file
from quad_envs._resources import data_file

MODEL_FILE = "quadrotor.xml"
BODY_NAME = "quadrotor"
ROTOR_NAMES = ("rotor0", "rotor1", "rotor2", "rotor3")
N_ROTORS = len(ROTOR_NAMES)
DEFAULT_VEHICLE = "crazyflie"
VEHICLES = {"crazyflie": MODEL_FILE, "hummingbird": "hummingbird.xml", "racer": "racer.xml"}
"""Built-in vehicles -> their MJCF in ``assets/`` (each cites the sources of its constants)."""
ROTOR_QUADRANTS = ((1, 1), (1, -1), (-1, -1), (-1, 1))
"""Signs of (x, y) of rotor0..rotor3 in the body frame, the X layout: rotor0 front-left (+x +y),
rotor1 front-right (+x -y), rotor2 back-right (-x -y), rotor3 back-left (-x +y)."""


class VehicleModelError(ValueError):
    """A vehicle MJCF that cannot be loaded or breaks the convention (one line: file and fault)."""


def model_path(vehicle: str = DEFAULT_VEHICLE) -> Path:
    """The MJCF file of ``vehicle``: a built-in name (:data:`VEHICLES`) or a path to a user's MJCF."""
    if not isinstance(vehicle, (str, Path)) or not str(vehicle):
        raise VehicleModelError(f"vehicle must be one of {sorted(VEHICLES)} or the path of an MJCF .xml file, "
                                f"got {vehicle!r}")
    if str(vehicle) in VEHICLES:
        return data_file("quad_envs.assets", "assets", VEHICLES[str(vehicle)])
    path = Path(vehicle).expanduser()
    if path.suffix.lower() != ".xml":
        raise VehicleModelError(f"unknown vehicle {str(vehicle)!r}: expected one of {', '.join(sorted(VEHICLES))} "
                                "or the path of an MJCF .xml file")
    if not path.is_file():
        raise VehicleModelError(f"{path}: vehicle MJCF file not found")
    return path


def vehicle_name(vehicle: str = DEFAULT_VEHICLE) -> str:
    """How results and policy files name a vehicle: the built-in name, or the MJCF's path as given."""
    return str(vehicle)


def vehicle_record(vehicle: str = DEFAULT_VEHICLE) -> dict:
    """``{"name", "sha256"}`` of a vehicle: its name and the SHA-256 of its MJCF file (equal
    digests mean the same vehicle, whatever the path)."""
    return {"name": vehicle_name(vehicle), "sha256": sha256_file(model_path(vehicle))}


def load_model(sim_dt: float | None = None, vehicle: str = DEFAULT_VEHICLE) -> mujoco.MjModel:
    """A fresh compiled MjModel of ``vehicle`` (a built-in name or an MJCF path), checked against
    the convention (:meth:`VehicleParams.from_model`); ``sim_dt`` overrides the physics step."""
    path = model_path(vehicle)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's parse / compile errors
        raise VehicleModelError(f"{path}: not a loadable MJCF ({' '.join(str(exc).split())})") from None
    VehicleParams.from_model(model, source=str(path))
    if sim_dt is not None:
        if not (np.isfinite(sim_dt) and sim_dt > 0):
            raise ValueError(f"sim_dt must be a positive number, got {sim_dt}")
        model.opt.timestep = float(sim_dt)
    return model


@functools.lru_cache(maxsize=None)
def default_vehicle() -> "VehicleParams":
    """The default vehicle's constants: the reference that vehicle-scaled defaults are given for
    (domain randomisation's forces, the body_torque mode's limits, the baseline's attitude loop)."""
    return VehicleParams.from_model(load_model())


class QuadState(NamedTuple):
    """Rigid-body state, numpy or JAX arrays with optional leading batch dims."""

    pos: object  # (..., 3) world position of the centre of mass
    quat: object  # (..., 4) orientation, MuJoCo order w, x, y, z
    vel: object  # (..., 3) world-frame linear velocity
    ang_vel: object  # (..., 3) body-frame angular velocity


def state_from_qpos_qvel(qpos, qvel) -> QuadState:
    """Named fields of qpos / qvel: arrays (leading batch dims allowed) or flat lists."""
    if type(qpos) is list:  # one CPU env
        return QuadState(qpos[0:3], qpos[3:7], qvel[0:3], qvel[3:6])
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

    @property
    def thrust_to_weight(self) -> float:
        return self.max_total_thrust / self.hover_thrust

    @property
    def max_sideways_accel(self) -> float:
        """Largest horizontal acceleration at constant height, all rotors at their limit (m/s^2)."""
        a_thrust = self.max_total_thrust / self.mass
        return float(np.sqrt(max(a_thrust**2 - self.gravity**2, 0.0)))

    @property
    def max_angular_accel(self) -> np.ndarray:
        """(3,) largest roll, pitch and yaw angular acceleration (rad/s^2) the rotors give about
        hover while keeping the collective thrust at the weight."""
        f_hover = self.hover_thrust
        # Torque per axis with two rotors sharing the weight and two at zero (roll, pitch), or
        # the weight on one spin direction (yaw).
        tau = np.array([np.mean(np.abs(self.rotor_xy[:, 1])), np.mean(np.abs(self.rotor_xy[:, 0])),
                        np.mean(np.abs(self.mixer[2]))]) * min(f_hover, 2 * self.f_max)
        return tau / self.inertia

    @classmethod
    def from_model(cls, model: mujoco.MjModel, source: str | None = None) -> "VehicleParams":
        """The constants of a model that follows the convention of docs/env.md ("Vehicles"), else
        a :class:`VehicleModelError` naming ``source`` (the file) and the first fault found."""
        where = source or "vehicle model"

        def fail(problem: str):
            raise VehicleModelError(f"{where}: {problem}")

        if model.nbody != 2:
            fail(f"needs exactly one body (named {BODY_NAME!r}) besides the world, found {model.nbody - 1}")
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
        if body_id < 0:
            fail(f"has no body named {BODY_NAME!r}")
        if model.njnt != 1 or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_bodyid[0] != body_id:
            fail(f"body {BODY_NAME!r} needs one <freejoint/> and the model no other joint (found {model.njnt} joints)")
        if not np.allclose(np.abs(model.body_iquat[body_id]), [1, 0, 0, 0]):
            fail("the body's principal axes must be its frame axes (use <inertial diaginertia=...> without a quat)")
        if not np.allclose(model.body_ipos[body_id], 0.0, atol=1e-9):
            fail(f"the centre of mass must be at the body's origin, got inertial pos {model.body_ipos[body_id].tolist()}")
        mass, inertia = float(model.body_subtreemass[body_id]), np.array(model.body_inertia[body_id])
        if not (mass > 0 and np.all(inertia > 0)):
            fail(f"mass and inertia must be positive, got mass {mass} and diaginertia {inertia.tolist()}")
        gravity = np.array(model.opt.gravity)
        if not (gravity[2] < 0 and np.allclose(gravity[:2], 0.0)):
            fail(f"gravity must point along -z, got {gravity.tolist()}")
        if model.nu != N_ROTORS:
            fail(f"needs exactly {N_ROTORS} actuators {', '.join(ROTOR_NAMES)}, found {model.nu}")
        rotor_xy, yaw, fmax = [], [], []
        for name, (sx, sy) in zip(ROTOR_NAMES, ROTOR_QUADRANTS):
            act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if act < 0:
                fail(f"has no actuator named {name!r} (the four rotors are {', '.join(ROTOR_NAMES)})")
            if model.actuator_trntype[act] != mujoco.mjtTrn.mjTRN_SITE:
                fail(f"actuator {name} must act on a site (<motor site=...>)")
            site = model.actuator_trnid[act, 0]
            if model.site_bodyid[site] != body_id:
                fail(f"actuator {name}'s site is not on body {BODY_NAME!r}")
            if not np.allclose(np.abs(model.site_quat[site]), [1, 0, 0, 0]):
                fail(f"actuator {name}'s site must not be rotated (thrust along body z)")
            if (model.actuator_dyntype[act] != mujoco.mjtDyn.mjDYN_NONE
                    or model.actuator_gaintype[act] != mujoco.mjtGain.mjGAIN_FIXED
                    or model.actuator_biastype[act] != mujoco.mjtBias.mjBIAS_NONE
                    or not np.isclose(model.actuator_gainprm[act, 0], 1.0)):
                fail(f"actuator {name} must be a plain <motor> (no dynamics, gain 1, no bias)")
            gear = model.actuator_gear[act]
            if not np.isclose(gear[2], 1.0) or np.any(gear[[0, 1, 3, 4]] != 0):
                fail(f"actuator {name} must push along site z with gear \"0 0 1 0 0 c\", got {gear.tolist()}")
            lo, hi = model.actuator_ctrlrange[act]
            if not model.actuator_ctrllimited[act] or lo != 0 or not hi > 0:
                fail(f"actuator {name} needs ctrlrange=\"0 F_MAX\" (N, F_MAX > 0), got "
                     f"{[float(lo), float(hi)] if model.actuator_ctrllimited[act] else 'no ctrlrange'}")
            xy = model.site_pos[site, :2] - model.body_ipos[body_id, :2]
            if not (np.sign(xy[0]) == sx and np.sign(xy[1]) == sy):
                fail(f"actuator {name}'s site at x, y = {xy.round(4).tolist()} breaks the X layout "
                     f"(rotor0 +x+y, rotor1 +x-y, rotor2 -x-y, rotor3 -x+y)")
            rotor_xy.append(xy)
            yaw.append(gear[5])
            fmax.append(hi)
        if not np.allclose(fmax, fmax[0]):
            fail(f"all rotors must share one thrust limit, got {[float(f) for f in fmax]}")
        c = yaw[0]
        if c == 0 or not np.allclose(yaw, [c, -c, c, -c]):
            fail(f"the yaw coefficients gear[5] must alternate c, -c, c, -c with c != 0, got {[float(y) for y in yaw]}")
        rotor_xy = np.array(rotor_xy)
        yaw = np.array(yaw)
        mixer = np.stack([rotor_xy[:, 1], -rotor_xy[:, 0], yaw, np.ones(N_ROTORS)])
        if abs(np.linalg.det(mixer)) < 1e-12:
            fail("the rotor layout gives a singular mixer")
        if not N_ROTORS * fmax[0] > mass * -gravity[2]:
            fail(f"the rotors cannot lift the vehicle: {N_ROTORS} x {fmax[0]:g} N < weight {mass * -gravity[2]:.4g} N")
        return cls(
            mass=mass,
            inertia=inertia,
            gravity=float(-gravity[2]),
            rotor_xy=rotor_xy,
            f_max=float(fmax[0]),
            mixer=mixer,
            mixer_inv=np.linalg.inv(mixer),
            body_id=int(body_id),
            sim_dt=float(model.opt.timestep),
        )

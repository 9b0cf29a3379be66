"""The classical reference controller: a cascaded path-velocity-attitude controller.

:class:`BaselineController` maps an observation to the same CTBR action a learned policy
outputs (body rates and collective thrust in [-1, 1]^4) and reads nothing but the
observation, so it is a fair reference on the benchmark::

    from quad_envs.agents.baseline import BaselineController
    from quad_envs.benchmark import evaluate
    ctrl = BaselineController.from_env_config()      # vehicle constants from the MJCF
    results = evaluate(ctrl, "common")

The cascade, at every policy step:

1. **Path geometry.** The observation holds the next targets ``t1, t2, t3`` relative to the
   drone, not the previous target that the tracking error is measured from. The controller
   remembers it: when the targets advance, the old ``t1`` becomes the previous target, and
   remembered points are shifted by the drone's displacement over the step, which the
   observation gives exactly (the old and new relative position of the same target).
   Which case happened (advance or not) is told by comparing both with the velocity times
   the step; if neither fits (a new episode, or observations from elsewhere) the memory
   resets to the situation at an episode start: the drone is at the previous target.
   :meth:`BaselineController.reset` forgets explicitly; the benchmark calls it per episode.
2. **Reference velocity.** Along the segment, turning through each waypoint like a circle
   tangent to both segments (on a finely sampled arc: the arc's own tangent; at a sharp
   corner of a coarse polyline: a small circle cutting at most ``CORNER_CUT``). The speed
   is ``CRUISE_SPEED``, limited to ``sqrt(A_LAT / kappa)`` in turns, before the turns at
   ``t1`` and ``t2`` by the braking rule ``v <= sqrt(v_turn^2 + 2 A_BRAKE d)`` (with a
   braking feed-forward), and so that the drone could stop by ``t3`` (``A_HORIZON``). If
   the drone passed ``t1`` without reaching it (targets advance only within 5 cm), it
   flies back along the line to it.
3. **Desired acceleration** ``a = K_POS e_perp + K_VEL (v_ref - v) + v_along^2 kappa n + g``:
   ``e_perp`` is the offset from the drone to the segment line previous -> ``t1``, the last
   term the centripetal feed-forward of the turn. Norm limited to ``MAX_ACCEL``, tilt to
   ``MAX_TILT``.
4. **Attitude.** Desired body z = ``a / |a|``, yaw held at 0; the rotation error
   ``e_R = vee(R_d^T R - R^T R_d) / 2`` gives a desired angular acceleration
   ``alpha = -K_ATT e_R - K_RATE_DAMP omega``. The env's rate loop is
   ``tau = J Kp (omega_des - omega) + omega x J omega``, so the rate command producing
   ``alpha`` is ``omega_des = omega + alpha / Kp``. The gains are angular accelerations, so
   they hold for any vehicle whose rotors give what the rate loop may ask,
   ``Kp * 2 max_body_rate`` (100 rad/s^2 by default; the built-in vehicles give 120 to 460,
   ``VehicleParams.max_angular_accel``). A vehicle that gives less gets the loop slowed by
   ``attitude_scale = sqrt(ratio)`` (``K_ATT`` times its square, ``K_RATE_DAMP`` times it: the
   same damping at a bandwidth its rotors can give).
5. **Thrust** ``m a . z_body``. Rates are divided by ``max_body_rate``, thrust mapped to
   [-1, 1] as the CTBR layer expects, and the action clipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_envs.task.config import EnvConfig
from quad_envs.task.control import quat_to_rotmat
from quad_envs.task.observation import ObsLayout

# --------------------------------------------------------------------------- gains
# Speed planning
CRUISE_SPEED = 2.5
"""Reference speed on straight, sparsely sampled stretches (m/s); in practice A_HORIZON and
the turns keep the mean speed at 0.8-1.8 m/s."""
MIN_SPEED = 0.25
"""Reference speed floor at the sharpest turns (m/s); not applied at the last point, which
the drone stops at."""
A_LAT = 3.0
"""Lateral acceleration planned for in turns (m/s^2): turn speed ``sqrt(A_LAT / kappa)``."""
A_BRAKE = 1.5
"""Deceleration planned for before a turn (m/s^2). Low on purpose: only two segments ahead
are visible, and the drone's acceleration lags its command by ~0.1 s."""
CURVATURE_GROWTH = 3.0
"""When the curvature grows from t1 to t2, a turn at t3 sharper by the same ratio (at most
this) is planned for; 0 turns this off."""
A_HORIZON = 2.5
"""If > 0: speed limited so the drone could stop by t3 at this deceleration (m/s^2): with
only three targets visible, densely sampled stretches (often the tight ones) are flown slower."""
BRAKE_FEED_FORWARD = 1.0
"""Weight of the braking feed-forward along the path (0 turns it off)."""
RETURN_GAIN = 2.0
"""Past t1 without reaching it: speed back along the line per metre of overshoot (1/s)..."""
RETURN_SPEED = 0.5
"""...at most this (m/s)."""
# Path / velocity loop
K_POS = 20.0
"""Cross-track gain (1/s^2): acceleration per metre of offset from the segment line."""
K_VEL = 4.0
"""Velocity gain (1/s). With K_POS: cross-track natural frequency 4.5 rad/s, damping 0.45,
well below the attitude loop's 30 rad/s."""
FEED_FORWARD = 1.0
"""Weight of the centripetal feed-forward ``v_along^2 * kappa`` (0 turns it off)."""
MAX_FF_ACCEL = 8.0
"""Cap on the feed-forward (m/s^2); above A_LAT so a drone that enters a turn too fast
still gets the acceleration the turn needs."""
MAX_ACCEL = 12.0
"""Largest commanded acceleration before gravity is added (m/s^2)."""
MAX_TILT = np.radians(45.0)
"""Largest tilt of the commanded thrust from vertical (rad)."""
# Attitude loop
K_ATT = 900.0
"""Roll/pitch stiffness (1/s^2): angular acceleration per radian of rotation error."""
K_ATT_YAW = 50.0
"""Yaw stiffness (1/s^2); yaw is held at 0 and does not matter to the task, so it is soft."""
K_RATE_DAMP = 42.0
"""Angular-rate damping (1/s). With K_ATT: natural frequency 30 rad/s, damping 0.7."""
# Geometry
CORNER_CUT = 0.03
"""How far inside a sharp corner the path may cut (m), below the 5 cm capture radius."""
MEMORY_TOL = 0.01
"""Largest mismatch (m) between the observed and the expected displacement of the targets
over one step for the memory to be kept; above it the memory resets."""
MIN_BODY_Z = 0.3
"""``hold_height``: the body z's vertical component the thrust is divided by is at least this."""
MIN_SEGMENT = 1e-6
"""Segments shorter than this (m) carry no direction."""


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = float(np.linalg.norm(v))
    return (v / n if n > MIN_SEGMENT else np.zeros(3)), n


def _turn_angle(u: np.ndarray, w: np.ndarray) -> float:
    """Angle (rad) between two unit directions; 0 if either is missing."""
    if not u.any() or not w.any():
        return 0.0
    return float(np.arccos(np.clip(u @ w, -1.0, 1.0)))


def _corner(u: np.ndarray, w: np.ndarray, l_u: float, l_w: float) -> tuple[float, float, float]:
    """(curvature, tangent length before, tangent length after) of the vertex between
    segment u (length l_u) and w (l_w): the path turns by the angle over the two tangent
    lengths, so the curvature is angle / (sum of the two).

    A sharp corner is rounded by the circle tangent to both segments that passes CORNER_CUT
    from the vertex (radius ``CORNER_CUT sin(phi) / (1 - sin(phi))``, ``phi`` half the
    interior angle); the turn never spreads over more than half of either segment. A finely
    sampled arc thus keeps its own curvature (about angle / spacing) and a sharp corner of a
    coarse polyline becomes a small circle, flown slowly.
    """
    angle = _turn_angle(u, w)
    if angle < 1e-9:
        return 0.0, 0.0, 0.0
    half = 0.5 * angle
    sin_phi = np.cos(half)
    radius = CORNER_CUT * sin_phi / max(1.0 - sin_phi, 1e-12)
    reach = radius * np.tan(min(half, 0.5 * np.pi - 1e-9))
    t_u, t_w = min(0.5 * l_u, reach), min(0.5 * l_w, reach)
    if t_u + t_w <= MIN_SEGMENT:
        return 0.0, 0.0, 0.0
    return float(angle / (t_u + t_w)), float(t_u), float(t_w)


def _turn_speed2(kappa: float) -> float:
    """Square of the speed planned through a turn of curvature ``kappa`` (1/m)."""
    if kappa <= 0.0:
        return CRUISE_SPEED**2
    return float(np.clip(A_LAT / kappa, MIN_SPEED**2, CRUISE_SPEED**2))


@dataclass
class BaselineController:
    """Observation -> CTBR action. Build with :meth:`from_env_config`.

    Holds a small memory of the targets already passed (see the module docstring); it resets
    itself when the observations jump (a new episode) and on :meth:`reset`.
    """

    mass: float
    gravity: float
    f_max: float
    ctrl_dt: float  # seconds per policy step
    rate_kp: np.ndarray  # (3,) the env's rate-loop gain
    max_body_rate: np.ndarray  # (3,) rad/s at action +-1
    layout: ObsLayout  # the env's observation layout (targets, scales)
    attitude_scale: float = 1.0  # attitude-loop bandwidth factor, < 1 for a vehicle short of torque (module docstring)
    _memory: dict | None = field(default=None, init=False, repr=False)

    @classmethod
    def from_env_config(cls, config: EnvConfig | None = None, model=None) -> "BaselineController":
        """Vehicle constants from the MJCF (``model`` or :func:`quad_envs.task.model.load_model`);
        observation scales, target count, step and rate limits from ``config`` (default
        :class:`EnvConfig`)."""
        from quad_envs.task.model import VehicleParams, load_model

        config = config or EnvConfig()
        if config.action_mode != "ctbr":
            raise ValueError(f"the baseline outputs CTBR actions; config.action_mode is {config.action_mode!r}")
        if config.task.n_targets < 2:
            raise ValueError("the baseline needs at least 2 targets in the observation")
        vehicle = VehicleParams.from_model(model if model is not None else load_model(config.timing.sim_dt, config.vehicle))
        t = config.task
        asked = 2.0 * np.asarray(config.controller.kp[:2], float) * np.asarray(config.controller.max_body_rate[:2], float)
        ratio = float(np.min(vehicle.max_angular_accel[:2] / asked))
        return cls(
            mass=vehicle.mass,
            gravity=vehicle.gravity,
            f_max=vehicle.f_max,
            ctrl_dt=vehicle.sim_dt * config.timing.n_substeps,
            rate_kp=np.asarray(config.controller.kp, dtype=float),
            max_body_rate=np.asarray(config.controller.max_body_rate, dtype=float),
            layout=ObsLayout.from_task(t),
            attitude_scale=min(1.0, float(np.sqrt(ratio))),
        )

    @property
    def n_targets(self) -> int:
        return self.layout.n_targets

    def reset(self) -> None:
        """Forget the remembered targets (call at the start of an episode)."""
        self._memory = None

    # ------------------------------------------------------------------ decoding
    def decode(self, obs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(targets relative to the drone (k, 3) m, unit quaternion w x y z, world velocity
        m/s, body rates rad/s) from an observation (layout: :class:`quad_envs.task.observation.ObsLayout`)."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1)
        if obs.shape != (self.layout.size,):
            raise ValueError(f"baseline expects observations of size {self.layout.size}, got shape {obs.shape}")
        parts = self.layout.decode(obs)
        quat = parts.quat / max(np.linalg.norm(parts.quat), 1e-9)
        return parts.targets, quat, parts.vel, parts.ang_vel

    # ------------------------------------------------------------------ memory
    def _passed_targets(self, rel: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(previous target, the one before it or None), relative to the drone; updates the memory."""
        mem = self._memory
        prev = prevprev = None
        if mem is not None:
            step = 0.5 * (mem["vel"] + vel) * self.ctrl_dt  # the drone's displacement, roughly
            stay = float(np.linalg.norm(mem["rel"][0] - step - rel[0]))
            advance = float(np.linalg.norm(mem["rel"][1] - step - rel[0]))
            if min(stay, advance) <= MEMORY_TOL:
                # The displacement itself is read off the target that stayed put (exact).
                if stay <= advance:
                    step = mem["rel"][0] - rel[0]
                    prev = mem["prev"] - step
                    prevprev = None if mem["prevprev"] is None else mem["prevprev"] - step
                else:
                    step = mem["rel"][1] - rel[0]
                    prev = mem["rel"][0] - step
                    prevprev = mem["prev"] - step
        if prev is None:  # a new episode (or a jump): it starts at the previous target
            prev = np.zeros(3)
        self._memory = {"rel": rel.copy(), "vel": vel.copy(), "prev": prev, "prevprev": prevprev}
        return prev, prevprev

    # ------------------------------------------------------------------ the cascade
    def reference(self, rel: np.ndarray, vel: np.ndarray, prev: np.ndarray, prevprev: np.ndarray | None):
        """(cross-track offset from the drone to the segment line (m), reference velocity
        (m/s), feed-forward acceleration (m/s^2)); all points relative to the drone."""
        zero = np.zeros(3)
        t1 = rel[0]
        t2 = rel[1]
        t3 = rel[2] if len(rel) > 2 else t2
        u_in, l_in = _unit(t1 - prev)
        u12, l12 = _unit(t2 - t1)
        u23, l23 = _unit(t3 - t2)
        if not u_in.any():  # degenerate: fly straight at t1
            u_in, l_in = _unit(t1)
            if not u_in.any():
                return zero, zero, zero
        along = float(t1 @ u_in)  # distance left to t1 along the segment (< 0: passed it)
        e_perp = t1 - along * u_in
        if along < 0.0:  # passed t1 without reaching it: back along the line
            return e_perp, u_in * max(RETURN_GAIN * along, -RETURN_SPEED), zero

        # Direction: the chord, turning through each vertex like a circle tangent to both
        # segments (see _corner): from the bisector at prev into the chord, and from the
        # chord into the bisector at t1. On a finely sampled arc this is its tangent.
        u_pp, l_pp = _unit(prev - prevprev) if prevprev is not None else (np.zeros(3), 0.0)
        kappa_prev, _, t_prev = _corner(u_pp, u_in, l_pp, l_in)  # the turn just behind
        kappa1, t_1, _ = _corner(u_in, u12, l_in, l12)  # the turn ahead, at t1
        kappa2, _, _ = _corner(u12, u23, l12, l23)
        done = min(max(l_in - along, 0.0), l_in)  # distance flown along the segment
        direction, kappa, bend = u_in, 0.0, np.zeros(3)
        if t_prev > 0.0 and done < t_prev:
            w = done / t_prev
            direction, _ = _unit((1.0 - w) * _unit(u_pp + u_in)[0] + w * u_in)
            kappa, bend = kappa_prev, u_in - u_pp
        elif t_1 > 0.0 and along < t_1:
            w = along / t_1
            direction, _ = _unit(w * u_in + (1.0 - w) * _unit(u_in + u12)[0])
            kappa, bend = kappa1, u12 - u_in
        if not direction.any():
            direction = u_in

        # Speed: cruise, limited in the turn and by braking curves v = sqrt(v_end^2 + 2 A d)
        # before the turns at t1 and t2 (and, if the turning grows, at t3) and before the end
        # of what is visible. Each entry: (speed, deceleration its curve assumes).
        limits = [(CRUISE_SPEED, 0.0), (np.sqrt(_turn_speed2(kappa)), 0.0),
                  (np.sqrt(_turn_speed2(kappa1) + 2 * A_BRAKE * along), A_BRAKE)]
        if u12.any():
            limits.append((np.sqrt(_turn_speed2(kappa2) + 2 * A_BRAKE * (along + l12)), A_BRAKE))
            if CURVATURE_GROWTH and kappa1 > 0.0 and kappa2 > kappa1 and u23.any():
                # Turning faster and faster (the tip of sin): expect the next turn sharper still.
                kappa3 = kappa2 * min(kappa2 / kappa1, CURVATURE_GROWTH)
                limits.append((np.sqrt(_turn_speed2(kappa3) + 2 * A_BRAKE * (along + l12 + l23)), A_BRAKE))
        if A_HORIZON:
            limits.append((np.sqrt(2 * A_HORIZON * (along + l12 + l23)), 0.0))
        speed, decel = min(limits)
        if u12.any():  # keep moving through waypoints; only the last one is stopped at
            speed = max(speed, MIN_SPEED)
        v_along = max(float(vel @ direction), 0.0)

        # Feed-forward: centripetal acceleration of the turn at the current speed, and the
        # deceleration of the active braking curve (dv/dt = -A v_along / v along it).
        a_ff = zero
        if FEED_FORWARD and kappa > 0.0:
            inward, _ = _unit(bend - (bend @ direction) * direction)
            a_ff = FEED_FORWARD * min(v_along**2 * kappa, MAX_FF_ACCEL) * inward
        if BRAKE_FEED_FORWARD and decel > 0.0:
            a_ff = a_ff - BRAKE_FEED_FORWARD * decel * min(v_along / max(speed, MIN_SPEED), 2.0) * direction
        return e_perp, speed * direction, a_ff

    def __call__(self, obs) -> np.ndarray:
        rel, quat, vel, ang_vel = self.decode(obs)
        prev, prevprev = self._passed_targets(rel, vel)
        e_perp, v_ref, a_ff = self.reference(rel, vel, prev, prevprev)
        acc = K_POS * e_perp + K_VEL * (v_ref - vel) + a_ff
        return ctbr_action(acc, quat, ang_vel, self)


def ctbr_action(acc, quat, ang_vel, vehicle, max_accel: float = MAX_ACCEL, max_tilt: float = MAX_TILT,
                max_att_decel: float | None = None, hold_height: bool = False) -> np.ndarray:
    """Steps 3-5 of the cascade: a desired acceleration (m/s^2, world, gravity not included),
    the observed unit quaternion and body rates -> the CTBR action in [-1, 1]^4.

    ``acc`` is norm-limited to ``max_accel``, gravity added and the tilt limited to
    ``max_tilt``; ``vehicle`` gives ``mass``, ``gravity``, ``f_max``, ``rate_kp`` and
    ``max_body_rate`` (a :class:`BaselineController`). With ``max_att_decel`` (rad/s^2) the
    attitude law ``alpha = -K_ATT e_R - K_RATE_DAMP omega`` becomes its cascade form
    ``alpha = K_RATE_DAMP (omega_d - omega)``, ``omega_d = -K_ATT / K_RATE_DAMP e_R``, with
    ``|omega_d| <= sqrt(2 max_att_decel |e_R|)``: a large rotation is not entered faster than
    the drone can stop it (the env's rate loop gives ~50 rad/s^2 from rest at action +-1).
    The thrust is ``m acc . z_body``, or with ``hold_height`` ``m acc_z / z_body,z``: while the
    attitude lags its command the vertical acceleration is still the one asked for.
    """
    acc = np.array(acc, dtype=float)
    n = float(np.linalg.norm(acc))
    if n > max_accel:
        acc *= max_accel / n
    acc = acc + np.array([0.0, 0.0, vehicle.gravity])
    # Tilt limit: keep the vertical component (at least 0.2 g), shrink the horizontal one.
    acc[2] = max(acc[2], 0.2 * vehicle.gravity)
    horiz = float(np.hypot(acc[0], acc[1]))
    max_h = acc[2] * np.tan(max_tilt)
    if horiz > max_h:
        acc[:2] *= max_h / horiz

    # Desired attitude: body z along acc, yaw 0.
    z_d = acc / np.linalg.norm(acc)
    y_d, _ = _unit(np.cross(z_d, np.array([1.0, 0.0, 0.0])))
    x_d = np.cross(y_d, z_d)
    r_des = np.stack([x_d, y_d, z_d], axis=1)
    rot = np.array(quat_to_rotmat(quat))
    err_mat = r_des.T @ rot - rot.T @ r_des
    e_rot = 0.5 * np.array([err_mat[2, 1], err_mat[0, 2], err_mat[1, 0]])
    k = getattr(vehicle, "attitude_scale", 1.0)  # < 1 only on a vehicle with little torque authority
    if max_att_decel is None:
        alpha = -np.array([K_ATT, K_ATT, K_ATT_YAW]) * (k * k) * e_rot - (K_RATE_DAMP * k) * ang_vel
    else:  # the same law as a cascade, its desired rate capped so it can still stop in time
        rate_des = -np.array([K_ATT, K_ATT, K_ATT_YAW]) * k / K_RATE_DAMP * e_rot
        cap = np.sqrt(2.0 * max_att_decel * np.abs(e_rot))
        alpha = (K_RATE_DAMP * k) * (np.clip(rate_des, -cap, cap) - ang_vel)
    rate_des = ang_vel + alpha / vehicle.rate_kp

    if hold_height:  # the thrust's vertical part is what was asked for, however the drone is tilted
        thrust = vehicle.mass * acc[2] / max(rot[2, 2], MIN_BODY_Z)
    else:
        thrust = vehicle.mass * float(acc @ rot[:, 2])
    a_thrust = thrust / (4.0 * vehicle.f_max) * 2.0 - 1.0
    action = np.concatenate([rate_des / vehicle.max_body_rate, [a_thrust]])
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def named_policy(env_config: EnvConfig | None = None) -> BaselineController:
    """The ``baseline`` entry of the benchmark's named policies (``quadtrack.policies``)."""
    return BaselineController.from_env_config(env_config)

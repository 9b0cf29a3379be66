"""The CTBR controller, mixer and drag on their own, outside any env."""

import numpy as np
import pytest

from quad_envs.task.config import ControllerConfig
from quad_envs.task.control import CTBRController, drag_force, mix_airmode, rate_control, sanitize_action
from quad_envs.task.xp import as_array, parts
from quad_envs.task.model import VehicleParams, load_model


@pytest.fixture(scope="module")
def vehicle():
    return VehicleParams.from_model(load_model())


def test_constants_read_from_model_match_reference(vehicle):
    assert vehicle.mass == pytest.approx(0.028)
    np.testing.assert_allclose(vehicle.inertia, [2.3951e-5, 2.3951e-5, 3.2347e-5])
    assert vehicle.arm == pytest.approx(0.04)
    assert vehicle.f_max == pytest.approx(0.15)
    assert vehicle.gravity == pytest.approx(9.81)
    d, c = 0.04, 0.00596
    expected = np.array([[d, -d, -d, d], [-d, -d, d, d], [c, -c, c, -c], [1, 1, 1, 1]])
    np.testing.assert_allclose(vehicle.mixer, expected)


def test_mixer_reproduces_wrench_when_unsaturated(vehicle):
    rng = np.random.default_rng(0)
    for _ in range(100):
        f_true = rng.uniform(0.02, 0.13, 4)
        wrench = vehicle.mixer @ f_true
        f = np.array(mix_airmode(wrench[:3], wrench[3], vehicle.mixer_inv, vehicle.f_max, xp=np))
        np.testing.assert_allclose(f, f_true, atol=1e-12)
        np.testing.assert_allclose(vehicle.mixer @ f, wrench, atol=1e-12)


def test_mixer_saturates_within_limits_and_keeps_torque_direction(vehicle):
    rng = np.random.default_rng(1)
    for _ in range(200):
        torque = rng.normal(0, 0.02, 3)
        thrust = np.asarray(rng.uniform(-0.5, 1.5))
        f = np.array(mix_airmode(torque, thrust, vehicle.mixer_inv, vehicle.f_max, xp=np))
        assert np.all(f >= 0) and np.all(f <= vehicle.f_max + 1e-15)
    # Airmode: a pure roll torque at zero thrust still produces that roll torque by shifting up.
    f = np.array(mix_airmode([0.002, 0.0, 0.0], 0.0, vehicle.mixer_inv, vehicle.f_max, xp=np))
    wrench = vehicle.mixer @ f
    assert wrench[0] == pytest.approx(0.002)
    assert f.min() == pytest.approx(0.0, abs=1e-15)
    # Too much thrust: shifted down so the largest rotor sits at f_max, torque kept.
    f = np.array(mix_airmode([0.002, 0.0, 0.0], 0.6, vehicle.mixer_inv, vehicle.f_max, xp=np))
    assert f.max() == pytest.approx(vehicle.f_max)
    assert (vehicle.mixer @ f)[0] == pytest.approx(0.002)


def test_rate_control_is_feedback_linearising(vehicle):
    kp = np.array([5.0, 5.0, 5.0])
    w = np.array([1.0, -2.0, 3.0])
    tau = rate_control(w, w, vehicle.inertia, kp, vehicle.gyro_coeff)
    np.testing.assert_allclose(tau, np.cross(w, vehicle.inertia * w), atol=1e-15)
    tau = rate_control(np.array([1.0, 0, 0]), np.zeros(3), vehicle.inertia, kp, vehicle.gyro_coeff)
    np.testing.assert_allclose(tau, [vehicle.inertia[0] * 5.0, 0, 0])


def test_controller_standalone_and_batched(vehicle):
    ctrl = CTBRController(vehicle, ControllerConfig())
    hover = ctrl.hover_action()
    f = ctrl.rotor_thrusts(hover, np.zeros(3))
    np.testing.assert_allclose(f, vehicle.mass * vehicle.gravity / 4)
    batch = np.stack([hover, hover + [0.1, 0, 0, 0], hover + [0, 0, 0.3, 0.2]])
    fb = ctrl.rotor_thrusts(batch, np.zeros((3, 3)))
    for i in range(3):
        np.testing.assert_allclose(fb[i], ctrl.rotor_thrusts(batch[i], np.zeros(3)))


def test_drag_opposes_velocity_quadratically():
    np.testing.assert_allclose(drag_force(np.array([2.0, -1.0, 0.0]), 0.001), [-0.004, 0.001, 0.0])


def test_sanitize_action():
    a, bad = sanitize_action(np.array([np.nan, np.inf, -np.inf, 1e30]), xp=np)
    np.testing.assert_array_equal(a, [0.0, 1.0, -1.0, 1.0])
    assert bool(bad)
    a, bad = sanitize_action(np.array([0.5, -2.0, 0.0, 0.1]), xp=np)
    np.testing.assert_array_equal(a, [0.5, -1.0, 0.0, 0.1])
    assert not bool(bad)
    # A batch, as its columns: each row sanitised on its own.
    a, bad = sanitize_action(parts(np.array([[np.nan, 0.5, 2.0, 0.0], [0.5, -2.0, 0.0, 0.1]])), xp=np)
    np.testing.assert_array_equal(as_array(a, xp=np), [[0.0, 0.5, 1.0, 0.0], [0.5, -1.0, 0.0, 0.1]])
    assert bad.tolist() == [True, False]

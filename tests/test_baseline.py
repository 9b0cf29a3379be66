"""The classical baseline controller: observation decoding, signs, hover, and flying."""

import numpy as np
import pytest

from quad_envs.agents import baseline as B
from quad_envs.agents.baseline import BaselineController
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import CTBRController, quat_to_rotmat
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.model import QuadState
from quad_envs.task.tracking import observation


@pytest.fixture(scope="module")
def ctrl():
    return BaselineController.from_env_config()


def make_obs(targets, vel=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0), ang_vel=(0.0, 0.0, 0.0), config=None):
    """An observation built by the env's own observation function (drone at the origin)."""
    config = config or EnvConfig()
    state = QuadState(np.zeros(3), np.asarray(quat, float), np.asarray(vel, float), np.asarray(ang_vel, float))
    previous = np.zeros(3)  # only observed with TaskConfig.observe_previous_target
    return observation(np.asarray(targets, float), previous, state, config, xp=np).astype(np.float32)


def hover_thrust_action():
    return CTBRController.from_model().hover_action()[3]


def test_decode_inverts_the_observation(ctrl):
    targets = [[0.3, -0.2, 0.1], [0.5, -0.1, 0.2], [0.7, 0.0, 0.2]]
    q = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])
    rel, quat, vel, ang = ctrl.decode(make_obs(targets, (0.4, -1.0, 0.2), q, (1.0, -2.0, 0.5)))
    np.testing.assert_allclose(rel, targets, atol=1e-6)
    np.testing.assert_allclose(quat, q, atol=1e-6)
    np.testing.assert_allclose(vel, [0.4, -1.0, 0.2], atol=1e-6)
    np.testing.assert_allclose(ang, [1.0, -2.0, 0.5], atol=1e-6)
    with pytest.raises(ValueError, match="size 19"):
        ctrl.decode(np.zeros(18))


def test_hover_when_the_targets_are_where_the_drone_is(ctrl):
    ctrl.reset()
    action = ctrl(make_obs(np.zeros((3, 3))))
    assert action.shape == (4,) and action.dtype == np.float32
    np.testing.assert_allclose(action[:3], 0.0, atol=1e-6)  # no rates
    assert action[3] == pytest.approx(hover_thrust_action(), abs=1e-4)  # thrust = weight


def test_positive_body_y_rate_tilts_thrust_towards_plus_x():
    """The sign convention the baseline relies on, measured on the env."""
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    action = np.array([0.0, 0.05, 0.0, hover_thrust_action() + 0.02])
    for _ in range(20):
        env.step(action)
    state = env.state()
    body_z = quat_to_rotmat(np.asarray(state.quat), xp=np)[:, 2]
    assert body_z[0] > 0.02 and abs(body_z[1]) < 1e-3  # thrust axis leans to +x
    assert state.vel[0] > 0.01 and abs(state.vel[1]) < 1e-3


def test_target_ahead_in_x_commands_positive_pitch_rate(ctrl):
    ctrl.reset()
    action = ctrl(make_obs([[0.2, 0, 0], [0.4, 0, 0], [0.6, 0, 0]]))
    assert action[1] > 0.1  # pitch (body y) rate: tilts the thrust towards +x
    assert abs(action[0]) < 1e-3  # no roll
    ctrl.reset()
    action = ctrl(make_obs([[0, 0.2, 0], [0, 0.4, 0], [0, 0.6, 0]]))
    assert action[0] < -0.1  # to +y: negative roll rate (rotation about x takes z towards -y)
    assert abs(action[1]) < 0.05


def test_vertical_targets_change_thrust_not_rates(ctrl):
    hover = hover_thrust_action()
    ctrl.reset()
    up = ctrl(make_obs([[0, 0, 0.2], [0, 0, 0.4], [0, 0, 0.6]]))
    ctrl.reset()
    down = ctrl(make_obs([[0, 0, -0.2], [0, 0, -0.4], [0, 0, -0.6]]))
    assert up[3] > hover + 0.05 and down[3] < hover - 0.05
    np.testing.assert_allclose(up[:3], 0.0, atol=1e-3)
    np.testing.assert_allclose(down[:3], 0.0, atol=1e-3)


def test_tilted_drone_is_levelled(ctrl):
    """Rolled about +x with the targets at the drone: it commands a negative roll rate."""
    ctrl.reset()
    angle = 0.3
    action = ctrl(make_obs(np.zeros((3, 3)), quat=(np.cos(angle / 2), np.sin(angle / 2), 0, 0)))
    assert action[0] < -0.5 and abs(action[1]) < 1e-3


def test_remembers_the_previous_target_exactly(ctrl):
    """The previous target is not in the observation; the memory tracks it to float precision."""
    env = QuadTrackEnv(trajectory="ellipse", reset_noise=0.02)
    obs, info = env.reset(seed=1)
    ctrl.reset()
    for _ in range(300):
        obs, _, term, _, info = env.step(ctrl(obs))
        if info["target_index"] >= 2:  # before: the drone's start stands in for point 0
            saved = dict(ctrl._memory)
            prev, _ = ctrl._passed_targets(*ctrl.decode(obs)[::2])  # what the next call will use
            ctrl._memory = saved
            prev_true = env._points[info["target_index"] - 1] - env.state().pos
            np.testing.assert_allclose(prev, prev_true, atol=1e-6)
        assert not term
    assert info["target_index"] > 20


def fly(ctrl, name, reset=True, reset_noise=0.0, seed=0):
    env = QuadTrackEnv(trajectory=name, reset_noise=reset_noise)
    obs, _ = env.reset(seed=seed)
    if reset:
        ctrl.reset()
    errors, speeds, actions = [], [], []
    for _ in range(1600):
        a = ctrl(obs)
        actions.append(a)
        obs, _, term, trunc, info = env.step(a)
        errors.append(100 * info["tracking_error"])
        speeds.append(info["speed"])
        if info["completed"] or term or trunc:
            break
    return info["completed"], term, np.mean(errors), np.mean(speeds), np.array(actions)


def test_flies_the_circle_accurately_and_fast(ctrl):
    # Measured: completes in 3.95 s, mean error 0.54 cm, mean speed 1.58 m/s (Table II's learned
    # policy: 1.08 cm). The bounds leave about 2x margin.
    completed, crashed, mean_cm, speed, _ = fly(ctrl, "circle")
    assert completed and not crashed
    assert mean_cm < 1.0
    assert speed > 1.0


def test_robust_to_start_noise(ctrl):
    completed, crashed, mean_cm, _, _ = fly(ctrl, "playground", reset_noise=0.05, seed=3)
    assert completed and not crashed and mean_cm < 2.0


def test_one_instance_serves_many_episodes(ctrl):
    """The memory resets itself when the observations jump: flying line_x after circle
    without reset() gives exactly what a fresh controller gives."""
    fly(ctrl, "circle")
    _, _, _, _, reused = fly(ctrl, "line_x", reset=False)
    _, _, _, _, fresh = fly(BaselineController.from_env_config(), "line_x")
    np.testing.assert_array_equal(reused, fresh)


def test_config_is_respected():
    cfg = make_config(n_targets=4)
    ctrl = BaselineController.from_env_config(cfg)
    env = QuadTrackEnv(trajectory="line_x", config=cfg)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (22,)
    assert ctrl(obs).shape == (4,)
    with pytest.raises(ValueError, match="at least 2 targets"):
        BaselineController.from_env_config(make_config(n_targets=1))
    with pytest.raises(ValueError, match="CTBR"):
        BaselineController.from_env_config(make_config(action_mode="rotor_thrust"))


def test_gains_are_documented_numbers():
    names = [n for n in vars(B) if n.isupper() and not n.startswith("_")]
    assert {"K_POS", "K_VEL", "K_ATT", "K_RATE_DAMP", "CRUISE_SPEED", "A_LAT"} <= set(names)
    for n in names:
        assert np.isfinite(getattr(B, n)), n

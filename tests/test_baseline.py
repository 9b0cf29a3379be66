"""The classical baseline controller: observation decoding, signs, hover, and flying."""

import dataclasses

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
    body_z = np.array(quat_to_rotmat(np.asarray(state.quat)))[:, 2]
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


# --------------------------------------------------------------------------- baseline_timed
from quad_envs.agents import baseline_timed as BTM  # noqa: E402
from quad_envs.agents.baseline_timed import TimedBaselineController, TimedGains, schedule_state  # noqa: E402
from quad_envs.task.timed import SCHEDULE_DT  # noqa: E402

TIMED = make_config(reference_mode="timed", reference_speed=1.0)


def fly_timed(ctrl, name, speed):
    """(completed, mean schedule error cm, mean path error cm) of one timed episode on the CPU env."""
    from quad_envs.benchmark import evaluate

    (r,) = evaluate(ctrl, [name], env_kwargs={"reference_mode": "timed", "reference_speed": speed})
    return r.completed, r.mean_cm, float(np.mean(r.episodes[0].polyline_distance_cm))


def test_schedule_state_reads_point_velocity_and_acceleration():
    t = SCHEDULE_DT * np.arange(1, 4)[:, None]
    offset = np.array([0.02, -0.01, 0.03])  # the scheduled point now, relative to the drone
    # The ramp from rest at 5 m/s^2 along x, and a line at 2 m/s along (1, 1, 0) / sqrt 2: exact.
    pos, vel, acc, at_end = schedule_state(offset + 2.5 * t**2 * np.array([1.0, 0, 0]))
    np.testing.assert_allclose([pos, vel, acc], [offset, [0, 0, 0], [5, 0, 0]], atol=1e-9)
    assert not at_end
    u = np.array([1.0, 1.0, 0]) / np.sqrt(2)
    pos, vel, acc, _ = schedule_state(offset + 2.0 * t * u)
    np.testing.assert_allclose([pos, vel, acc], [offset, 2 * u, [0, 0, 0]], atol=1e-9)
    # A circle of 1 m at 1 m/s: the acceleration points to the centre, v^2 / R within 3 %.
    w = 1.0
    circle = np.stack([np.sin(w * t[:, 0]), 1 - np.cos(w * t[:, 0]), 0 * t[:, 0]], axis=1)
    _, vel, acc, _ = schedule_state(circle)
    assert acc[1] == pytest.approx(1.0, rel=0.03) and abs(acc[0]) < 0.25
    assert vel[0] == pytest.approx(1.0, rel=0.03)
    # The schedule held at the path's end (the last points repeat) is told apart.
    assert schedule_state([[0.1, 0, 0], [0.2, 0, 0], [0.2, 0, 0]])[3]


def test_timed_controller_has_no_state():
    ctrl = TimedBaselineController.from_env_config(TIMED)
    obs = make_obs([[0.1, 0.0, 0.0], [0.2, 0.05, 0.0], [0.3, 0.1, 0.02]], vel=(0.9, 0.2, 0.0), config=TIMED)
    first = ctrl(obs)
    ctrl(make_obs(np.ones((3, 3)), config=TIMED))
    np.testing.assert_array_equal(ctrl(obs), first)


def test_timed_controller_hovers_on_a_schedule_at_rest():
    ctrl = TimedBaselineController.from_env_config(TIMED)
    action = ctrl(make_obs(np.zeros((3, 3)), config=TIMED))
    np.testing.assert_allclose(action[:3], 0.0, atol=1e-6)
    assert action[3] == pytest.approx(hover_thrust_action(), abs=1e-4)


def test_timed_baseline_tracks_a_line_and_a_circle_at_1_mps():
    """Goal of the timed baseline: within 3 cm of the scheduled point at 1 m/s."""
    ctrl = TimedBaselineController.from_env_config(TIMED)
    for name in ("line_x", "circle"):
        completed, mean_cm, _ = fly_timed(ctrl, name, 1.0)
        assert completed and mean_cm < 3.0, (name, mean_cm)


def test_feed_forward_is_what_keeps_it_on_a_curve():
    """The same controller without the reference's acceleration flies the circle wide."""
    with_ff = fly_timed(TimedBaselineController.from_env_config(TIMED), "circle", 1.0)
    without = fly_timed(TimedBaselineController.from_env_config(TIMED, gains=TimedGains(feed_forward=0.0)),
                        "circle", 1.0)
    assert with_ff[0] and without[0]
    assert with_ff[1] < 0.5 * without[1] and with_ff[2] < 0.5 * without[2]


def test_timed_baseline_beats_baseline_on_the_timed_task():
    timed_ctrl = TimedBaselineController.from_env_config(make_config(reference_mode="timed", reference_speed=2.0))
    _, timed_cm, _ = fly_timed(timed_ctrl, "circle", 2.0)
    _, baseline_cm, _ = fly_timed(BaselineController.from_env_config(), "circle", 2.0)
    assert timed_cm < 3.0 and timed_cm < 0.25 * baseline_cm


def test_baseline_timed_policy_picks_its_controller_by_the_mode():
    assert isinstance(BTM.named_policy(TIMED), TimedBaselineController)
    assert isinstance(BTM.named_policy(EnvConfig()), BaselineController)  # waypoints: it is the baseline
    assert isinstance(BTM.named_policy(None), BaselineController)
    with pytest.raises(ValueError, match="timed reference"):
        TimedBaselineController.from_env_config(EnvConfig())
    with pytest.raises(ValueError, match="CTBR"):
        TimedBaselineController.from_env_config(make_config(reference_mode="timed", action_mode="rotor_thrust"))


def test_timed_controller_refuses_a_waypoint_observation():
    cfg = make_config(reference_mode="timed", observe_reference_mode=True)
    ctrl = TimedBaselineController.from_env_config(cfg)
    env = QuadTrackEnv(trajectory="line_x", config=cfg)
    obs, _ = env.reset(seed=0)
    assert ctrl(obs).shape == (4,)
    waypoint_obs = obs.copy()
    waypoint_obs[-1] = 0.0  # the mode entry of a waypoint-mode observation
    with pytest.raises(ValueError, match="waypoint-mode observation"):
        ctrl(waypoint_obs)
    with pytest.raises(ValueError, match="size 20"):
        ctrl(obs[:-1])


def test_bench_flies_baseline_timed_in_both_modes(tmp_path):
    """`quadtrack-bench --policy baseline_timed`: the timed controller with --reference-mode
    timed, exactly `baseline` on waypoints."""
    import json

    from quad_envs.benchmark.cli import main

    assert main(["--policy", "baseline_timed", "--trajectories", "line_x", "--reference-mode", "timed",
                 "--speeds", "1", "--json", str(tmp_path / "t.json"), "--quiet"]) == 0
    row = json.loads((tmp_path / "t.json").read_text())["results_by_speed"]["1"][0]
    assert row["completed"] and row["schedule_error_mean_cm"] < 3.0
    for policy in ("baseline", "baseline_timed"):
        assert main(["--policy", policy, "--trajectories", "line_x", "--json", str(tmp_path / f"{policy}.json"),
                     "--quiet"]) == 0
    rows = [json.loads((tmp_path / f"{p}.json").read_text())["rows"][0] for p in ("baseline", "baseline_timed")]
    assert rows[0]["mean_cm"] == rows[1]["mean_cm"] and rows[0]["steps"] == rows[1]["steps"]


def test_capped_attitude_law_is_the_linear_one_for_small_errors():
    ctrl = BaselineController.from_env_config()
    quat = np.array([np.cos(0.02), np.sin(0.02), 0.0, 0.0])  # rolled 0.04 rad
    small = B.ctbr_action(np.zeros(3), quat, np.zeros(3), ctrl)
    np.testing.assert_allclose(B.ctbr_action(np.zeros(3), quat, np.zeros(3), ctrl, max_att_decel=30.0), small, atol=1e-6)
    big = np.array([np.cos(0.3), np.sin(0.3), 0.0, 0.0])  # rolled 0.6 rad: the cap slows the return
    linear = B.ctbr_action(np.zeros(3), big, np.zeros(3), ctrl)
    capped = B.ctbr_action(np.zeros(3), big, np.zeros(3), ctrl, max_att_decel=30.0)
    assert linear[0] <= capped[0] < 0.0


def test_tilt_is_capped_by_the_thrust_limit():
    """The steepest tilt is where the rotors at full thrust only just carry the weight (from the
    MJCF: thrust to weight 2.18 -> 62.7 deg), and the commanded tilt stays below it."""
    ctrl = TimedBaselineController.from_env_config(TIMED)
    assert np.cos(ctrl.height_tilt_limit) == pytest.approx(ctrl.mass * ctrl.gravity / (4 * ctrl.f_max))
    assert np.degrees(ctrl.height_tilt_limit) == pytest.approx(62.7, abs=0.1)
    weak = dataclasses.replace(ctrl, f_max=ctrl.mass * ctrl.gravity / 4 / np.cos(np.radians(30.0)))
    assert np.degrees(weak.height_tilt_limit) == pytest.approx(30.0)
    # A schedule racing away sideways: the commanded thrust axis leans 30 deg, not MAX_TILT's 60.
    far = make_obs([[3.0, 0, 0], [6.0, 0, 0], [9.0, 0, 0]], config=TIMED)
    env = QuadTrackEnv(trajectory="line_x", config=TIMED)
    env.reset(seed=0)
    tilts = []
    for _ in range(60):
        obs, _, terminated, truncated, _ = env.step(weak(far))
        if terminated or truncated:  # it races off the corridor: the tilt so far is what counts
            break
        z = np.array(quat_to_rotmat(np.asarray(env.state().quat)))[:, 2]
        tilts.append(np.degrees(np.arccos(z[2])))
        far = make_obs([[3.0, 0, 0], [6.0, 0, 0], [9.0, 0, 0]], quat=env.state().quat, vel=(0, 0, 0),
                       ang_vel=env.state().ang_vel, config=TIMED)
    assert 25.0 < max(tilts) < 36.0

"""QuadTrack-v0 on CPU MuJoCo: API contracts, physics sanity, reward, bad input."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import quad_envs  # noqa: F401  (registers the env)
from quad_envs.task.control import CTBRController
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.tracking import tracking_error


def hover_action(env):
    return CTBRController(env.unwrapped.vehicle, env.unwrapped.config.controller).hover_action()


def test_import_registers_and_does_not_initialise_jax():
    code = "import sys, quad_envs, gymnasium as gym; assert 'QuadTrack-v0' in gym.registry; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_gymnasium_check_env_no_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("QuadTrack-v0", trajectory="circle")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_sb3_check_env_no_warnings():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(QuadTrackEnv(trajectory="circle"), warn=True)


def rollout(env, seed, steps=150):
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    trace = [obs]
    hover = hover_action(env)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(hover + 0.1 * rng.standard_normal(4))
        trace.append(np.append(obs, r))
        if term or trunc:
            break
    return trace, info["trajectory"]


def test_same_seed_same_episode_different_seed_different():
    env = QuadTrackEnv(trajectories="common", reset_noise=0.02)
    a, name_a = rollout(env, 7)
    b, name_b = rollout(env, 7)
    assert name_a == name_b and len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c, _ = rollout(env, 8)
    assert len(c) != len(a) or any(not np.array_equal(x, y) for x, y in zip(a, c))


def test_default_reset_draws_trajectories_and_option_fixes_one():
    env = QuadTrackEnv()
    names = {env.reset(seed=s)[1]["trajectory"] for s in range(12)}
    assert len(names) > 3
    _, info = env.reset(seed=0, options={"trajectory": "swirl"})
    assert info["trajectory"] == "swirl"
    np.testing.assert_allclose(env.state().pos, env.trajectory.points[0])


def test_hover_holds_height_for_5_seconds():
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    z0 = env.state().pos[2]
    hover = hover_action(env)
    steps = int(round(5.0 / env.ctrl_dt))
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(hover)
        assert abs(env.state().pos[2] - z0) < 0.01
        assert not term
    assert np.linalg.norm(env.state().pos[:2] - env.trajectory.points[0, :2]) < 0.01


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_positive_rate_command_turns_body_positively(axis):
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    a = hover_action(env)
    a[axis] = 0.3
    for _ in range(10):
        env.step(a)
    w = env.state().ang_vel
    assert w[axis] > 0.5 and np.all(np.abs(np.delete(w, axis)) < 0.05 * w[axis])
    q = env.state().quat  # w, x, y, z: a positive rotation about the axis gives a positive component
    assert q[1 + axis] > 0.005


def test_reward_is_sum_of_terms_in_info():
    for variant in ("report", "reference_code", "shaped"):
        env = QuadTrackEnv(trajectory="circle", reward_variant=variant)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(100):
            _, r, term, trunc, info = env.step(hover_action(env) + 0.1 * rng.standard_normal(4))
            terms = [v for k, v in info.items() if k.startswith("reward_")]
            assert len(terms) >= 3
            assert r == pytest.approx(sum(terms), abs=1e-12)
            if term or trunc:
                break


def test_report_reward_hand_computed_at_start():
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    _, r, _, _, info = env.step(hover_action(env))
    pts = env.trajectory.points
    d = np.linalg.norm(pts[1:4] - env.state().pos, axis=1)
    r1 = np.sum(1 / (1 + d**2))
    assert info["reward_proximity"] == pytest.approx(r1)
    assert info["reward_access"] == 0.0
    assert r == pytest.approx(r1 + info["reward_approach"] + info["reward_approach_axes"] + info["reward_speed"])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e30, -1e30])
def test_bad_actions_never_make_observations_nonfinite(bad):
    env = QuadTrackEnv(trajectory="circle")
    env.reset(seed=0)
    for i in range(50):
        a = np.full(4, bad) if i % 2 == 0 else np.array([bad, 0.0, bad, 0.0])
        obs, r, term, trunc, info = env.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        assert info["nonfinite_action"] == (not np.isfinite(bad))
        if term or trunc:
            break


def test_info_contents_and_target_advance():
    env = QuadTrackEnv(trajectory="line_x")
    obs, info = env.reset(seed=0)
    assert obs.shape == (19,)
    assert info["trajectory"] == "line_x" and info["target_index"] == 1
    # Teleport onto the first target: the next step captures it and the targets advance.
    env.data.qpos[0:3] = env.trajectory.points[1]
    _, _, _, _, info = env.step(hover_action(env))
    assert info["captured"] and info["target_index"] == 2 and info["reward_access"] == 10.0
    for key in ("tracking_error", "distance_to_target", "trajectory", "completed"):
        assert key in info


def test_leaving_corridor_or_floor_terminates():
    env = QuadTrackEnv(trajectory="circle")
    env.reset(seed=0)
    env.data.qpos[0:3] = env.trajectory.points[0] + [0, 0, 0.6]
    _, _, term, _, info = env.step(hover_action(env))
    assert term and info["out_of_corridor"]
    env.reset(seed=0)
    _, _, term, _, _ = env.step(np.array([0, 0, 0, -1.0]))
    for _ in range(100):
        _, _, term, _, info = env.step(np.array([0, 0, 0, -1.0]))
        if term:
            break
    assert term and info["below_floor"]


def test_truncates_at_step_limit():
    env = QuadTrackEnv(trajectory="line_x", max_steps=20)
    env.reset(seed=0)
    for i in range(20):
        _, _, term, trunc, _ = env.step(hover_action(env))
    assert trunc and not term
    assert gym.make("QuadTrack-v0").unwrapped.config.timing.max_steps == 1600


def test_tracking_error_hand_cases():
    a, b = np.array([0.0, 0, 1]), np.array([1.0, 0, 1])
    assert tracking_error([0.5, 0.3, 1.0], a, b, xp=np) == pytest.approx(0.3)
    assert tracking_error([2.0, 0.0, 1.4], a, b, xp=np) == pytest.approx(0.4)  # beyond b: distance to the line
    assert tracking_error([-1.0, 3.0, 5.0], a, b, xp=np) == pytest.approx(5.0)
    assert tracking_error([0.0, 0.3, 1.4], a, a, xp=np) == pytest.approx(0.5)  # degenerate: distance to the point
    c = np.array([1.0, 1.0, 2.0])
    p = np.array([0.0, 1.0, 0.0])
    expected = np.linalg.norm(np.cross(p, c - a)) / np.linalg.norm(c - a)
    assert tracking_error(p + a, a, c, xp=np) == pytest.approx(expected)


def test_action_modes_all_hover_or_fly():
    for mode in ("rotor_thrust", "body_torque"):
        env = QuadTrackEnv(trajectory="line_x", action_mode=mode)
        env.reset(seed=0)
        v = env.vehicle
        if mode == "rotor_thrust":
            a = np.full(4, v.hover_thrust / 4 / v.f_max * 2 - 1)
        else:
            a = np.array([0, 0, 0, v.hover_thrust / env.config.controller.body_thrust_limit * 2 - 1])
        for _ in range(100):
            env.step(a)
        assert abs(env.state().pos[2] - 1.0) < 0.01


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="action_mode"):
        QuadTrackEnv(trajectory="circle", action_mode="bogus")
    with pytest.raises(ValueError):
        QuadTrackEnv(trajectory="no_such_trajectory")
    with pytest.raises(ValueError, match="render_mode"):
        QuadTrackEnv(trajectory="circle", render_mode="video")
    with pytest.raises(RuntimeError, match="reset"):
        QuadTrackEnv(trajectory="circle").step(np.zeros(4))


def test_rgb_render_shows_path():
    env = QuadTrackEnv(trajectory="circle", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no GL on this machine
        pytest.skip(f"off-screen rendering unavailable: {exc}")
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    green = (g > r + 40) & (g > b + 20)
    assert green.sum() > 20  # the reference path is drawn
    env.close()


def test_user_csv_trajectory_by_path(tmp_path):
    path = tmp_path / "my_line.csv"
    path.write_text("x,y,z\n0,0,1\n0.1,0,1\n0.2,0,1\n0.3,0,1\n")
    env = QuadTrackEnv(trajectory=str(path))
    obs, info = env.reset(seed=0)
    assert info["trajectory"] == "my_line"
    np.testing.assert_allclose(obs[0:3], [0.1 / 3, 0, 0], atol=1e-7)
    env = QuadTrackEnv(trajectories=[str(path), "circle"])
    assert {env.reset(seed=s)[1]["trajectory"] for s in range(10)} == {"my_line", "circle"}


def test_end_on_completion_ends_the_episode_at_the_last_waypoint():
    for end in (False, True):
        env = QuadTrackEnv(trajectory="line_x", end_on_completion=end)
        env.reset(seed=0)
        pts = env.trajectory.points
        for i in range(1, len(pts)):  # step onto each waypoint in turn
            env.data.qpos[0:3] = pts[i]
            env.data.qvel[:] = 0
            _, _, term, trunc, info = env.step(hover_action(env))
            if i < len(pts) - 1:
                assert not term and not info["completed"]
        assert info["completed"] and info["target_index"] == len(pts) - 1
        assert term == end and not info["out_of_corridor"]
        assert info["reward_access"] == 10.0  # the final capture is still paid


def test_stepping_after_the_end_without_a_reset_is_refused():
    """Issue 23: after termination the env kept paying reward below the floor. Gymnasium leaves
    stepping on undefined; QuadTrack refuses it until the next reset."""
    env = QuadTrackEnv(trajectory="line_x")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    cut = np.array([0.0, 0.0, 0.0, -1.0])
    for _ in range(200):
        *_, terminated, truncated, info = env.step(cut)
        if terminated or truncated:
            break
    assert terminated and info["below_floor"]
    with pytest.raises(RuntimeError, match=r"the episode has ended \(terminated or truncated\): call reset\(\)"):
        env.step(cut)
    env.reset(seed=0)
    env.step(cut)  # a new episode steps again
    short = QuadTrackEnv(trajectory="line_x", max_steps=2)
    short.reset(seed=0)
    short.step(np.zeros(4))
    assert short.step(np.zeros(4))[3]  # truncated
    with pytest.raises(RuntimeError, match="has ended"):
        short.step(np.zeros(4))


def test_the_runtimes_take_their_arguments_in_one_order():
    """trajectories, trajectory, config, then the rest; keywords but for what callers pass by position
    (num_envs of a batch, MjxQuadTrack's trajectories). QuadTrackEnv's positional order used to be
    (trajectory, trajectories): a positional call now fails instead of meaning something else."""
    import inspect

    pytest.importorskip("jax")
    from quad_envs.runtimes.mjx_batch import MjxBatch
    from quad_envs.runtimes.mjx_env import MjxQuadTrack

    order = ("trajectories", "trajectory", "config")
    for cls, positional in ((QuadTrackEnv, ()), (MjxBatch, ("num_envs",)), (MjxQuadTrack, ("trajectories",))):
        params = list(inspect.signature(cls).parameters.values())
        assert tuple(p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD) == positional, cls
        names = [p.name for p in params if p.name in order]
        assert names == [n for n in order if n in names] and "config" in names, cls
    with pytest.raises(TypeError):
        QuadTrackEnv("line_x")

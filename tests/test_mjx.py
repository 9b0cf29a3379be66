"""The MJX batch against the CPU env: same seed, trajectory and actions -> same episode.

Tolerances (float32 MJX vs float64 CPU MuJoCo). After one physics step the two agree to
~1e-7 m; over 300 policy steps of closed-loop flight the float32 rounding of ~1e-7 per step
grows to ~1e-5 in positions and velocities, so observations are compared at atol 2e-4 and
rewards at rtol 1e-3 + atol 1e-3 (a reward is a sum of up to five O(1) terms). Discrete
outputs (terminated, truncated, target index) must match exactly. The report's approach
terms switch on when a distance falls by more than APPROACH_EPS in a step; where the CPU's
fall is within GATE_RESOLUTION (1e-5 m, 100x the float32 position noise) of that threshold
the two may legitimately switch differently, and those steps (asserted < 3%) skip the reward
comparison.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402

import quad_envs  # noqa: E402, F401
from quad_envs.task.control import CTBRController  # noqa: E402
from quad_envs.runtimes.cpu_env import QuadTrackEnv  # noqa: E402
from quad_envs.runtimes.mjx_env import MJX_IMPLS, MjxQuadTrack, batched, mjx, put_physics_model, warp_problem  # noqa: E402
from quad_envs.task.model import VehicleParams, load_model  # noqa: E402
from quad_envs.task.rigid_body import rigid_body_step  # noqa: E402
from quad_envs.task.tracking import APPROACH_EPS  # noqa: E402


def gate_margin(prev_pos, pos, first):
    """Smallest distance of the approach gates' decrease from their threshold (m)."""
    total = np.linalg.norm(first - prev_pos) - np.linalg.norm(first - pos) - APPROACH_EPS
    per_axis = np.abs(first - prev_pos) - np.abs(first - pos) - APPROACH_EPS
    return min(abs(total), np.abs(per_axis).min())

OBS_ATOL = 2e-4
REWARD_RTOL = 1e-3
REWARD_ATOL = 1e-3
GATE_RESOLUTION = 1e-5
MAX_STEPS = 100  # short episodes: 300 steps cross two episode boundaries


WARP_PROBLEM = warp_problem()
WARP_SKIP = pytest.mark.skipif(WARP_PROBLEM is not None, reason=f"MJX Warp cannot run here: {WARP_PROBLEM}")
IMPLS = [pytest.param(("jax", "sparse"), id="jax-sparse"), pytest.param(("jax", "dense"), id="jax-dense"),
         pytest.param(("warp", "sparse"), id="warp", marks=WARP_SKIP)]


@pytest.fixture(scope="module")
def mjx_env():
    return MjxQuadTrack(["circle"], max_steps=MAX_STEPS)


@pytest.fixture(scope="module")
def warp_env():
    return MjxQuadTrack(["circle"], max_steps=MAX_STEPS, mjx_impl="warp")


def hover_on_both_runtimes(env, state, cpu, steps):
    """Send the hover command to both runtimes for ``steps`` steps, checking that their
    observations agree within OBS_ATOL at each; the CPU env's last observation."""
    step = jax.jit(env.step)
    hover = CTBRController.from_model().hover_action()
    for t in range(steps):
        state = step(state, jnp.asarray(hover))
        obs, *_ = cpu.step(hover)
        np.testing.assert_allclose(np.asarray(state.obs), obs, atol=OBS_ATOL, err_msg=str(t))
    return obs


def test_quadtrack_train_offers_every_mjx_implementation():
    """agents/options.py spells the choices out (it imports no JAX); they must be the env's."""
    from quad_envs.agents.options import build_train_parser

    (action,) = [a for a in build_train_parser()._actions if "--mjx-impl" in a.option_strings]
    assert tuple(action.choices) == MJX_IMPLS


@WARP_SKIP
def test_cpu_and_mjx_warp_agree_for_300_steps(warp_env):
    """MuJoCo Warp through MJX (``mjx_impl="warp"``) at the JAX implementation's tolerances."""
    test_cpu_and_mjx_agree_for_300_steps_across_episode_boundaries(warp_env, 4)


def action_sequences(n_envs, steps, seed=0):
    hover = CTBRController.from_model().hover_action()
    rng = np.random.default_rng(seed)
    acts = hover + 0.03 * rng.standard_normal((steps, n_envs, 4))
    t = np.arange(steps)[:, None]
    acts[:, :, 0] += 0.04 * np.sin(t / 9.0 + np.arange(n_envs))  # sway: clear motion on every axis
    acts[:, :, 1] += 0.04 * np.cos(t / 11.0 + np.arange(n_envs))
    acts[:, :, 3] += 0.1 * np.sin(t / 15.0)
    if n_envs > 1:  # env 1 cuts its thrust for a while: a termination (below the floor) inside the run
        acts[130:, 1, 3] = -1.0
        acts[175:, 1, 3] = hover[3]
    return acts.astype(np.float32)


@pytest.mark.parametrize("n_envs", [1, 4])
def test_cpu_and_mjx_agree_for_300_steps_across_episode_boundaries(mjx_env, n_envs):
    steps = 300
    acts = action_sequences(n_envs, steps)
    reset, step = batched(mjx_env, fixed_traj_id=0)
    b = reset(jax.random.PRNGKey(0), n_envs)
    cpu = [QuadTrackEnv(trajectory="circle", max_steps=MAX_STEPS) for _ in range(n_envs)]
    cpu_obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(cpu)])
    np.testing.assert_allclose(np.asarray(b.env.obs), cpu_obs, atol=1e-6)
    boundaries = terminations = gated = 0
    for t in range(steps):
        b = step(b, jnp.asarray(acts[t]))
        for i, env in enumerate(cpu):
            prev_pos = env.state().pos.copy()
            first = env.trajectory.points[env._task.target_idx]
            obs, r, term, trunc, info = env.step(acts[t, i])
            assert bool(b.env.terminated[i]) == term, (t, i)
            assert bool(b.env.truncated[i]) == trunc, (t, i)
            if gate_margin(prev_pos, env.state().pos, first) < GATE_RESOLUTION:
                gated += 1
            else:
                np.testing.assert_allclose(float(b.env.reward[i]), r, rtol=REWARD_RTOL, atol=REWARD_ATOL,
                                           err_msg=f"step {t} env {i}")
            np.testing.assert_allclose(float(b.env.metrics["tracking_error"][i]), info["tracking_error"], atol=OBS_ATOL)
            if term or trunc:
                boundaries += 1
                terminations += term
                np.testing.assert_allclose(np.asarray(b.terminal_obs[i]), obs, atol=OBS_ATOL)
                obs, _ = env.reset()
                assert int(b.env.task.target_idx[i]) == 1
            else:
                assert int(b.env.task.target_idx[i]) == info["target_index"]
            np.testing.assert_allclose(np.asarray(b.env.obs[i]), obs, atol=OBS_ATOL, err_msg=f"step {t} env {i}")
    assert boundaries >= 2 * n_envs
    assert gated < 0.03 * steps * n_envs
    if n_envs > 1:
        assert terminations >= 1


@pytest.mark.parametrize("impl", IMPLS)
def test_mjx_physics_matches_cpu_mujoco_after_one_step(impl):
    """Every physics form the MJX env can use (implementation, mass-matrix form, the flags
    put_physics_model switches off) steps as CPU MuJoCo does."""
    model = load_model()
    vehicle = VehicleParams.from_model(model)
    mx, _ = put_physics_model(model, *impl)
    rng = np.random.default_rng(0)
    for _ in range(5):
        data = mujoco.MjData(model)
        data.qpos[:3] = rng.uniform(-1, 1, 3)
        q = rng.normal(size=4)
        data.qpos[3:7] = q / np.linalg.norm(q)
        data.qvel[:] = rng.uniform(-2, 2, 6)
        data.ctrl[:] = rng.uniform(0, vehicle.f_max, 4)
        data.xfrc_applied[1] = rng.uniform(-0.01, 0.01, 6)
        dx = mjx.put_data(model, data, impl=impl[0]) if impl[0] == "warp" else mjx.put_data(model, data)
        mujoco.mj_step(model, data)
        dx = jax.jit(mjx.step)(mx, dx)
        np.testing.assert_allclose(np.asarray(dx.qpos), data.qpos, atol=1e-4)
        np.testing.assert_allclose(np.asarray(dx.qvel), data.qvel, atol=1e-4)


@pytest.mark.parametrize("vehicle_name, max_force, max_torque",
                         [("crazyflie", 0.01, 1e-3), ("hummingbird", 0.3, 0.3), ("racer", 0.3, 0.3)])
def test_hand_written_rigid_body_matches_mujoco(vehicle_name, max_force, max_torque):
    """The recipe's physics="rigid_body" (quad_envs.task.rigid_body) against mj_step, on each built-in vehicle."""
    model = load_model(vehicle=vehicle_name)
    vehicle = VehicleParams.from_model(model)
    rng = np.random.default_rng(1)
    for _ in range(5):
        data = mujoco.MjData(model)
        q = rng.normal(size=4)
        data.qpos[:] = np.concatenate([rng.uniform(-1, 1, 3), q / np.linalg.norm(q)])
        data.qvel[:] = rng.uniform(-3, 3, 6)
        ctrl = rng.uniform(0, vehicle.f_max, 4)
        force, torque = rng.uniform(-max_force, max_force, 3), rng.uniform(-max_torque, max_torque, 3)
        data.ctrl[:] = ctrl
        data.xfrc_applied[1] = np.concatenate([force, torque])
        qpos, qvel = rigid_body_step(data.qpos.copy(), data.qvel.copy(), ctrl, np.concatenate([force, torque]), vehicle,
                                     model.opt.timestep, xp=np)
        mujoco.mj_step(model, data)
        np.testing.assert_allclose(qvel, data.qvel, atol=1e-9)
        np.testing.assert_allclose(qpos, data.qpos, atol=1e-9)


def test_nonfinite_env_is_reset_alone(mjx_env):
    reset, step = batched(mjx_env, fixed_traj_id=0)
    b = reset(jax.random.PRNGKey(0), 3)
    qvel = b.env.qvel.at[1, 0].set(jnp.nan)
    b = b._replace(env=b.env._replace(qvel=qvel))
    hover = jnp.asarray(CTBRController.from_model().hover_action(), jnp.float32)
    b = step(b, jnp.tile(hover, (3, 1)))
    assert bool(b.env.terminated[1]) and bool(b.env.metrics["nonfinite_state"][1])
    assert not bool(b.env.terminated[0]) and not bool(b.env.terminated[2])
    assert np.all(np.isfinite(np.asarray(b.env.obs))) and np.all(np.isfinite(np.asarray(b.env.qvel)))
    assert int(b.env.task.step[1]) == 0 and int(b.env.task.step[0]) == 1
    b2 = step(b, jnp.tile(hover, (3, 1)))
    np.testing.assert_allclose(np.asarray(b2.env.obs[1]), np.asarray(b2.env.obs[0]), atol=1e-6)


def test_nonfinite_actions_are_safe_in_mjx(mjx_env):
    reset, step = batched(mjx_env, fixed_traj_id=0)
    b = reset(jax.random.PRNGKey(0), 2)
    a = jnp.array([[jnp.nan, jnp.inf, -jnp.inf, 1e30], [0.0, 0.0, 0.0, 0.0]], jnp.float32)
    b = step(b, a)
    assert np.all(np.isfinite(np.asarray(b.env.obs)))
    assert bool(b.env.metrics["nonfinite_action"][0]) and not bool(b.env.metrics["nonfinite_action"][1])


def test_trajectories_padded_and_drawn_per_env():
    env = MjxQuadTrack(["line_x", "circle", "swirl"])
    assert env.table.points.shape[0] == 3 and env.table.points.shape[1] == 100
    np.testing.assert_array_equal(np.asarray(env.table.n_points), [10, 30, 100])
    reset, _ = batched(env)
    b = reset(jax.random.PRNGKey(3), 64)
    assert len(set(np.asarray(b.env.traj_id).tolist())) == 3


def test_make_vec_gives_native_batched_env():
    venv = gym.make_vec("QuadTrack-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        trajectory="circle", max_steps=5)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 19) and venv.single_observation_space.shape == (19,)
    hover = CTBRController.from_model().hover_action().astype(np.float32)
    for t in range(5):
        obs, rew, term, trunc, infos = venv.step(np.tile(hover, (3, 1)))
    assert trunc.all() and not term.any()
    assert infos["_final_obs"].all() and infos["final_obs"].shape == (3, 19)
    assert np.all(infos["episode_length"] == 5)
    np.testing.assert_allclose(obs, np.tile(obs[0], (3, 1)))  # all restarted at the first point


def test_sb3_adapter_follows_vecenv_contract():
    pytest.importorskip("stable_baselines3")
    from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(2, trajectory="circle", max_steps=4)
    obs = venv.reset()
    assert obs.shape == (2, 19)
    hover = CTBRController.from_model().hover_action().astype(np.float32)
    for t in range(4):
        obs, rew, done, infos = venv.step(np.tile(hover, (2, 1)))
    assert done.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (19,)
        assert info["episode"]["l"] == 4
        assert info["random_start"] is False  # random starts are off by default
    assert "reward_proximity" in venv.last_metrics
    # with random starts on, the info of an ending episode says whether it began at a random point
    # (the training log leaves those out of its completion rate)
    venv = make_sb3_vec_env(16, trajectory="circle", max_steps=2, random_start=0.5)
    venv.reset()
    flags = [venv.step(np.tile(hover, (16, 1)))[3] for _ in range(2)][-1]
    flags = [info["random_start"] for info in flags]
    assert any(flags) and not all(flags)


def test_rigid_body_env_matches_mjx_env_rollout(mjx_env):
    """The benchmark's hand-written ceiling flies the same 100-step episode as MJX."""
    rb = MjxQuadTrack(["circle"], physics="rigid_body", max_steps=MAX_STEPS)
    acts = action_sequences(2, 100)
    out = []
    for env in (mjx_env, rb):
        reset, step = batched(env, fixed_traj_id=0)
        b = reset(jax.random.PRNGKey(0), 2)
        for t in range(100):
            b = step(b, jnp.asarray(acts[t]))
        out.append(np.asarray(b.env.obs))
    np.testing.assert_allclose(out[0], out[1], atol=1e-3)


def test_cpu_and_mjx_agree_with_domain_randomisation_in_timed_mode():
    """Every DR effect at a non-nominal value (the MJX env takes the CPU env's draw; the
    observation noise is off, being per-step random numbers), timed reference at 0.5 m/s, with
    the across-track and body-rate terms weighted."""
    from quad_envs.task.randomization import DRConfig

    cfg = DRConfig(mass_scale=(1.15, 1.15), inertia_scale=(0.85, 0.85), thrust_scale=(0.93, 0.93),
                   drag_scale=(2.5, 2.5), motor_tau=(0.02, 0.02), action_delay=(2, 2), wind_force=(0.05, 0.05),
                   push_force=(0.2, 0.2), push_steps=10, push_window=(20, 20))
    kw = dict(max_steps=MAX_STEPS, domain_randomization=cfg, reference_mode="timed", reference_speed=0.5,
              reward_scales={"timed.across_track": -20.0, "timed.body_rate": -0.01})
    cpu = QuadTrackEnv(trajectory="circle", **kw)
    cpu_obs, info0 = cpu.reset(seed=0)
    env = MjxQuadTrack(["circle"], **kw)
    s = env.reset(jax.random.PRNGKey(0), 0, cpu._dr_state.params)
    np.testing.assert_allclose(np.asarray(s.obs), cpu_obs, atol=1e-6)
    step = jax.jit(env.step)
    acts = action_sequences(1, 60)[:, 0]
    for t, a in enumerate(acts):
        s = step(s, jnp.asarray(a))
        obs, r, term, trunc, info = cpu.step(a)
        np.testing.assert_allclose(np.asarray(s.obs), obs, atol=OBS_ATOL, err_msg=str(t))
        assert float(s.reward) == pytest.approx(r, rel=REWARD_RTOL, abs=REWARD_ATOL), t
        assert bool(s.terminated) == term and bool(s.truncated) == trunc, t
        assert float(s.metrics["tracking_error"]) == pytest.approx(info["tracking_error"], abs=OBS_ATOL), t
        if term or trunc:  # the CPU env refuses a step after the end (it falls below the floor at step 40)
            break
    assert t >= 30  # the push (steps 20-29) lies inside the compared flight
    assert info0["dr_push_start"] == 20 and info0["reference_speed"] == 0.5 and info0["dr_action_delay"] == 2


@pytest.mark.parametrize("mode", ["waypoints", "timed"])
def test_cpu_and_mjx_agree_on_the_error_integral_under_wind(mode):
    """observe_error_integral: 3 more entries (before the mode flag), the same on both runtimes."""
    from quad_envs.task.observation import ObsLayout

    from quad_envs.task.randomization import DRConfig

    kw = dict(max_steps=MAX_STEPS, domain_randomization=DRConfig(wind_force=(0.05, 0.05)), reference_mode=mode,
              reference_speed=0.5, observe_error_integral=True, observe_previous_target=True, observe_reference_mode=True)
    cpu = QuadTrackEnv(trajectory="circle", **kw)
    cpu_obs, _ = cpu.reset(seed=0)
    layout = ObsLayout.from_task(cpu.config.task)
    assert cpu_obs.shape == (26,) and layout.error_integral == slice(22, 25)
    np.testing.assert_array_equal(cpu_obs[22:25], 0.0)
    env = MjxQuadTrack(["circle"], **kw)
    s = env.reset(jax.random.PRNGKey(0), 0, cpu._dr_state.params)
    obs = hover_on_both_runtimes(env, s, cpu, 60)
    assert np.abs(obs[22:25]).max() > 0.05  # the wind pushed the hovering drone off the reference


@pytest.mark.parametrize("mode", ["waypoints", "timed"])
def test_cpu_and_mjx_agree_on_the_previous_action_under_an_action_delay(mode):
    """observe_previous_action: 4 more entries after the error integral, the commanded action
    (not the delayed one), the same on both runtimes; zeros at reset."""
    from quad_envs.task.observation import ObsLayout
    from quad_envs.task.randomization import DRConfig

    kw = dict(max_steps=MAX_STEPS, domain_randomization=DRConfig(action_delay=(2, 2), motor_tau=(0.02, 0.02)),
              reference_mode=mode, reference_speed=0.5, observe_previous_action=True, observe_error_integral=True,
              observe_previous_target=True)
    cpu = QuadTrackEnv(trajectory="circle", **kw)
    cpu_obs, _ = cpu.reset(seed=0)
    sl = ObsLayout.from_task(cpu.config.task).previous_action
    assert cpu_obs.shape == (29,) and sl == slice(25, 29)
    np.testing.assert_array_equal(cpu_obs[sl], 0.0)
    env = MjxQuadTrack(["circle"], **kw)
    s = env.reset(jax.random.PRNGKey(0), 0, cpu._dr_state.params)
    np.testing.assert_allclose(np.asarray(s.obs), cpu_obs, atol=1e-6)
    step = jax.jit(env.step)
    for t, a in enumerate(action_sequences(1, 40)[:, 0]):
        s = step(s, jnp.asarray(a))
        obs, *_ = cpu.step(a)
        np.testing.assert_allclose(np.asarray(s.obs), obs, atol=OBS_ATOL, err_msg=str(t))
        np.testing.assert_allclose(obs[sl], np.clip(a, -1.0, 1.0), atol=1e-6)  # this step's, not the delayed one


def test_cpu_and_mjx_agree_on_the_feed_forward_entries():
    """observe_feed_forward (timed): the schedule's velocity and acceleration, the same on both
    runtimes from reset on, through the speed-up and the circle's turn."""
    from quad_envs.task.observation import ObsLayout

    # 1.525 m/s: the speed-up (5 m/s^2) ends between two steps; at a step the float32 and float64
    # clocks may see either side of the acceleration's jump from 5 to 0 m/s^2
    kw = dict(max_steps=MAX_STEPS, reference_mode="timed", reference_speed=1.525, observe_feed_forward=True,
              observe_previous_target=True, observe_reference_mode=True)
    cpu = QuadTrackEnv(trajectory="circle", **kw)
    cpu_obs, _ = cpu.reset(seed=0)
    sl = ObsLayout.from_task(cpu.config.task).feed_forward
    assert cpu_obs.shape == (29,) and sl == slice(22, 28)
    env = MjxQuadTrack(["circle"], **kw)
    s = env.reset(jax.random.PRNGKey(0), 0)  # no DR, no reset noise: the same start
    np.testing.assert_allclose(np.asarray(s.obs), cpu_obs, atol=1e-6)
    obs = hover_on_both_runtimes(env, s, cpu, 40)
    assert np.abs(obs[sl][:3]).max() > 0.3  # flying at 1.5 m/s (x 0.5 observed)


def test_cpu_and_mjx_agree_on_the_schedule_past_the_end(tmp_path):
    """observe_schedule_past_end (timed): the observed points that go on past the last waypoint
    are the same on both runtimes (the last segment here is along +y, 0.4 m)."""
    from quad_envs.task.config import EnvConfig, TaskConfig
    from quad_envs.task.observation import ObsLayout

    path = tmp_path / "turn.csv"
    path.write_text("x,y,z\n0,0,1\n0.3,0,1\n0.3,0.4,1\n")
    kw = dict(config=EnvConfig(task=TaskConfig(corridor_radius=5.0)), max_steps=MAX_STEPS, reference_mode="timed",
              reference_speed=1.0, reference_accel=math.inf, observe_schedule_past_end=True)
    cpu = QuadTrackEnv(trajectory=str(path), **kw)
    cpu_obs, _ = cpu.reset(seed=0)
    env = MjxQuadTrack([str(path)], **kw)
    s = env.reset(jax.random.PRNGKey(0), 0)
    np.testing.assert_allclose(np.asarray(s.obs), cpu_obs, atol=1e-6)
    obs = hover_on_both_runtimes(env, s, cpu, 65)  # the schedule ends at step 70
    last_point = obs[ObsLayout.from_task(cpu.config.task).targets][-3:] * 3.0 + cpu.state().pos
    np.testing.assert_allclose(last_point, [0.3, 0.4 + 0.25, 1.0], atol=1e-4)  # 0.65 s + 0.3 s ahead = 0.95 m


@pytest.mark.parametrize("dr_preset", [None, "train"])
def test_a_batch_step_keeps_the_batch_types_so_the_rollout_compiles_once(dr_preset):
    """Every leaf of the batch keeps its shape, dtype and weak type over a step: a leaf typed
    weakly at reset and strongly after a step (the DR motor state did) makes the jitted rollout
    and update compile twice, about 30 s each on the 2-core CPU and most of a short GPU run."""
    env = MjxQuadTrack(["circle", "line_x"], max_steps=5, physics="rigid_body", domain_randomization=dr_preset,
                       reference_mode="timed", observe_feed_forward=True, observe_previous_action=True,
                       observe_error_integral=True)
    reset, step = batched(env)
    b0 = reset(jax.random.PRNGKey(0), 4)
    b1 = step(b0, jnp.zeros((4, 4), jnp.float32))

    def types(tree):
        return jax.tree.map(lambda x: (jnp.shape(x), jnp.result_type(x), getattr(x, "weak_type", False)), tree)

    before, after = jax.tree_util.tree_flatten_with_path(types(b0))[0], jax.tree_util.tree_flatten_with_path(types(b1))[0]
    assert len(before) == len(after)
    changed = [jax.tree_util.keystr(p) for (p, a), (_, b) in zip(before, after) if a != b]
    assert not changed, f"leaves whose type changes over a step: {changed}"


def test_batch_draws_procedural_paths_in_the_jitted_reset_and_auto_reset():
    from quad_envs.dataset.procedural import max_points

    env = MjxQuadTrack("procedural", max_steps=5, physics="rigid_body")  # the pool logic, not the physics
    assert env.table.names == ("procedural",) and env.table.points.shape[1] == max_points()
    reset, step = batched(env)
    b = reset(jax.random.PRNGKey(0), 4)
    first = np.asarray(b.env.path[0])
    assert len({p.tobytes() for p in first}) == 4  # four different paths
    n = np.asarray(b.env.path[1])
    assert (n >= 2).all() and (n <= max_points()).all()
    np.testing.assert_allclose(first[:, 0, :2], 0.0, atol=1e-6)
    hover = jnp.tile(jnp.asarray(CTBRController.from_model().hover_action(), jnp.float32), (4, 1))
    for _ in range(5):
        b = step(b, hover)
    assert bool(b.env.truncated.all())  # all reset in this step, each onto a new path
    second = np.asarray(b.env.path[0])
    assert all(not np.array_equal(a, c) for a, c in zip(first, second))
    assert len({p.tobytes() for p in second}) == 4  # the pool holds >= 16 paths: no sharing here
    np.testing.assert_allclose(np.asarray(b.env.qpos[:, :3]), second[:, 0], atol=1e-6)  # started at point 0


def test_a_dr_curriculum_draws_from_the_start_ranges_at_level_0_and_the_end_ranges_at_level_1():
    from quad_envs.runtimes.mjx_mixed import with_dr_level

    cur = MjxQuadTrack("circle", physics="rigid_body", domain_randomization="train", dr_curriculum_end="eval")
    train = MjxQuadTrack("circle", physics="rigid_body", domain_randomization="train")
    ev = MjxQuadTrack("circle", physics="rigid_body", domain_randomization="eval")
    key = jax.random.PRNGKey(4)
    for level, plain in ((0.0, train), (1.0, ev)):  # the same key: the same episode as the plain env's
        a, b = cur.reset(key, dr_level=level), plain.reset(key)
        np.testing.assert_allclose(a.obs, b.obs, rtol=1e-6, atol=1e-7)  # the observation noise's stds follow
        for name in a.dr.params._fields:
            np.testing.assert_allclose(getattr(a.dr.params, name), getattr(b.dr.params, name), rtol=1e-6)
        a, b = cur.step(a, jnp.zeros(4)), plain.step(b, jnp.zeros(4))
        np.testing.assert_allclose(a.obs, b.obs, rtol=1e-5, atol=1e-6)
    # in the batch: auto-resets draw at the level the learner set (zero actions crash every env)
    reset, step = batched(cur)
    batch = reset(jax.random.PRNGKey(0), 64)
    drag = lambda bt: np.asarray(bt.env.dr.params.drag_scale)  # noqa: E731
    assert (0.5 <= drag(batch)).all() and (drag(batch) <= 2.0).all()
    batch = jax.jit(with_dr_level)(batch, jnp.float32(1.0))
    for _ in range(300):
        batch = step(batch, jnp.zeros((64, 4)))
    np.testing.assert_array_equal(np.asarray(batch.env.dr_level), 1.0)
    assert ((drag(batch) < 0.5) | (drag(batch) > 2.0)).any() and (np.asarray(batch.env.dr.params.action_delay) == 2).any()
    with pytest.raises(ValueError, match="push_steps"):
        MjxQuadTrack("circle", physics="rigid_body", domain_randomization="train", dr_curriculum_end="eval,push_steps=5")

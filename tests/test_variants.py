"""Task variants: procedural paths, domain randomisation, the timed reference (CPU side).

The CPU-vs-MJX parity of the variants is in tests/test_mjx.py.
"""

import dataclasses
import math
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from quad_envs import trajectories
from quad_envs.dataset import resolve_trajectories, split_pool
from quad_envs.dataset.procedural import FAMILIES, N_UNIFORMS, ProceduralConfig, draw, max_points, procedural_path
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task import randomization as dr
from quad_envs.task.config import make_config
from quad_envs.task.control import CTBRController
from quad_envs.task.observation import ObsLayout
from quad_envs.task.timed import SCHEDULE_DT


@pytest.fixture(scope="module")
def draws():
    rng = np.random.default_rng(0)
    return [draw(rng) for _ in range(1000)]


def test_procedural_paths_respect_their_bounds_over_1000_draws(draws):
    cfg = ProceduralConfig()
    assert {f for _, f in draws} == set(FAMILIES)
    for points, family in draws:
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        assert points[:, 2].min() >= cfg.z_min - 1e-9 > 0.8 and points[:, 2].max() <= cfg.z_max + 1e-9, family
        # arc spacing is in [0.05, 0.25]; a chord is shorter only across a corner of the lines family
        assert chords.max() <= cfg.spacing_max + 1e-9 and chords.min() >= 0.7 * cfg.spacing_min, family
        assert 0.95 * cfg.length_min <= chords.sum() <= cfg.length_max, family
        assert np.allclose(points[0, :2], 0.0) and len(points) <= max_points(cfg)


def test_procedural_never_reproduces_a_held_out_or_common_trajectory(draws):
    protected = sorted(set(trajectories.names("held_out")) | set(trajectories.names("common")))
    for name in protected:
        ref = trajectories.load(name).points
        for points, _ in draws[:300]:
            # the farthest reference point from the drawn path: > 5 cm means not the same path
            assert cKDTree(points).query(ref)[0].max() > 0.05, name


def test_procedural_numpy_and_jax_give_the_same_path():
    jax = pytest.importorskip("jax")
    jnp = jax.numpy
    u = np.random.default_rng(3).uniform(size=(4, N_UNIFORMS))
    u[:, 0] = (np.arange(4) + 0.5) / 4  # one of each family
    p_all, n_all, f_all = jax.jit(jax.vmap(lambda v: procedural_path(v, xp=jnp)))(jnp.asarray(u, jnp.float32))
    for fam, row in enumerate(u):
        p_np, n_np, f_np = procedural_path(row, xp=np)
        p_j, n_j, f_j = p_all[fam], n_all[fam], f_all[fam]
        assert int(n_np) == int(n_j) and int(f_np) == int(f_j) == fam
        np.testing.assert_allclose(np.asarray(p_j)[: int(n_np)], p_np[: int(n_np)], atol=2e-3)


def test_the_numpy_draw_takes_sin_cos_and_atan2_from_the_c_library_bit_for_bit():
    """numpy's SIMD sin, cos and arctan2 differ in the last bit between CPUs (AVX-512 or not),
    which moved a path of the procedural test set by 1 mm on an Intel Xeon; its digests are
    pinned (tests/test_versioning.py), so the numpy draw uses the C library's functions."""
    from quad_envs.dataset.procedural import LIBM_NUMPY

    rng = np.random.default_rng(0)
    x, y = rng.uniform(-40.0, 40.0, 20_000), rng.uniform(-3.0, 3.0, 20_000)
    assert LIBM_NUMPY.sin(x).tolist() == [math.sin(v) for v in x.tolist()]
    assert LIBM_NUMPY.cos(x).tolist() == [math.cos(v) for v in x.tolist()]
    assert LIBM_NUMPY.arctan2(y, x).tolist() == [math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())]
    assert LIBM_NUMPY.sin(np.float64(0.5)).shape == () and LIBM_NUMPY.sin(x.reshape(100, 200)).shape == (100, 200)
    assert LIBM_NUMPY.stack is np.stack  # the rest is numpy


def test_procedural_specs_resolve_and_reset_a_fresh_path():
    assert resolve_trajectories("procedural") == ["procedural"]
    fixed, fraction = split_pool(resolve_trajectories("train+procedural"))
    assert fixed == trajectories.names("train") and fraction == 0.5
    env = QuadTrackEnv(trajectories="procedural")
    a = env.reset(seed=1)[1]["trajectory"], env.trajectory.points.copy()
    b = env.reset(seed=2)[1]["trajectory"], env.trajectory.points.copy()
    again = env.reset(seed=1)[1]["trajectory"], env.trajectory.points.copy()
    assert a[0] == b[0] == "procedural" and not np.array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[1], again[1])


def test_dr_draws_lie_in_their_ranges_and_repeat_from_the_seed():
    cfg = dr.DR_PRESETS["eval"]
    rng = np.random.default_rng(0)
    params = [dr.draw_params(rng.uniform(size=dr.N_DR_UNIFORMS), cfg, xp=np) for _ in range(500)]
    for name in ("mass_scale", "inertia_scale", "thrust_scale", "drag_scale", "motor_tau"):
        v = np.array([getattr(p, name) for p in params])
        lo, hi = getattr(cfg, name)
        assert lo <= v.min() and v.max() <= hi and v.max() - v.min() > 0.8 * (hi - lo), name
    assert {int(p.action_delay) for p in params} == {0, 1, 2}
    wind = np.array([np.linalg.norm(p.wind) for p in params])
    assert wind.max() <= cfg.wind_force[1] + 1e-12
    env = QuadTrackEnv(trajectory="circle", domain_randomization="eval")
    i1, i2 = env.reset(seed=5)[1], env.reset(seed=5)[1]
    assert i1 == i2 and "dr_mass_scale" in i1 and i1 != env.reset(seed=6)[1]


def test_a_curriculum_draw_moves_every_range_end_linearly_from_start_to_end():
    train, ev = dr.DR_PRESETS["train"], dr.DR_PRESETS["eval"]
    rng = np.random.default_rng(1)
    for _ in range(200):
        u = rng.uniform(size=dr.N_DR_UNIFORMS)
        for level, cfg in ((0.0, train), (1.0, ev)):  # the ends are the plain draws, exactly
            for got, want in zip(dr.draw_params_between(u, train, ev, level, xp=np), dr.draw_params(u, cfg, xp=np)):
                np.testing.assert_array_equal(got, want)
    # halfway: the draw of the ranges halfway, the delay's included ((0, 0) -> (0, 2) passes (0, 1))
    start = dataclasses.replace(train, action_delay=(0, 0))
    middle = dr.DRConfig(**{name: tuple((a + b) / 2 for a, b in zip(getattr(start, name), getattr(ev, name)))
                            for name in dr.RANGED if name not in ("action_delay", "push_window")},
                         action_delay=(0, 1), push_window=ev.push_window)
    delays = set()
    for _ in range(200):
        u = rng.uniform(size=dr.N_DR_UNIFORMS)
        got, want = dr.draw_params_between(u, start, ev, 0.5, xp=np), dr.draw_params(u, middle, xp=np)
        for name, g, w in zip(dr.DRParams._fields, got, want):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-15, err_msg=name)
        delays.add(int(got.action_delay))
    assert delays == {0, 1}


def test_eval_ranges_contain_the_train_ranges():
    train, ev = dr.DR_PRESETS["train"], dr.DR_PRESETS["eval"]
    for name in ("mass_scale", "inertia_scale", "thrust_scale", "drag_scale", "motor_tau", "action_delay",
                 "wind_force", "push_force"):
        (tl, th), (el, eh) = getattr(train, name), getattr(ev, name)
        assert el <= tl and th <= eh and (el < tl or th < eh), name


def _episode(env, seed, steps=150):
    hover = CTBRController.from_model().hover_action()
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(hover + 0.05 * rng.standard_normal(4))
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return out


def test_nominal_dr_equals_no_dr_bit_for_bit():
    plain = _episode(QuadTrackEnv(trajectory="circle"), 3)
    nominal = _episode(QuadTrackEnv(trajectory="circle", domain_randomization=dr.DRConfig()), 3)
    assert len(plain) == len(nominal)
    for a, b in zip(plain, nominal):
        np.testing.assert_array_equal(a, b)
    heavy = _episode(QuadTrackEnv(trajectory="circle", domain_randomization=dr.DRConfig(mass_scale=(1.2, 1.2))), 3)
    assert not np.array_equal(plain[5], heavy[5])  # a real draw changes the flight


def test_mass_scale_changes_the_hover_acceleration_as_physics_says():
    # with 20 % more mass the hover thrust leaves a = g (1 / 1.2 - 1) downwards
    env = QuadTrackEnv(trajectory="circle", domain_randomization=dr.DRConfig(mass_scale=(1.2, 1.2)))
    env.reset(seed=0)
    env.step(CTBRController.from_model().hover_action())
    expected = 9.81 * (1 / 1.2 - 1.0) * env.ctrl_dt
    assert env.state().vel[2] == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("accel", [math.inf, 5.0])
def test_timed_targets_advance_at_the_commanded_speed(accel):
    from quad_envs.task.config import EnvConfig, TaskConfig

    # A wide corridor: the hovering drone falls 0.5 m behind the schedule within 60 steps, which
    # would end the episode (and a step after the end is refused).
    wide = EnvConfig(task=TaskConfig(corridor_radius=5.0))
    env = QuadTrackEnv(trajectory="line_xy", config=wide, reference_mode="timed", reference_speed=1.5,
                       reference_accel=accel)
    obs, info = env.reset(seed=0)
    assert info["reference_speed"] == 1.5
    start = env.trajectory.points[0]
    hover = CTBRController.from_model().hover_action()
    for k in range(1, 61):
        obs, *_ = env.step(hover)
        t = k * env.ctrl_dt
        pos = env.state().pos
        first = obs[:3] * 3.0 + pos  # first observed schedule point, 0.1 s ahead
        arc = np.linalg.norm(first - start)  # line_xy is straight
        second = obs[3:6] * 3.0 + pos
        gap = np.linalg.norm(second - first)
        if accel == math.inf:  # full speed from t = 0
            assert arc == pytest.approx(1.5 * (t + SCHEDULE_DT), abs=1e-5)
            assert gap == pytest.approx(1.5 * SCHEDULE_DT, abs=1e-5)
        elif t + 2 * SCHEDULE_DT <= 1.5 / accel:  # speeding up from rest at 5 m/s^2 for 0.3 s
            assert arc == pytest.approx(0.5 * accel * (t + SCHEDULE_DT) ** 2, abs=1e-5)
            assert gap == pytest.approx(0.5 * accel * ((t + 2 * SCHEDULE_DT) ** 2 - (t + SCHEDULE_DT) ** 2), abs=1e-5)
        elif t >= 1.5 / accel:  # then at 1.5 m/s, 0.15 s x 1.5 m/s behind the unramped schedule
            assert arc == pytest.approx(1.5 * (t + SCHEDULE_DT) - 1.5**2 / (2 * accel), abs=1e-5)
            assert gap == pytest.approx(1.5 * SCHEDULE_DT, abs=1e-5)


def test_the_feed_forward_entries_are_the_schedules_velocity_and_acceleration():
    """observe_feed_forward: on a straight line the velocity ramps at reference_accel along the
    line, then holds; on the circle the acceleration is centripetal, v^2 / R; before the mode
    flag; zeros on waypoints."""
    from quad_envs.task.config import EnvConfig, TaskConfig
    from quad_envs.task.observation import FEED_FORWARD_ACCEL_SCALE

    wide = EnvConfig(task=TaskConfig(corridor_radius=5.0))  # the hovering drone falls behind
    env = QuadTrackEnv(trajectory="line_xy", config=wide, reference_mode="timed", reference_speed=1.5,
                       observe_feed_forward=True, observe_reference_mode=True)
    obs, _ = env.reset(seed=0)
    layout = ObsLayout.from_task(env.config.task)
    sl = layout.feed_forward
    assert sl == slice(19, 25) and obs.shape == (26,) and obs[-1] == 1.0
    pts = env.trajectory.points
    along = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
    hover = CTBRController.from_model().hover_action()

    def split(o):
        return o[sl][:3] / layout.vel_scale, o[sl][3:] / FEED_FORWARD_ACCEL_SCALE

    v, a = split(obs)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)  # from rest
    np.testing.assert_allclose(a, 5.0 * along, atol=1e-5)
    for k in range(1, 41):
        obs, *_ = env.step(hover)
        t = k * env.ctrl_dt
        v, a = split(obs)
        np.testing.assert_allclose(v, min(5.0 * t, 1.5) * along, atol=1e-5, err_msg=str(k))
        if abs(t - 0.3) > 1e-9:  # at the speed-up's end (0.3 s) either side of the jump is right
            np.testing.assert_allclose(a, (5.0 if t < 0.3 else 0.0) * along, atol=1e-4, err_msg=str(k))

    env = QuadTrackEnv(trajectory="circle", config=wide, reference_mode="timed", reference_speed=1.0,
                       reference_accel=math.inf, observe_feed_forward=True)
    pts = env.trajectory.points
    radius = np.linalg.norm(pts - pts.mean(axis=0), axis=1).mean()
    env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(hover)
    v, a = split(obs)
    assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-6)
    assert np.linalg.norm(a) == pytest.approx(1.0 / radius, rel=0.05) and abs(a @ v) < 0.1 * np.linalg.norm(a)
    pos = env.state().pos
    assert a @ (pts.mean(axis=0) - pos) > 0  # towards the centre
    env = QuadTrackEnv(trajectory="circle", observe_feed_forward=True)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(hover)
    np.testing.assert_array_equal(obs[-6:], 0.0)
    with pytest.raises(ValueError, match="observe_feed_forward must be"):
        QuadTrackEnv(trajectory="circle", observe_feed_forward=1)


def test_timed_reference_accel_is_validated():
    with pytest.raises(ValueError, match="reference_accel must be a number > 0"):
        QuadTrackEnv(trajectory="line_x", reference_mode="timed", reference_accel=0.0)


def test_timed_episode_completes_when_the_schedule_ends(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("x,y,z\n0,0,1\n0.1,0,1\n0.2,0,1\n")
    env = QuadTrackEnv(trajectory=str(path), reference_mode="timed", reference_speed=1.0)
    env.reset(seed=0)
    for k in range(1, 40):
        *_, term, trunc, info = env.step(CTBRController.from_model().hover_action())
        if term or trunc:
            break
    assert term and info["completed"] and not info["out_of_corridor"]
    assert k == 30  # 0.1 m while speeding up to 1 m/s at 5 m/s^2 (0.2 s), then 0.1 m at 1 m/s


def test_the_schedule_past_the_end_goes_on_along_the_last_segment(tmp_path):
    """observe_schedule_past_end: the observed schedule points leave the last waypoint along the
    last segment (+y here) at the schedule's speed instead of stopping on it; the proximity term,
    a sum over them, follows them; until they reach it nothing changes, and the tracking error,
    the other terms and completion never do."""
    from quad_envs.task.config import EnvConfig, TaskConfig

    path = tmp_path / "turn.csv"
    path.write_text("x,y,z\n0,0,1\n0.3,0,1\n0.3,0.4,1\n")  # 0.7 m, the last segment along +y
    wide = EnvConfig(task=TaskConfig(corridor_radius=5.0))  # the hovering drone falls behind
    kw = dict(trajectory=str(path), config=wide, reference_mode="timed", reference_speed=1.0, reference_accel=math.inf)
    envs = [QuadTrackEnv(**kw), QuadTrackEnv(**kw, observe_schedule_past_end=True)]
    targets = ObsLayout.from_task(envs[1].config.task).targets
    hover = CTBRController.from_model().hover_action()
    outs = [env.reset(seed=0) for env in envs]
    last, ahead_seen = np.array([0.3, 0.4, 1.0]), 0
    for k in range(1, 80):
        outs = [env.step(hover) for env in envs]
        (obs0, r0, term0, _, info0), (obs1, r1, term1, _, info1) = outs
        same = ("tracking_error", "completed", "reward_on_schedule", "reward_schedule_error", "reward_crash")
        assert term0 == term1 and all(info0[key] == info1[key] for key in same)
        pos = envs[1].state().pos
        proximity = [sum(1.0 / (1.0 + np.sum((q - pos) ** 2)) for q in o[targets].reshape(-1, 3) * 3.0 + pos)
                     for o in (obs0, obs1)]
        assert (info0["reward_proximity"], info1["reward_proximity"]) == pytest.approx(proximity, abs=1e-5)  # float32 obs
        assert r1 - r0 == pytest.approx(proximity[1] - proximity[0], abs=1e-5)  # proximity follows the points
        for j, (q0, q1) in enumerate(zip(obs0[targets].reshape(-1, 3) * 3.0 + pos, obs1[targets].reshape(-1, 3) * 3.0 + pos)):
            over = k * envs[1].ctrl_dt + (j + 1) * SCHEDULE_DT - 0.7  # arc length past the end (m), at 1 m/s
            if over <= 1e-9:
                np.testing.assert_allclose(q1, q0, atol=1e-5, err_msg=f"step {k} point {j}")
            else:
                np.testing.assert_allclose(q0, last, atol=1e-5)  # the default stops on it
                np.testing.assert_allclose(q1, last + [0.0, over, 0.0], atol=1e-5, err_msg=f"step {k} point {j}")
                ahead_seen += 1
        if term0:
            break
    # 0.7 m at 1 m/s: 70 steps, or 71 as the float sums round
    assert term0 and info0["completed"] and k in (70, 71) and ahead_seen == sum(k - 40 - 10 * j for j in range(3))
    with pytest.raises(ValueError, match="observe_schedule_past_end must be"):
        QuadTrackEnv(trajectory="circle", observe_schedule_past_end="yes")


@pytest.mark.parametrize("kwargs, message", [
    (dict(reference_speed=-1.0), "positive"),
    (dict(reference_speed=(3.0, 1.0)), "inverted"),
    (dict(reference_mode="sprint"), "reference_mode"),
    (dict(domain_randomization="wild"), "domain_randomization"),
    (dict(domain_randomization=None), None),
])
def test_bad_variant_values_get_clear_errors(kwargs, message):
    if message is None:
        make_config(**kwargs)
        return
    with pytest.raises(ValueError, match=message):
        make_config(**kwargs)


def test_bad_dr_ranges_get_clear_errors():
    with pytest.raises(ValueError, match="inverted"):
        dr.DRConfig(mass_scale=(1.2, 0.8))
    with pytest.raises(ValueError, match="motor_tau"):
        dr.DRConfig(motor_tau=(-0.01, 0.0))
    with pytest.raises(ValueError, match="whole steps"):
        dr.DRConfig(action_delay=(0, 1.5))


def test_a_dr_spec_changes_named_fields_of_a_preset_and_names_a_bad_item():
    spec = dr.resolve_dr("train, wind_force=0:0.06, obs_noise_pos=0.004")
    assert spec == dataclasses.replace(dr.DR_PRESETS["train"], wind_force=(0.0, 0.06), obs_noise_pos=0.004)
    env = QuadTrackEnv(trajectory="circle", domain_randomization="train,wind_force=0.05:0.05")
    env.reset(seed=0)
    assert env._dr.wind_force == (0.05, 0.05)
    for spec, message in [("train,wind=0:1", "'wind=0:1' is not FIELD=VALUE"), ("train,wind_force=0.06", "needs LO:HI"),
                          ("train,action_delay=0:1.5", "needs LO:HI (whole steps)"), ("mild", "got 'mild'"),
                          ("train,wind_force=0.1:0", "inverted")]:
        with pytest.raises(ValueError, match=re.escape(message)):
            dr.resolve_dr(spec)
    with pytest.raises(ValueError, match="push_window"):  # a custom draw must act within the episode
        QuadTrackEnv(trajectory="circle", domain_randomization="train,push_force=0.1:0.1", max_steps=50)


def _check_random_start(points, pos, vel, first, max_speed):
    k = first - 1
    assert 0 <= k <= len(points) - 2
    np.testing.assert_allclose(pos, points[k], atol=1e-6)
    seg = points[k + 1] - points[k]
    speed = np.linalg.norm(vel)
    assert speed <= max_speed + 1e-6
    np.testing.assert_allclose(vel, speed * seg / np.linalg.norm(seg), atol=1e-5)  # along the path


def test_random_start_begins_at_a_waypoint_flying_along_the_path_on_cpu_and_mjx():
    import jax

    from quad_envs.runtimes.mjx_env import MjxQuadTrack

    points = trajectories.load("circle").points
    env = QuadTrackEnv(trajectory="circle", random_start=1.0, random_start_speed=1.5, observe_previous_target=True)
    firsts = []
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        first = info["target_index"]
        _check_random_start(points, env.data.qpos[:3], env.data.qvel[:3], first, 1.5)
        np.testing.assert_allclose(obs[-3:], 0.0, atol=1e-6)  # the previous target is where the drone is
        firsts.append(first)
    assert len(set(firsts)) >= 10  # spread over the path, not one start
    mjx_env = MjxQuadTrack("circle", physics="rigid_body", random_start=1.0, random_start_speed=1.5)
    states = jax.vmap(mjx_env.reset)(jax.random.split(jax.random.PRNGKey(0), 16))
    firsts = np.asarray(states.task.target_idx)
    for i in range(16):
        _check_random_start(points, np.asarray(states.qpos[i, :3]), np.asarray(states.qvel[i, :3]), int(firsts[i]), 1.5)
    assert len(set(firsts.tolist())) >= 8
    assert np.asarray(states.random_start).all()
    # the state says which episodes started at a random point (the training log leaves them out
    # of its completion share): the others start at point 0, at rest
    half = MjxQuadTrack("circle", physics="rigid_body", random_start=0.5, random_start_speed=1.5)
    states = jax.vmap(half.reset)(jax.random.split(jax.random.PRNGKey(1), 64))
    flag = np.asarray(states.random_start)
    assert 10 < flag.sum() < 54
    assert (np.asarray(states.task.target_idx)[~flag] == 1).all()
    np.testing.assert_array_equal(np.asarray(states.qvel[~flag, :3]), 0.0)
    assert (np.linalg.norm(np.asarray(states.qvel[flag, :3]), axis=1) > 0).mean() > 0.9
    # the CPU env's step info says the same (only while random starts are on)
    cpu = QuadTrackEnv(trajectory="circle", random_start=0.5)
    seen = set()
    for seed in range(12):
        _, info = cpu.reset(seed=seed)
        step_info = cpu.step(np.zeros(4))[-1]
        seen.add(step_info["random_start"])
        if not step_info["random_start"]:
            assert info["target_index"] == 1
    assert seen == {True, False}
    # probability 0 (the default) is the reference start
    default = QuadTrackEnv(trajectory="circle")
    obs, info = default.reset(seed=0)
    assert info["target_index"] == 1 and "random_start" not in default.step(np.zeros(4))[-1]


@pytest.mark.parametrize("kwargs, message", [
    ({"random_start": 1.5}, "random_start must be a probability"),
    ({"random_start": -0.1}, "random_start must be a probability"),
    ({"random_start_speed": float("nan")}, "random_start_speed must be"),
    ({"random_start": 0.5, "reference_mode": "timed"}, "random_start applies to the waypoint"),
])
def test_bad_random_start_values_get_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_config(**kwargs)


def test_stall_steps_end_a_hovering_episode_as_failed_on_cpu_and_mjx():
    import jax
    import jax.numpy as jnp

    from quad_envs.runtimes.mjx_env import MjxQuadTrack, batched

    hover = np.array([0.0, 0.0, 0.0, 2 * 0.028 * 9.81 / 0.6 - 1])  # collective thrust = weight
    for stall, expect in ((50, 51), (0, None)):
        env = QuadTrackEnv(trajectory="circle", reward_variant="shaped", stall_steps=stall)
        env.reset(seed=0)
        ended = None
        for t in range(120):
            _, _, terminated, truncated, info = env.step(hover)
            if terminated or truncated:
                ended = t + 1
                assert terminated and info["reward_crash"] < 0  # failed, the crash term paid
                break
        assert ended == expect
    reset, step = batched(MjxQuadTrack("circle", physics="rigid_body", reward_variant="shaped", stall_steps=50))
    s = reset(jax.random.PRNGKey(0), 2)
    for t in range(51):
        assert not bool(s.env.terminated.any())
        s = step(s, jnp.tile(jnp.asarray(hover, jnp.float32), (2, 1)))
    assert s.final_length.tolist() == [51, 51]
    with pytest.raises(ValueError, match="stall_steps must be an integer"):
        make_config(stall_steps=-1)


def test_capture_radius_sets_when_a_waypoint_counts_as_reached():
    """Training's --capture-radius: 4 cm short of the first target is reached at 5 cm (the
    benchmark's radius), not at 3 cm; both learners pass the option to their envs."""
    from quad_envs.agents.options import ENV_OPTIONS, TrainOptions

    for radius, reached in ((0.05, True), (0.03, False)):
        env = QuadTrackEnv(trajectory="line_x", capture_radius=radius)
        env.reset(seed=0)
        target = np.asarray(env.trajectory.points[1], dtype=float)
        env.data.qpos[0:3] = target - [0.04, 0.0, 0.0]
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 2 * 0.028 * 9.81 / 0.6 - 1]))
        assert abs(info["distance_to_target"] - 0.04) < 2e-3
        assert info["captured"] is reached and info["target_index"] == (2 if reached else 1)
    assert "capture_radius" in ENV_OPTIONS and TrainOptions(capture_radius=0.03).env_kwargs()["capture_radius"] == 0.03
    assert TrainOptions().capture_radius == make_config().task.capture_radius
    for bad in (0.0, 0.5, float("nan"), True):
        with pytest.raises(ValueError, match="capture_radius must be a number in"):
            make_config(capture_radius=bad)


@pytest.mark.parametrize("mode, flag", [("waypoints", 0.0), ("timed", 1.0)])
def test_observed_reference_mode_is_one_entry_that_dr_noise_leaves_alone(mode, flag):
    plain = QuadTrackEnv(trajectory="circle", reference_mode=mode)
    env = QuadTrackEnv(trajectory="circle", reference_mode=mode, observe_reference_mode=True, domain_randomization="eval")
    assert env.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    obs, _ = env.reset(seed=0)
    hover = CTBRController.from_model().hover_action()
    for _ in range(5):
        assert obs[-1] == flag  # exactly: the observation noise adds nothing to it
        obs, *_ = env.step(hover)


def test_given_reward_weights_of_the_same_name_weight_the_timed_terms():
    env = QuadTrackEnv(trajectory="circle", reference_mode="timed", reward_variant="shaped",
                       reward_scales={"proximity": 0.0, "crash": -50.0})
    env.reset(seed=0)
    _, reward, *_, info = env.step(CTBRController.from_model().hover_action())
    terms = {k[len("reward_"):]: v for k, v in info.items() if k.startswith("reward_")}
    assert set(terms) == {"proximity", "on_schedule", "schedule_error", "yaw", "across_track", "body_rate", "crash"}
    assert terms["schedule_error"] == terms["yaw"] == terms["across_track"] == terms["body_rate"] == 0.0
    assert terms["proximity"] == 0.0 and terms["crash"] == 0.0 and terms["on_schedule"] > 0.5
    for _ in range(400):  # hovering, the drone falls behind the schedule and leaves the corridor
        _, reward, term, _, info = env.step(CTBRController.from_model().hover_action())
        if term:
            break
    assert term and info["out_of_corridor"]
    assert info["reward_crash"] == -50.0 and reward == pytest.approx(info["reward_on_schedule"] - 50.0, abs=1e-6)


def test_the_error_integral_is_the_low_pass_of_the_error_vector():
    """Hovering at the start of line_x in the timed mode, the scheduled point runs ahead along the
    line: the entry follows m <- m + (dt / tau) (e - m) of the error (scheduled point - position), x 10."""
    env = QuadTrackEnv(trajectory="line_x", reference_mode="timed", reference_speed=1.0, observe_error_integral=True)
    obs, _ = env.reset(seed=0)
    k = env.ctrl_dt / env.config.task.error_integral_tau
    sl = ObsLayout.from_task(env.config.task).error_integral
    assert sl == slice(19, 22) and obs.shape == (22,)
    points = np.asarray(env._point_list)
    along = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
    hover = CTBRController.from_model().hover_action()
    m = np.zeros(3)
    for _ in range(30):
        obs, _, term, _, info = env.step(hover)
        m = m + k * (info["tracking_error"] * along - m)  # the drone hovers, the point moves on
        np.testing.assert_allclose(obs[sl] / 10.0, m, atol=2e-3)
    assert m @ along > 0.02 and not term
    with pytest.raises(ValueError, match="error_integral_tau must be a positive"):
        QuadTrackEnv(trajectory="line_x", observe_error_integral=True, config=dataclasses.replace(
            make_config(), task=dataclasses.replace(make_config().task, error_integral_tau=0.0)))


@pytest.mark.parametrize("mode", ["waypoints", "timed"])
def test_the_previous_action_entry_is_the_clean_action_of_the_last_step(mode):
    """observe_previous_action: zeros at reset, then the step's action as the env applied it
    (clipped to [-1, 1], NaN as 0), before the mode flag; observation noise leaves it exact."""
    from quad_envs.task.randomization import DRConfig

    env = QuadTrackEnv(trajectory="circle", reference_mode=mode, observe_previous_action=True, observe_reference_mode=True,
                       domain_randomization=DRConfig(obs_noise_pos=0.01, obs_noise_vel=0.05))
    obs, _ = env.reset(seed=0)
    sl = ObsLayout.from_task(env.config.task).previous_action
    assert sl == slice(19, 23) and obs.shape == (24,)
    np.testing.assert_array_equal(obs[sl], 0.0)
    hover = CTBRController.from_model().hover_action()
    obs, *_ = env.step(hover)
    np.testing.assert_allclose(obs[sl], hover, atol=1e-6)
    assert obs[-1] == (1.0 if mode == "timed" else 0.0)  # the mode flag stays last
    obs, _, _, _, info = env.step(np.array([0.5, -3.0, np.nan, hover[3]], np.float32))
    np.testing.assert_allclose(obs[sl], [0.5, -1.0, 0.0, hover[3]], atol=1e-6)
    assert info["nonfinite_action"]
    with pytest.raises(ValueError, match="observe_previous_action must be"):
        QuadTrackEnv(trajectory="circle", observe_previous_action="yes")


def test_timed_keys_weight_the_timed_terms_alone_and_the_reward_is_their_sum():
    scales = {"proximity": 0.0, "timed.proximity": 0.5, "timed.schedule_error": -10.0, "timed.on_schedule": 2.0,
              "timed.yaw": -0.5}
    env = QuadTrackEnv(trajectory="circle", reference_mode="timed", reward_variant="shaped", reward_scales=scales)
    env.reset(seed=0)
    hover = CTBRController.from_model().hover_action()
    spin = hover.copy()
    spin[2] = 0.2  # a yaw rate: the yaw term grows with the heading turned
    for _ in range(60):  # the drone falls behind the moving point
        _, reward, *_, info = env.step(spin)
    terms = {k[len("reward_"):]: v for k, v in info.items() if k.startswith("reward_")}
    err = info["tracking_error"]
    assert err > 0.1
    assert terms["schedule_error"] == pytest.approx(-10.0 * err)
    assert terms["on_schedule"] == pytest.approx(2.0 / (1.0 + (err / env.config.task.capture_radius) ** 2))
    assert 0.0 < terms["proximity"] <= 0.5 * 3  # timed.proximity beats the shared proximity=0
    qz = env.state().quat[3]
    assert abs(qz) > 0.05 and terms["yaw"] == pytest.approx(-0.5 * 4.0 * qz * qz, rel=1e-5)
    assert reward == pytest.approx(sum(terms.values()), abs=1e-6)
    waypoints = QuadTrackEnv(trajectory="circle", reward_variant="shaped", reward_scales=scales)
    waypoints.reset(seed=0)
    *_, info = waypoints.step(hover)
    assert info["reward_proximity"] == 0.0 and not any("schedule" in k or "timed" in k for k in info)
    with pytest.raises(ValueError, match=r"unknown timed reward terms \['timed.lag'\]"):
        QuadTrackEnv(trajectory="circle", reward_scales={"timed.lag": 1.0})


def test_the_across_track_and_body_rate_terms_measure_the_sideways_error_and_the_spin():
    """On line_x (along +x) the error's across-track part is its y, z part; body_rate is |omega|^2."""
    env = QuadTrackEnv(trajectory="line_x", reference_mode="timed", reference_speed=0.5,
                       reward_scales={"timed.across_track": -20.0, "timed.body_rate": -0.01})
    env.reset(seed=0)
    action = CTBRController.from_model().hover_action()
    action[0] = 0.6  # a roll rate: the drone drifts sideways while the point runs along x
    for _ in range(36):
        _, reward, term, _, info = env.step(action)
    assert not term
    points = np.asarray(env._point_list)
    tangent = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
    state = env.state()
    sideways = np.linalg.norm(np.cross(tangent, np.asarray(state.pos) - points[0]))
    assert sideways > 0.02 and info["reward_across_track"] == pytest.approx(-20.0 * sideways, rel=1e-4)
    assert info["reward_body_rate"] == pytest.approx(-0.01 * float(np.sum(np.square(state.ang_vel))), rel=1e-4)
    assert info["reward_body_rate"] < 0.0
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")), abs=1e-6)


# ------------------------------------------------------------------ issue 23 #10 and the DR settings
def _draw(**changes):
    nominal = dr.DRParams(mass_scale=1.0, inertia_scale=1.0, thrust_scale=1.0, drag_scale=1.0, motor_tau=0.0,
                          action_delay=0, wind=np.zeros(3), push=np.zeros(3), push_start=100)
    return nominal._replace(**changes)


@pytest.mark.parametrize("changes, message", [
    (dict(mass_scale=-5.0), "domain_params.mass_scale must be >= 0.001, got -5.0"),
    (dict(mass_scale=0.0), "domain_params.mass_scale must be >= 0.001, got 0.0"),
    (dict(inertia_scale=float("nan")), "domain_params.inertia_scale must be a finite number"),
    (dict(motor_tau=-0.01), "domain_params.motor_tau must be >= 0, got -0.01"),
    (dict(action_delay=-1), r"domain_params.action_delay must be a whole number in \[0, 2\]"),
    (dict(action_delay=5), r"domain_params.action_delay must be a whole number in \[0, 2\] \(this env's largest"),
    (dict(action_delay=1.5), "domain_params.action_delay must be a whole number"),
    (dict(wind=np.zeros(2)), "domain_params.wind must be 3 finite numbers"),
    (dict(push_start=-3), "domain_params.push_start must be a whole number >= 0"),
    (dict(thrust_scale="1"), "domain_params.thrust_scale must be a finite number"),
])
def test_a_given_domain_draw_is_validated_naming_the_field(changes, message):
    """Mass -5 or 0, delay -1 or beyond the allocated queue, a negative motor lag were silent or a
    ZeroDivisionError / IndexError in step (the MJX vector env has no domain_params option)."""
    env = QuadTrackEnv(trajectory="circle", domain_randomization="eval")  # eval: delays 0..2
    with pytest.raises(ValueError, match="^" + message):
        env.reset(seed=0, options={"domain_params": _draw(**changes)})
    _, info = env.reset(seed=0, options={"domain_params": _draw(action_delay=2.0, mass_scale=1.1)})
    assert info["dr_action_delay"] == 2 and info["dr_mass_scale"] == 1.1
    env.step(np.zeros(4))  # a whole float delay indexes the queue as an int


def test_dr_ranges_must_be_pairs_and_the_delay_is_capped():
    with pytest.raises(ValueError, match=r"^domain randomisation mass_scale must be a \(lo, hi\) pair of numbers, "
                                         r"got \(1.0,\)"):
        dr.DRConfig(mass_scale=(1.0,))
    for bad in (1.0, "1", (True, True), (1.0, 1.0, 1.0)):
        with pytest.raises(ValueError, match="must be a \\(lo, hi\\) pair"):
            dr.DRConfig(thrust_scale=bad)
    with pytest.raises(ValueError, match=f"action_delay must be at most {dr.MAX_ACTION_DELAY} policy steps"):
        dr.DRConfig(action_delay=(0, 10**7))  # allocated ~320 MB and no action ever acted
    dr.DRConfig(action_delay=(0, dr.MAX_ACTION_DELAY))


def test_a_custom_draw_must_act_within_the_episode():
    with pytest.raises(ValueError, match=r"action_delay \(0, 50\) must stay below max_steps = 50"):
        make_config(max_steps=50, domain_randomization=dr.DRConfig(action_delay=(0, 50)))
    with pytest.raises(ValueError, match=r"push_window \(100, 2000\) reaches beyond the episode \(max_steps = 1600\)"):
        make_config(domain_randomization=dr.DRConfig(push_force=(0.1, 0.2), push_window=(100, 2000)))
    make_config(domain_randomization=dr.DRConfig(push_window=(100, 2000)))  # no push: the window is unused
    make_config(max_steps=50, domain_randomization="train")  # a preset: a short episode just sees no push

"""The CPU env's Python-float evaluation of the task is the same code as the array evaluation.

Every task function is written once on components (quad_envs.task.xp): evaluated on Python
floats (namespace ``scalar``, the CPU env) it must equal the numpy evaluation of the same
function (on array columns, as the MJX env calls it) to float64 rounding, and must really run
on floats (no numpy scalars inside).
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from quad_envs.task import randomization as dr
from quad_envs.task.config import EnvConfig, make_config
from quad_envs.task.control import make_actuation, sanitize_action
from quad_envs.task.model import QuadState, VehicleParams, load_model
from quad_envs.task.observation import ObsLayout
from quad_envs.task.step_records import state_components
from quad_envs.task.tracking import initial_task_state, make_task_step, reset_observation
from quad_envs.task.xp import as_array, clip_each, parts, scalar

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_cpu_env.py"


@pytest.fixture(scope="module")
def vehicle():
    return VehicleParams.from_model(load_model())


def _random_state(rng, n):
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    return QuadState(rng.uniform(-1, 1, (n, 3)) + [0, 0, 1.5], quat, rng.normal(0, 2, (n, 3)), rng.normal(0, 5, (n, 3)))


def _floats(values):
    return all(type(v) is float for v in values)


@pytest.mark.parametrize("mode", ["ctbr", "rotor_thrust", "body_torque"])
def test_actuation_on_floats_matches_numpy_batch(vehicle, mode):
    rng = np.random.default_rng(0)
    cfg = EnvConfig(action_mode=mode)
    decode, apply = make_actuation(cfg, vehicle)
    state = _random_state(rng, 16)
    action = rng.uniform(-1, 1, (16, 4))
    # On a (16, .) batch's columns, as the MJX env calls it.
    batch_ctrl, batch_xfrc = (as_array(v, xp=np) for v in apply(decode(parts(action)), state_components(state), xp=np))
    assert batch_ctrl.shape == (16, 4) and batch_xfrc.shape == (16, 6)
    for i in range(16):
        ctrl, xfrc = apply(decode(action[i].tolist()), QuadState(*(v[i].tolist() for v in state)), xp=scalar)
        assert _floats(ctrl) and _floats(xfrc)  # really evaluated on Python floats
        np.testing.assert_allclose(ctrl, batch_ctrl[i], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(xfrc, batch_xfrc[i], rtol=1e-12, atol=1e-15)


def test_sanitize_on_floats_matches_arrays():
    values = [np.nan, np.inf, -np.inf, 1e30]
    clean, bad = sanitize_action(values, xp=scalar)
    clean_np, bad_np = sanitize_action(parts(np.array([values, [0.5] * 4])), xp=np)  # a batch of 2
    np.testing.assert_array_equal(clean, as_array(clean_np, xp=np)[0])
    assert clean == [0.0, 1.0, -1.0, 1.0] and bad is True and bad_np.tolist() == [True, False]
    assert sanitize_action([0.1, -2.0, 0.0, 1.0], xp=scalar) == ([0.1, -1.0, 0.0, 1.0], False)


def _compare(got, ref):
    np.testing.assert_allclose(got.obs, ref.obs, rtol=1e-12, atol=1e-12)
    assert got.reward == pytest.approx(float(ref.reward), rel=1e-12, abs=1e-12)
    assert list(got.terms) == list(ref.terms)
    for k, v in ref.terms.items():
        assert got.terms[k] == pytest.approx(float(v), abs=1e-12), k
    assert (got.terminated, got.truncated, got.task.target_idx) == (
        bool(ref.terminated), bool(ref.truncated), int(ref.task.target_idx))
    for k, v in ref.metrics.items():
        assert got.metrics[k] == pytest.approx(v.item(), abs=1e-12), k
        assert type(got.metrics[k]) in (bool, float), k


@pytest.mark.parametrize("kw", [dict(reward_variant="report"), dict(reward_variant="reference_code"),
                                dict(reward_variant="shaped", observe_previous_target=True, stall_steps=6,
                                     reward_scales={"path_progress": 3.0, "yaw": -1.0}),
                                dict(reference_mode="timed", reference_speed=0.8, n_targets=4)])
def test_task_step_on_floats_matches_numpy(kw):
    rng = np.random.default_rng(1)
    cfg = make_config(**kw)
    step = make_task_step(cfg, ctrl_dt=0.01)
    points = np.cumsum(rng.uniform(0, 0.05, (40, 3)), axis=0) + [0, 0, 1.2]
    point_list = points.tolist()
    captured = 0
    for k in range(12):
        state = QuadState(*(v[0] for v in _random_state(rng, 1)))
        near = points[6] if k % 3 else points[5]  # every third step right at the first target: captured
        state = state._replace(pos=near + rng.normal(0, 0.002 if k % 3 == 0 else 0.03, 3))
        task = initial_task_state(points[4].copy(), 0.8, xp=np)._replace(target_idx=np.int32(5), step=np.int32(k))
        ref = step(points, len(points), task, state, np.bool_(True), xp=np)
        task_f = initial_task_state(points[4].tolist(), 0.8, xp=scalar)._replace(target_idx=5, step=k)
        got = step(point_list, len(points), task_f, QuadState(*(v.tolist() for v in state)), True, xp=scalar)
        assert _floats(got.obs) and type(got.reward) is float
        _compare(got, ref)
        captured += got.metrics["captured"]
    assert cfg.task.reference_mode == "timed" or captured >= 1  # the target advance was exercised
    reset = reset_observation(point_list, len(points), QuadState(*(v[0].tolist() for v in _random_state(rng, 1))),
                              cfg, 0.8, xp=scalar)
    assert len(reset) == ObsLayout.from_task(cfg.task).size and _floats(reset)


def test_non_finite_state_is_zeroed_on_floats_as_on_arrays():
    cfg = EnvConfig()
    step = make_task_step(cfg)
    points = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [2.0, 0.0, 1.0]]
    nan = float("nan")
    state = QuadState([nan, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [nan, 0.0, 100.0], [0.0, 0.0, 0.0])
    got = step(points, 3, initial_task_state([0.0, 0.0, 1.0], xp=scalar), state, False, xp=scalar)
    ref = step(np.array(points), 3, initial_task_state(np.array([0.0, 0.0, 1.0]), xp=np),
               QuadState(*(np.array(v) for v in state)), np.bool_(False), xp=np)
    assert np.all(np.isfinite(got.obs)) and got.obs[15] == 10.0  # NaN -> 0, 100 * 0.5 clipped to the bound
    assert got.reward == 0.0 and got.terminated
    np.testing.assert_array_equal(got.obs, ref.obs)


def test_domain_randomised_actuation_on_floats_matches_numpy(vehicle):
    rng = np.random.default_rng(2)
    cfg = dr.DR_PRESETS["eval"]
    cfg_env = EnvConfig()
    actuation = make_actuation(cfg_env, vehicle)
    apply_dr = dr.make_randomized_actuation(actuation, cfg, 0.001, vehicle, 0.005)
    for _ in range(5):
        params = dr.draw_params(rng.uniform(size=dr.N_DR_UNIFORMS), cfg, xp=np)
        params = params._replace(push_start=np.int32(3), motor_tau=0.02)
        state0 = dr.initial_dr_state(params, cfg, vehicle, xp=np)
        state = QuadState(*(v[0] for v in _random_state(rng, 1)))
        action = rng.uniform(-1, 1, 4)
        (ref_ctrl, ref_xfrc), ref_dr = apply_dr(actuation.decode(action), state, state0, 4, xp=np)  # on 1-D arrays
        floats = state0._replace(params=dr.DRParams(*(np.asarray(v).tolist() for v in params)),
                                 motor=state0.motor.tolist())
        (ctrl, xfrc), new = apply_dr(actuation.decode(action.tolist()), QuadState(*(v.tolist() for v in state)),
                                     floats, 4, xp=scalar)
        assert _floats(ctrl) and _floats(xfrc) and _floats(new.motor)
        np.testing.assert_allclose(ctrl, ref_ctrl, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(xfrc, ref_xfrc, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(new.motor, ref_dr.motor, rtol=1e-12)
    normals = rng.standard_normal(dr.N_DR_NORMALS)
    layout = ObsLayout(3, True)
    np.testing.assert_allclose(dr.observation_noise(normals.tolist(), cfg, layout, xp=scalar),
                               dr.observation_noise(normals, cfg, layout, xp=np), rtol=1e-12, atol=1e-15)


def test_clip_each_on_floats_is_clip():
    values = [-12.0, -10.0, 0.3, 10.0, 11.0]
    assert clip_each(values, -10.0, 10.0, xp=scalar) == np.clip(values, -10.0, 10.0).tolist()
    assert [float(v) for v in clip_each(parts(np.array(values)), -10.0, 10.0, xp=np)] == clip_each(
        values, -10.0, 10.0, xp=scalar)


def test_bench_cpu_env_writes_its_table_as_json(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("bench_cpu_env", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "cpu.json"
    assert bench.main(["--steps", "30", "--repeats", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["raw_mj_step_per_s"]["cpu"] > 0
    assert set(result["env"]) == {"ctbr", "rotor_thrust", "body_torque"}
    for mode in ("ctbr", "rotor_thrust"):
        assert result["env"][mode]["meets_target"] in (True, False)
        assert result["env"][mode]["cpu"] > 0
    assert "raw mj_step" in capsys.readouterr().out


def test_timed_point_at_on_floats_and_arrays():
    from quad_envs.task.timed import path_table, point_at

    pts = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]]
    table = path_table(np.array(pts), xp=np)
    point, end = point_at(np.array(pts), table, 3, 1.5, xp=np)
    np.testing.assert_allclose(point, [1.0, 0.5, 1.0])
    assert (int(end), float(table[1][-1])) == (2, 2.0)
    assert point_at(pts, path_table(pts, xp=scalar), 3, 1.5, xp=scalar) == ([1.0, 0.5, 1.0], 2)
    assert point_at(pts, path_table(pts, xp=scalar), 3, 9.0, xp=scalar) == ([1.0, 1.0, 1.0], 2)  # clamped
    for arc, expected in ((0.5, [0.5, 0.0, 1.0]), (2.5, [1.0, 1.0, 1.0])):
        np.testing.assert_allclose(point_at(np.array(pts), table, 3, arc, xp=np)[0], expected)

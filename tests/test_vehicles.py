"""Several vehicles: the built-in MJCFs, the convention check on a user's MJCF, vehicle-scaled
defaults, CPU-MJX parity, the env checkers and the classical baseline on each vehicle, and the
policy file's vehicle guarding the benchmark."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import quad_envs  # noqa: F401
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.config import EnvConfig
from quad_envs.task.control import CTBRController, body_wrench_limits
from quad_envs.task.model import (DEFAULT_VEHICLE, VEHICLES, VehicleModelError, VehicleParams, default_vehicle,
                                  load_model, model_path, vehicle_record)
from quad_envs.task.randomization import force_scale

BUILT_IN = ("crazyflie", "hummingbird", "racer")


def params(vehicle: str) -> VehicleParams:
    return VehicleParams.from_model(load_model(vehicle=vehicle))


# ---------------------------------------------------------------------------- built-in vehicles
def test_the_default_is_the_unchanged_crazyflie():
    assert EnvConfig().vehicle == DEFAULT_VEHICLE == "crazyflie" and tuple(VEHICLES) == BUILT_IN
    assert model_path().name == "quadrotor.xml" and model_path("crazyflie") == model_path()
    cf = params("crazyflie")
    assert (cf.mass, cf.f_max, cf.arm) == (0.028, 0.15, 0.04)
    assert cf.thrust_to_weight == pytest.approx(2.18, abs=0.01)


def test_built_in_vehicles_are_a_larger_research_quad_and_an_agile_racer():
    cf, hb, racer = (params(v) for v in BUILT_IN)
    assert hb.mass > 20 * cf.mass and hb.arm > 2.5 * cf.arm  # the larger research quadrotor
    assert racer.thrust_to_weight >= 4.0 > hb.thrust_to_weight > cf.thrust_to_weight
    assert racer.max_sideways_accel > hb.max_sideways_accel > cf.max_sideways_accel


@pytest.mark.parametrize("vehicle", BUILT_IN[1:])
def test_each_new_mjcf_cites_the_source_of_every_constant(vehicle):
    text = model_path(vehicle).read_text()
    comment = text.split("-->")[0].lower()
    for quantity in ("mass", "inertia", "arm", "rotor limit", "yaw-torque coefficient", "motor time constant"):
        assert quantity in comment, f"{vehicle}: no cited source for {quantity}"
    assert "github.com/" in comment
    # The numbers the comment derives are the ones the model holds.
    p = params(vehicle)
    assert f"{p.f_max:.4f}" in comment and f"{p.thrust_to_weight:.2f}" in comment


def test_a_vehicle_name_reaches_every_env_class_and_the_vector_envs():
    env = gym.make("QuadTrack-v0", trajectory="circle", vehicle="hummingbird")
    assert env.unwrapped.vehicle.mass == params("hummingbird").mass
    hover = CTBRController(env.unwrapped.vehicle, env.unwrapped.config.controller).hover_action()
    env.reset(seed=0)
    for _ in range(50):
        *_, info = env.step(hover)
    assert abs(env.unwrapped.state().pos[2] - 1.0) < 1e-3  # the vehicle's own hover thrust holds it
    vec = gym.make_vec("QuadTrack-v0", num_envs=2, vectorization_mode="vector_entry_point", trajectory="circle",
                       vehicle="racer")
    assert vec.unwrapped.batch.env.vehicle.mass == params("racer").mass
    vec.close()
    from quad_envs.runtimes.mjx_batch import MjxBatch

    batch = MjxBatch(2, trajectories=["circle"], vehicle="hummingbird")
    assert batch.config.vehicle == "hummingbird" and batch.env.vehicle.f_max == params("hummingbird").f_max
    pytest.importorskip("stable_baselines3")  # last: the checks above ran
    from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

    assert make_sb3_vec_env(2, trajectories=["circle"], vehicle="racer").batch.env.vehicle.mass == 0.752


# ---------------------------------------------------------------------------- a user's MJCF
BASE = model_path("racer").read_text()


def _variant(tmp_path, name: str, old: str, new: str, count: int = 1) -> Path:
    assert old in BASE, old
    path = tmp_path / f"{name}.xml"
    path.write_text(BASE.replace(old, new, count))
    return path


BAD_MODELS = {
    "second_body": ('<site name="rotor0"', '<body name="payload"><geom size="0.01" mass="0.1"/></body>\n'
                                           '      <site name="rotor0"', "needs exactly one body"),
    "no_freejoint": ('<freejoint name="root"/>', '', "needs one <freejoint/>"),
    "three_rotors": ('<motor name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.022" ctrlrange="0 8.5046"/>', '',
                     "needs exactly 4 actuators"),
    "renamed_rotor": ('motor name="rotor2"', 'motor name="prop2"', "no actuator named 'rotor2'"),
    "joint_actuator": ('<motor name="rotor0" site="rotor0"', '<motor name="rotor0" joint="root"',
                       "must act on a site"),
    "gear_sideways": ('gear="0 0 1 0 0 0.022"', 'gear="1 0 0 0 0 0.022"', "gear \"0 0 1 0 0 c\""),
    "gear_scaled": ('gear="0 0 1 0 0 0.022"', 'gear="0 0 2 0 0 0.022"', "gear \"0 0 1 0 0 c\""),
    "yaw_not_alternating": ('name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.022"',
                            'name="rotor1" site="rotor1" gear="0 0 1 0 0 0.022"', "must alternate c, -c, c, -c"),
    "no_ctrlrange": ('site="rotor0" gear="0 0 1 0 0 0.022" ctrlrange="0 8.5046"', 'site="rotor0" gear="0 0 1 0 0 0.022"',
                     'needs ctrlrange="0 F_MAX"'),
    "negative_thrust": ('ctrlrange="0 8.5046"', 'ctrlrange="-1 8.5046"', 'needs ctrlrange="0 F_MAX"'),
    "uneven_limits": ('site="rotor3" gear="0 0 1 0 0 -0.022" ctrlrange="0 8.5046"',
                      'site="rotor3" gear="0 0 1 0 0 -0.022" ctrlrange="0 7"', "share one thrust limit"),
    "layout_order": ('<site name="rotor1" pos="0.075 -0.10 0"/>\n      <site name="rotor2" pos="-0.075 -0.10 0"/>',
                     '<site name="rotor1" pos="-0.075 -0.10 0"/>\n      <site name="rotor2" pos="0.075 -0.10 0"/>',
                     "breaks the X layout"),
    "rotated_site": ('<site name="rotor0" pos="0.075 0.10 0"/>', '<site name="rotor0" pos="0.075 0.10 0" euler="0.3 0 0"/>',
                     "must not be rotated"),
    "motor_dynamics": ('<motor name="rotor0" site="rotor0"', '<general name="rotor0" site="rotor0" dyntype="filter" '
                                                            'dynprm="0.03"', "must be a plain <motor>"),
    "offset_com": ('<inertial pos="0 0 0"', '<inertial pos="0.01 0 0"', "centre of mass must be at the body's origin"),
    "tilted_inertia": ('diaginertia="0.0025 0.0021 0.0043"', 'fullinertia="0.0025 0.0021 0.0043 0.0005 0 0"',
                       "principal axes must be its frame axes"),
    "too_heavy": ('mass="0.752"', 'mass="4.0"', "cannot lift the vehicle"),
    "sideways_gravity": ('gravity="0 0 -9.81"', 'gravity="1 0 -9.81"', "gravity must point along -z"),
    "renamed_body": ('<body name="quadrotor"', '<body name="drone"', "has no body named 'quadrotor'"),
}


@pytest.mark.parametrize("kind", sorted(BAD_MODELS))
def test_a_bad_user_mjcf_gets_one_line_naming_the_file_and_the_fault(tmp_path, kind):
    old, new, fault = BAD_MODELS[kind]
    path = _variant(tmp_path, kind, old, new, count=-1 if kind == "negative_thrust" else 1)
    with pytest.raises(VehicleModelError) as err:
        QuadTrackEnv(trajectory="line_x", vehicle=str(path))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(path)) and fault in msg, msg


@pytest.mark.parametrize("spec, fault", [("missing.xml", "vehicle MJCF file not found"),
                                         ("f16", "unknown vehicle 'f16'"),
                                         ("notes.txt", "unknown vehicle")])
def test_a_missing_file_or_unknown_name_is_one_line(tmp_path, spec, fault):
    with pytest.raises(VehicleModelError, match=re.escape(fault)):
        load_model(vehicle=str(tmp_path / spec) if spec.endswith(".xml") else spec)


def test_a_file_that_is_no_mjcf_names_itself(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(VehicleModelError) as err:
        load_model(vehicle=str(bad))
    assert str(err.value).startswith(f"{bad}: not a loadable MJCF") and "\n" not in str(err.value)


def test_a_valid_user_mjcf_flies_like_the_built_in_it_copies(tmp_path):
    mine = tmp_path / "my_racer.xml"
    mine.write_text(BASE)
    assert vehicle_record(str(mine))["sha256"] == vehicle_record("racer")["sha256"]
    runs = []
    for vehicle in ("racer", str(mine)):
        env = QuadTrackEnv(trajectory="line_x", vehicle=vehicle)
        obs, _ = env.reset(seed=1)
        flown = []
        for _ in range(30):
            obs, _, terminated, truncated, _ = env.step(np.array([0.1, -0.1, 0.0, 0.0]))
            flown.append(obs)
            if terminated or truncated:
                break
        runs.append(np.array(flown))
    np.testing.assert_array_equal(*runs)


def test_bad_vehicle_on_the_command_lines_exits_2_in_one_line(tmp_path, capsys):
    from quad_envs import bench
    from quad_envs.agents import train

    bad = _variant(tmp_path, "bad", 'mass="0.752"', 'mass="4.0"')
    assert bench.main(["--vehicle", str(bad), "--trajectories", "line_x", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot lift the vehicle" in err and str(bad) in err
    with pytest.raises(SystemExit) as exit_:
        train.main(["--vehicle", "f16", "--out", str(tmp_path / "run")])
    assert exit_.value.code == 2 and "unknown vehicle 'f16'" in capsys.readouterr().err


# ---------------------------------------------------------------------------- vehicle-scaled defaults
def test_scaled_defaults_are_exact_on_the_default_and_follow_the_vehicle():
    cf, hb = default_vehicle(), params("hummingbird")
    assert force_scale(cf) == 1.0 and force_scale(hb) == pytest.approx(0.716 / 0.028)
    cfg = EnvConfig()
    assert body_wrench_limits(cfg, cf) == (0.005, 2.0)
    tau, thrust = body_wrench_limits(cfg, hb)
    assert thrust / hb.hover_thrust == pytest.approx(2.0 / cf.hover_thrust)  # the same thrust-to-weight
    assert tau / np.mean(hb.inertia) == pytest.approx(0.005 / np.mean(cf.inertia))  # the same angular accel


def test_domain_randomisation_pushes_every_vehicle_by_the_same_acceleration():
    from quad_envs.task import randomization as dr

    accel = []
    for vehicle in ("crazyflie", "racer"):
        env = QuadTrackEnv(trajectory="line_x", vehicle=vehicle, domain_randomization="train")
        params_ = dr.DRParams(1.0, 1.0, 1.0, 1.0, 0.0, 0, np.array([0.0, 0.03, 0.0]), np.zeros(3), 10**6)
        env.reset(seed=0, options={"domain_params": params_})
        hover = CTBRController(env.vehicle, env.config.controller).hover_action()
        for _ in range(10):
            env.step(hover)
        accel.append(env.state().vel[1] / 0.1)  # 10 steps of 0.01 s from rest
    assert accel[0] > 0.5 and accel[1] == pytest.approx(accel[0], rel=0.05)


# ---------------------------------------------------------------------------- parity, checkers, baseline
@pytest.mark.parametrize("vehicle", BUILT_IN[1:])
def test_cpu_and_mjx_agree_on_each_built_in_vehicle(vehicle):
    """As tests/test_mjx.py (same tolerances) on a short closed-loop rollout per vehicle."""
    jax = pytest.importorskip("jax")
    import jax.numpy as jnp

    from quad_envs.runtimes.mjx_env import MjxQuadTrack, batched
    from test_mjx import OBS_ATOL, REWARD_ATOL, REWARD_RTOL

    mjx_env = MjxQuadTrack(["circle"], max_steps=60, vehicle=vehicle)
    reset, step = batched(mjx_env, fixed_traj_id=0)
    b = reset(jax.random.PRNGKey(0), 1)
    cpu = QuadTrackEnv(trajectory="circle", max_steps=60, vehicle=vehicle)
    obs, _ = cpu.reset(seed=0)
    np.testing.assert_allclose(np.asarray(b.env.obs[0]), obs, atol=1e-6)
    hover = CTBRController(cpu.vehicle, cpu.config.controller).hover_action()
    rng = np.random.default_rng(0)
    moved = 0.0
    for t in range(80):  # crosses the 60-step episode boundary
        a = (hover + 0.05 * rng.standard_normal(4)).astype(np.float32)
        b = step(b, jnp.asarray(a[None]))
        obs, r, term, trunc, info = cpu.step(a)
        assert bool(b.env.terminated[0]) == term and bool(b.env.truncated[0]) == trunc, t
        if term or trunc:
            np.testing.assert_allclose(np.asarray(b.terminal_obs[0]), obs, atol=OBS_ATOL)
            obs, _ = cpu.reset()
        else:
            np.testing.assert_allclose(float(b.env.reward[0]), r, rtol=REWARD_RTOL, atol=REWARD_ATOL)
            moved = max(moved, float(np.abs(cpu.state().vel).max()))
        np.testing.assert_allclose(np.asarray(b.env.obs[0]), obs, atol=OBS_ATOL, err_msg=f"step {t}")
    assert moved > 0.05  # the rollout flew, not only hovered


@pytest.mark.parametrize("vehicle", BUILT_IN[1:])
def test_gymnasium_and_sb3_checkers_are_clean_on_each_vehicle(vehicle):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("QuadTrack-v0", trajectory="circle", vehicle=vehicle).unwrapped, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(QuadTrackEnv(trajectory="circle", vehicle=vehicle), warn=True)


@pytest.mark.parametrize("vehicle", BUILT_IN[1:])
def test_the_classical_baseline_completes_paths_on_each_vehicle(vehicle):
    """A cheap part of the common 14 (the whole set: docs/env.md, quadtrack-bench --vehicle)."""
    from quad_envs.benchmark import evaluate

    for r in evaluate("baseline", ["circle", "sin"], env_kwargs={"vehicle": vehicle}):
        row = r.to_row()
        assert row["completed"] and row["mean_cm"] < 2.5, (vehicle, row["name"], row["mean_cm"])
        assert r.env_config["vehicle"] == vehicle


# ---------------------------------------------------------------------------- policies record the vehicle
def _policy_file(tmp_path, vehicle: str | None) -> Path:
    from quad_envs.benchmark.policy_file import MLPPolicy

    rng = np.random.default_rng(0)
    env = {} if vehicle is None else {"vehicle": vehicle, "vehicle_sha256": vehicle_record(vehicle)["sha256"]}
    pol = MLPPolicy([0.01 * rng.standard_normal((8, 19)), 0.01 * rng.standard_normal((4, 8))],
                    [np.zeros(8), np.array([0.0, 0.0, 0.0, -0.1])], "tanh", meta={"env": env})
    return pol.save(tmp_path / f"{vehicle}.npz")


def test_the_bench_refuses_a_policy_of_another_vehicle_unless_allowed(tmp_path, capsys):
    from quad_envs import bench

    racer = _policy_file(tmp_path, "racer")
    args = ["--policy", str(racer), "--trajectories", "line_x", "--max-steps", "20", "--quiet"]
    assert bench.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "trained on vehicle 'racer', not 'crazyflie'" in err
    assert "--allow-vehicle-mismatch" in err
    assert bench.main(args + ["--vehicle", "racer", "--json", str(tmp_path / "same.json")]) == 0
    meta = json.loads((tmp_path / "same.json").read_text())["meta"]
    assert meta["vehicle"]["name"] == meta["policy_vehicle"]["name"] == "racer"
    assert bench.main(args + ["--allow-vehicle-mismatch", "--json", str(tmp_path / "mixed.json")]) == 0
    meta = json.loads((tmp_path / "mixed.json").read_text())["meta"]
    assert meta["vehicle"] == vehicle_record("crazyflie") and meta["policy_vehicle"]["name"] == "racer"
    assert meta["env_config"]["vehicle"] == "crazyflie"


def test_a_policy_file_without_a_vehicle_is_a_crazyflie_policy(tmp_path, capsys):
    from quad_envs import bench
    from quad_envs.benchmark import evaluate

    old = _policy_file(tmp_path, None)
    assert bench.main(["--policy", str(old), "--trajectories", "line_x", "--max-steps", "20", "--quiet"]) == 0
    with pytest.raises(ValueError, match="trained on vehicle 'crazyflie', not 'hummingbird'"):
        evaluate(str(old), ["line_x"], env_kwargs={"vehicle": "hummingbird", "max_steps": 5})
    assert evaluate(str(old), ["line_x"], env_kwargs={"vehicle": "hummingbird", "max_steps": 5},
                    allow_vehicle_mismatch=True)[0].env_config["vehicle"] == "hummingbird"


def test_train_options_carry_the_vehicle_to_the_envs_and_the_record():
    from quad_envs.agents.options import build_train_parser, options_from_given

    opts = options_from_given(vars(build_train_parser().parse_args(["--vehicle", "racer"])))
    assert opts.vehicle == "racer" and opts.record()["vehicle"] == "racer"
    assert opts.env_kwargs()["vehicle"] == "racer"
    assert options_from_given({}).vehicle == "crazyflie"


def test_the_minimal_example_of_docs_env_md_is_a_valid_vehicle(tmp_path):
    doc = (Path(__file__).resolve().parents[1] / "docs" / "env.md").read_text()
    xml = doc.split("A minimal vehicle")[1].split("```xml\n")[1].split("```")[0]
    path = tmp_path / "my_quad.xml"
    path.write_text(xml)
    v = params(str(path))
    assert (v.mass, v.f_max) == (0.5, 4.0) and v.thrust_to_weight > 3
    env = QuadTrackEnv(trajectory="line_x", vehicle=str(path))
    env.reset(seed=0)
    hover = CTBRController(env.vehicle, env.config.controller).hover_action()
    for _ in range(20):
        *_, terminated, _, _ = env.step(hover)
    assert not terminated and abs(env.state().pos[2] - 1.0) < 1e-3


def test_timed_feasibility_gives_each_vehicle_its_own_frontier(tmp_path):
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "timed_feasibility.py"
    flyable = {}
    for vehicle in BUILT_IN:
        out = tmp_path / f"{vehicle}.json"
        subprocess.run([sys.executable, str(script), "--vehicle", vehicle, "--speeds", "4,6", "--json", str(out)],
                       check=True, capture_output=True)
        report = json.loads(out.read_text())
        assert report["vehicle"] == vehicle and report["max_sideways_accel"] == pytest.approx(
            params(vehicle).max_sideways_accel)
        flyable[vehicle] = [sum(r[s]["share_over_limit"] == 0.0 for r in report["rows"]) for s in ("4", "6")]
    assert flyable["crazyflie"] == [5, 3]  # docs/env.md's frontier table
    assert flyable["racer"] == [8, 5] and flyable["hummingbird"][0] == 6
    bad = subprocess.run([sys.executable, str(script), "--vehicle", "f16"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown vehicle 'f16'" in bad.stderr


def test_the_agility_table_marks_what_is_beyond_each_vehicles_limit(capsys):
    from quad_envs import bench

    tables = {}
    for vehicle in ("crazyflie", "racer"):
        assert bench.main(["--trajectories", "line_x,sin", "--reference-mode", "timed", "--speeds", "2",
                           "--max-steps", "700", "--vehicle", vehicle]) == 0  # 7 s: both schedules end in time
        tables[vehicle] = capsys.readouterr().out
    sin = {v: next(line for line in t.splitlines() if line.startswith("| sin |")) for v, t in tables.items()}
    # each cell ends with the share of the path within the vehicle's limit; sin 8t at 2 m/s: 14 % over on the Crazyflie
    assert sin["crazyflie"].endswith("; 86%) |") and sin["racer"].endswith("; 100%) |")
    assert "of the 1 feasible pairs" in tables["crazyflie"] and "of the 2 feasible pairs" in tables["racer"]
    assert "19.1 m/s^2" in tables["crazyflie"] and "44.2 m/s^2" in tables["racer"]

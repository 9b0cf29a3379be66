"""Behaviour cloning of the classical controller (quad_envs.agents.imitation), the PPO warm start of
agents/train.py (--init-policy, --critic-warmup-steps, --observe-previous-target, imitate) and
the benchmark flying a policy file on the env its meta records. All short: tiny data sets,
tiny fits, a 64-step PPO run."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import quad_envs
from quad_envs._files import sha256_file
from quad_envs.agents.baseline import BaselineController
from quad_envs.bench import evaluate, policy_env_kwargs
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.benchmark.policy_file import MLPPolicy, load_policy

pytest.importorskip("torch")

from conftest import REPO  # noqa: E402


def _random_policy(n_obs=22, hidden=(128, 256, 128), seed=0, meta=None, scale=0.3) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    sizes = [n_obs, *hidden, 4]
    weights = [rng.normal(0, scale / np.sqrt(a), (b, a)) for a, b in zip(sizes[:-1], sizes[1:])]
    biases = [rng.normal(0, 0.1, b) for b in sizes[1:]]
    return MLPPolicy(weights, biases, "elu", rng.normal(0, 0.3, n_obs), rng.uniform(0.01, 2.0, n_obs),
                     meta=meta if meta is not None else {"env": {"observe_previous_target": n_obs == 22,
                                                                 "n_targets": 3, "action_mode": "ctbr"}})


def test_import_quad_envs_stays_light():
    import subprocess

    code = "import quad_envs, quad_envs.agents.imitation, sys; print('torch' in sys.modules, 'jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.split() == ["False", "False"]
    assert quad_envs.__version__


# ------------------------------------------------------------------------------ collection and fit
@pytest.fixture(scope="module")
def data():
    from quad_envs.agents.imitation import collect_dagger

    stats = {}
    obs, act = collect_dagger(["line_x", "circle"], episodes_per_trajectory=1, action_noise=0.1, reset_noise=0.02,
                              seed=3, max_steps=600, stats=stats)
    return obs, act, stats


def test_collect_gives_finite_data_of_the_right_shapes(data):
    obs, act, stats = data
    assert obs.shape == (stats["steps"], 22) and act.shape == (stats["steps"], 4)
    assert obs.dtype == np.float32 and act.dtype == np.float32
    assert 200 < len(obs) <= 1200 and stats["episodes"] == 2 and stats["expert_steps"] == len(obs)
    assert np.isfinite(obs).all() and np.isfinite(act).all() and np.abs(act).max() <= 1.0
    # The first sample: the start, where the expert sees the reference's 19 numbers.
    ctrl = BaselineController.from_env_config()
    np.testing.assert_allclose(act[0], ctrl(obs[0][:19]), atol=1e-6)
    np.testing.assert_allclose(obs[0][19:22], 0.0, atol=0.05)  # the start is the previous target (+ reset noise)


def test_collect_reference_observation_and_learner_in_the_loop():
    from quad_envs.agents.imitation import collect_dagger

    obs, act = collect_dagger(["line_x"], action_noise=0.0, reset_noise=0.0, observe_previous_target=False,
                              max_steps=50)
    assert obs.shape == (50, 19)  # the expert, noiseless, flies all 50 steps
    stats = {}
    # A learner that cuts the motors falls below the floor; labels are still the expert's.
    obs2, act2 = collect_dagger(["line_x"], beta_schedule=0.0, action_noise=0.0, reset_noise=0.0,
                                learner=lambda o: np.array([0.0, 0.0, 0.0, -1.0]), max_steps=400, stats=stats)
    assert stats["expert_steps"] == 0 and stats["crashed"] == 1 and len(obs2) < 400
    assert act2[:, 3].mean() > -0.5  # the expert asks for thrust while the learner falls
    np.testing.assert_allclose(act2[0], act[0], atol=1e-6)  # same start, same expert action


def test_fit_mlp_reduces_the_error_well_below_the_action_variance(data):
    from quad_envs.agents.imitation import fit_mlp

    obs, act, _ = data
    history = []
    policy = fit_mlp(obs, act, hidden=(64, 64), epochs=40, lr=3e-3, batch_size=256, history=history)
    assert policy.activation == "elu" and [w.shape[0] for w in policy.weights] == [64, 64, 4]
    np.testing.assert_allclose(policy.obs_mean, obs.astype(np.float64).mean(0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(policy.obs_var, obs.astype(np.float64).var(0), rtol=1e-6, atol=1e-9)
    assert policy.obs_clip == 10.0 and policy.obs_epsilon == 1e-8
    mse = ((policy(obs) - act) ** 2).mean(0)
    rel = mse / act.var(0)
    assert rel.mean() < 0.35, rel
    assert history[-1]["train_loss"] < 0.5 * history[0]["train_loss"]


def test_cloned_policy_matches_the_expert_on_held_out_states():
    """DAgger on line_x: the clone's actions on states of other (noisy) flights are close to
    the expert's there, and the clone completes line_x below Table II's error."""
    from quad_envs.agents.imitation import behaviour_clone, collect_dagger
    from quad_envs.task.model import vehicle_record

    policy = behaviour_clone(["line_x"], rounds=2, episodes_per_trajectory=3, action_noise=0.1, reset_noise=0.02,
                             hidden=(64, 64), epochs=60, refit_epochs=30, lr=3e-3, batch_size=128, seed=1, log=None)
    meta = policy.meta
    assert meta["env"] == {"observe_previous_target": True, "observe_error_integral": False,
                           "observe_previous_action": False, "n_targets": 3, "action_mode": "ctbr",
                           "trajectories": ["line_x"], "reset_noise": 0.02, "vehicle": "crazyflie",
                           "vehicle_sha256": vehicle_record("crazyflie")["sha256"]}
    assert meta["source"]["kind"] == "dagger" and meta["source"]["samples"] > 300
    obs, act = collect_dagger(["line_x"], episodes_per_trajectory=2, action_noise=0.05, reset_noise=0.02, seed=99)
    err = ((policy(obs) - act) ** 2).mean(0)
    assert err.sum() < 0.3 * act.var(0).sum(), (err, act.var(0))  # measured 0.13-0.17 over seeds 0-2
    (res,) = evaluate(policy, "line_x")  # and it flies: the bench builds the 22-number env from its meta
    assert res.completed and res.mean_cm < 1.74, (res.mean_cm, res.completed)


# ------------------------------------------------------------------------------ benchmark
def test_bench_builds_the_env_from_the_policy_meta(tmp_path):
    path = _random_policy(22).save(tmp_path / "p22.npz")
    assert policy_env_kwargs(load_policy(path)) == {"observe_previous_target": True, "n_targets": 3,
                                                    "action_mode": "ctbr"}
    for policy in (path, str(path), load_policy(path)):  # a path, or the loaded policy (as the CLI does)
        (res,) = evaluate(policy, "line_x", env_kwargs={"max_steps": 15})
        assert res.steps <= 15
    with pytest.raises(ValueError, match="size 22"):  # explicit env_kwargs win over the meta
        evaluate(path, "line_x", env_kwargs={"max_steps": 15, "observe_previous_target": False})
    plain = _random_policy(19, meta={"env": {"n_targets": None, "action_mode": "ctbr"}}).save(tmp_path / "p19.npz")
    assert policy_env_kwargs(load_policy(plain)) == {"action_mode": "ctbr"}
    assert evaluate(plain, "line_x", env_kwargs={"max_steps": 15})[0].steps <= 15
    assert policy_env_kwargs(lambda o: o) == {}

    from quad_envs import bench

    out = tmp_path / "b.json"
    assert bench.main(["--policy", str(path), "--trajectories", "line_x", "--max-steps", "15", "--quiet",
                       "--json", str(out)]) == 0
    assert json.loads(out.read_text())["meta"]["env_kwargs"]["observe_previous_target"] is True


# ------------------------------------------------------------------------------ train.py warm start
@pytest.fixture(scope="module")
def train():
    pytest.importorskip("stable_baselines3")
    from quad_envs.agents import train as module

    return module


def test_init_policy_loads_into_sb3_exactly(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from quad_envs.agents.options import preset_options
    from quad_envs.agents.sb3_learner import build_model
    from quad_envs.agents.warm_start import init_policy_problem, load_init_policy

    opts = preset_options("reference", num_envs=1, n_steps=16)
    venv = VecNormalize(DummyVecEnv([lambda: QuadTrackEnv(trajectory="line_x", observe_previous_target=True)]),
                        norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.98)
    model = build_model(opts, venv, "cpu", 0)
    policy = _random_policy(22, seed=4)
    policy.weights[-1] *= 10.0  # outputs beyond [-1, 1] too, so that clipping is compared
    run_opts = preset_options("reference", num_envs=1, n_steps=16, observe_previous_target=True, action_mode="ctbr")
    assert init_policy_problem(policy.save(tmp_path / "p.npz"), run_opts) is None
    load_init_policy(model, venv, policy, -1.6)
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -1.6)
    assert venv.obs_rms.count == 1e9  # the default --init-obs-count
    rng = np.random.default_rng(0)
    std = np.sqrt(policy.obs_var)
    obs = np.concatenate([rng.uniform(-2, 2, (100, 22)), policy.obs_mean + std * rng.normal(0, 3, (100, 22)),
                          policy.obs_mean + std * rng.normal(0, 30, (20, 22))]).astype(np.float32)
    expected = policy(obs)
    got, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(got, expected, atol=1e-5, rtol=0)
    assert np.abs(expected).max() == 1.0  # some actions clip, on both sides of the comparison
    venv.close()


def test_init_policy_and_critic_warmup_end_to_end(train, tmp_path, capsys):
    """64 PPO steps with the actor frozen throughout: the exported actor is the file's; with
    the warm-up over after the first update, the second one changes it."""
    init = _random_policy(22, seed=5).save(tmp_path / "init.npz")
    out = tmp_path / "run"
    assert train.main(["--preset", "reference", "--backend", "cpu", "--num-envs", "1", "--n-steps", "32", "--total-steps", "64",
                       "--trajectories", "line_x", "--observe-previous-target", "--init-policy", str(init),
                       "--critic-warmup-steps", "64", "--out", str(out), "--no-tensorboard",
                       "--no-progress-bar"]) == 0
    run = json.loads((out / "run.json").read_text())
    opts = run["options"]
    assert opts["observe_previous_target"] is True and opts["init_policy"] == str(init)
    assert opts["init_log_std"] == -1.6 and opts["critic_warmup_steps"] == 64 and opts["init_obs_count"] == 1e9
    exported, original = load_policy(out / "policy.npz"), load_policy(init)
    for a, b in zip(exported.weights + exported.biases, original.weights + original.biases):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(exported.obs_mean, original.obs_mean, atol=1e-6)  # count 1e9: practically fixed
    assert exported.meta["env"]["observe_previous_target"] is True and exported.meta["env"]["n_targets"] == 3
    assert "actor initialised from" in capsys.readouterr().out

    # Frozen for the update at 32 steps only: the one at 64 moves the actor.
    out2 = tmp_path / "run2"
    assert train.main(["--preset", "reference", "--backend", "cpu", "--num-envs", "1", "--n-steps", "32", "--total-steps", "64",
                       "--trajectories", "line_x", "--observe-previous-target", "--init-policy", str(init),
                       "--critic-warmup-steps", "32", "--out", str(out2), "--no-tensorboard",
                       "--no-progress-bar"]) == 0
    moved = load_policy(out2 / "policy.npz")
    assert max(np.abs(a - b).max() for a, b in zip(moved.weights, original.weights)) > 1e-6
    assert "critic warm-up over at 64 steps" in capsys.readouterr().out


@pytest.mark.parametrize("n_obs, hidden, extra, message", [
    (22, (64, 64), ["--observe-previous-target"], "hidden layers are [64, 64]"),
    (22, (128, 256, 128), [], "it was made for another layout; the run needs --observe-previous-target)"),
    (19, (128, 256, 128), ["--observe-previous-target"], "observations of size 19"),
])
def test_mismatched_init_policy_is_refused_with_exit_2(train, tmp_path, capsys, n_obs, hidden, extra, message):
    init = _random_policy(n_obs, hidden).save(tmp_path / "init.npz")
    with pytest.raises(SystemExit) as exc:
        train.main(["--preset", "reference", "--backend", "cpu", "--trajectories", "line_x", "--init-policy", str(init), *extra,
                    "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error: --init-policy" in last and message in last, last
    assert not (tmp_path / "run").exists()


def test_the_jax_learner_fine_tunes_a_policy_file_and_holds_its_actor_while_the_critic_warms_up(train, tmp_path):
    """The recipe's learner starts from --init-policy (it trained from scratch without a word
    before): with the critic warm-up covering the whole run, the actor it writes is the file's."""
    init = _random_policy(22, (32, 32)).save(tmp_path / "init.npz")
    common = ["--trajectories", "line_x", "--num-envs", "32", "--n-steps", "8", "--net-arch", "32,32",
              "--total-steps", "512", "--no-tensorboard", "--init-policy", str(init), "--init-log-std", "-2",
              "--no-observe-error-integral", "--no-observe-previous-action"]  # the file's 22-entry layout
    assert train.main([*common, "--critic-warmup-steps", "1000000", "--out", str(tmp_path / "held")]) == 0
    assert train.main([*common, "--out", str(tmp_path / "tuned")]) == 0
    src, held, tuned = (load_policy(p) for p in (init, tmp_path / "held/policy.npz", tmp_path / "tuned/policy.npz"))
    for a, b in zip(src.weights + src.biases, held.weights + held.biases):
        np.testing.assert_allclose(b, a, atol=1e-6)  # float32 copies of the file's layers
    np.testing.assert_allclose(held.obs_mean, src.obs_mean, atol=1e-4)  # statistics credited with 1e9 samples
    assert any(np.abs(a - b).max() > 1e-4 for a, b in zip(src.weights, tuned.weights))  # without the warm-up it learns
    run = json.loads((tmp_path / "held/run.json").read_text())
    assert run["learner"] == "jax" and run["init_policy"]["sha256"] == sha256_file(init)
    np.testing.assert_allclose(load_checkpoint_log_std(tmp_path / "held"), -2.0)


def load_checkpoint_log_std(folder):
    with np.load(folder / "jax_checkpoint.npz") as z:
        paths = json.loads(bytes(z["paths"]).decode())
        index = paths.index(".params['log_std']")
        return z[f"leaf_{index:04d}"]


def test_a_policy_file_that_does_not_fit_the_jax_run_is_refused_before_training(train, tmp_path, capsys):
    init = _random_policy(22, (64, 64)).save(tmp_path / "init.npz")
    with pytest.raises(SystemExit) as exc:
        train.main(["--init-policy", str(init), "--timed-fraction", "1", "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "takes observations of size 22, the run's are 30" in last, last  # the recipe's 29, and the mode entry
    assert "the run needs --no-observe-error-integral --no-observe-previous-action --timed-fraction 0)" in last, last
    assert not (tmp_path / "run").exists()


def test_imitate_subcommand(train, tmp_path, capsys):
    out = tmp_path / "bc.npz"
    assert train.main(["imitate", "--out", str(out), "--trajectories", "line_x", "--rounds", "1",
                       "--episodes", "1", "--epochs", "1", "--net-arch", "32,32"]) == 0
    policy = load_policy(out)
    assert policy.obs_size == 22 and policy.meta["source"]["kind"] == "dagger"
    assert policy.meta["source"]["command"][:2] == ["quadtrack-train", "imitate"]
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        train.main(["imitate", "--out", str(tmp_path / "bc.zip")])
    assert exc.value.code == 2


def test_imitate_clones_the_controller_of_the_vehicle_named_and_a_warm_start_checks_it(train, tmp_path, capsys):
    from quad_envs.task.model import vehicle_record

    out = tmp_path / "racer.npz"
    assert train.main(["imitate", "--out", str(out), "--vehicle", "racer", "--trajectories", "line_x",
                       "--rounds", "1", "--episodes", "1", "--epochs", "1", "--net-arch", "32,32"]) == 0
    env = load_policy(out).meta["env"]
    assert env["vehicle"] == "racer" and env["vehicle_sha256"] == vehicle_record("racer")["sha256"]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:  # cloned on the racer: not a warm start for the Crazyflie
        train.main(["--init-policy", str(out), "--net-arch", "32,32", "--no-observe-error-integral",
                    "--no-observe-previous-action", "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    assert "it was made for vehicle 'racer', the run's --vehicle is 'crazyflie'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    with pytest.raises(SystemExit) as exc:
        train.main(["imitate", "--out", str(tmp_path / "x.npz"), "--vehicle", "no_such_vehicle"])
    assert exc.value.code == 2 and "--vehicle" in capsys.readouterr().err


def test_a_clone_with_the_recipes_observation_warm_starts_the_recipe(train, tmp_path):
    from quad_envs.agents.options import preset_options
    from quad_envs.agents.warm_start import init_policy_problem

    out = tmp_path / "bc29.npz"
    assert train.main(["imitate", "--out", str(out), "--trajectories", "line_x", "--rounds", "1", "--episodes", "1",
                       "--epochs", "1", "--net-arch", "128,128", "--observe-error-integral",
                       "--observe-previous-action"]) == 0
    policy = load_policy(out)
    assert policy.obs_size == 29
    assert policy.meta["env"]["observe_error_integral"] and policy.meta["env"]["observe_previous_action"]
    assert init_policy_problem(str(out), preset_options("recipe", init_policy=str(out))) is None
    bc22 = tmp_path / "bc22.npz"
    assert train.main(["imitate", "--out", str(bc22), "--trajectories", "line_x", "--rounds", "1", "--episodes", "1",
                       "--epochs", "1", "--net-arch", "128,128"]) == 0
    problem = init_policy_problem(str(bc22), preset_options("recipe", init_policy=str(bc22)))
    assert "--no-observe-error-integral --no-observe-previous-action" in problem


def test_the_expert_reads_past_the_error_integral_and_previous_action_entries():
    from quad_envs.agents.imitation import collect_dagger

    kw = dict(action_noise=0.0, reset_noise=0.0, max_steps=60)
    obs22, act22 = collect_dagger(["line_x"], **kw)
    obs29, act29 = collect_dagger(["line_x"], observe_error_integral=True, observe_previous_action=True, **kw)
    assert obs22.shape == (60, 22) and obs29.shape == (60, 29)
    np.testing.assert_allclose(act29, act22, atol=1e-6)  # the same flight: the extra entries change nothing
    np.testing.assert_allclose(obs29[1:, -4:], np.clip(act29[:-1], -1, 1), atol=1e-6)  # the previous action

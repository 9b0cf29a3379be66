"""The training entry point (agents/train.py): short PPO runs on both backends, resume (also
after a SIGKILL), export to the weights-only policy format, and argument errors.

Runs are a few hundred to a few thousand env steps, enough to exercise every file a run
writes; they do not test that learning succeeds. The MJX run compiles twice (first run and
resume) unless JAX's persistent compilation cache, pointed at a temporary folder here, can
serve the second.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from conftest import TINY_JAX, TRAIN  # noqa: E402

from quad_envs.agents import train  # noqa: E402
from quad_envs.agents.export import build_export_parser  # noqa: E402
from quad_envs.agents.options import REFERENCE_N_STEPS, build_train_parser, preset_options  # noqa: E402


def _env(cache: Path | None = None) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if cache is not None:
        env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    return env


def run_train(args, cwd: Path, cache: Path | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    res = subprocess.run([*TRAIN, *map(str, args)], cwd=cwd, env=_env(cache),
                         capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"exit {res.returncode}\nstdout:\n{res.stdout}\nstderr:\n{res.stderr}"
    return res


def read(path: Path) -> dict:
    return json.loads(path.read_text())


def assert_export_matches(run_dir: Path, policy_file: Path | None = None) -> None:
    """The exported policy acts like SB3's deterministic predict on normalised observations."""
    from stable_baselines3 import PPO

    from quad_envs.benchmark.policy_file import load_policy

    policy_file = policy_file or run_dir / "policy.npz"
    assert policy_file.stat().st_size < 1_000_000
    with np.load(policy_file, allow_pickle=False) as z:  # weights only: no pickled objects
        assert "w0" in z.files and "obs_mean" in z.files
    policy = load_policy(policy_file)
    model = PPO.load(run_dir / "checkpoint.zip", device="cpu")
    with open(run_dir / "vecnormalize.pkl", "rb") as f:
        vecnorm = pickle.load(f)

    rng = np.random.default_rng(0)
    n_obs = model.observation_space.shape[0]
    std = np.sqrt(vecnorm.obs_rms.var)
    obs = np.concatenate([
        rng.uniform(-2.0, 2.0, (200, n_obs)),
        vecnorm.obs_rms.mean + std * rng.normal(0.0, 3.0, (200, n_obs)),
        vecnorm.obs_rms.mean + std * rng.normal(0.0, 30.0, (56, n_obs)),  # beyond clip_obs
    ]).astype(np.float32)
    expected, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
    got = policy(obs)
    np.testing.assert_allclose(got, expected, atol=1e-5, rtol=0)
    assert np.abs(got).max() <= 1.0
    assert policy.activation == "elu" and [w.shape[0] for w in policy.weights] == [128, 256, 128, 4]
    assert policy.obs_clip == vecnorm.clip_obs and policy.obs_epsilon == vecnorm.epsilon

    opts = read(run_dir / "run.json")["options"]
    env, source = policy.meta["env"], policy.meta["source"]
    assert env["action_mode"] == opts["action_mode"] and env["reward_variant"] == opts["reward_variant"]
    assert env["trajectories"] == opts["trajectory_names"] and env["n_targets"] == 3
    assert source["num_timesteps"] == model.num_timesteps and source["run_id"] == run_dir.name


def assert_run_files(run_dir: Path) -> dict:
    for name in ("checkpoint.zip", "vecnormalize.pkl", "checkpoint.json", "run.json", "policy.npz", "progress.csv"):
        assert (run_dir / name).is_file(), name
    run = read(run_dir / "run.json")
    for key in ("stable-baselines3", "torch", "jax", "mujoco", "gymnasium", "numpy", "python", "quad_envs"):
        assert key in run["versions"]
    for key in ("host", "platform", "cpu_count", "torch_device", "jax_devices"):
        assert key in run["hardware"]
    assert " cores, " in run["hardware"]["host"]  # the CPU model and core count (provenance.hardware)
    assert run["learner"] == "sb3" and run["options"]["learner"] == "sb3"
    split = run["time_split"]
    for key in ("env_step_s", "policy_inference_s", "learner_update_s", "steps_per_s", "wall_s"):
        assert split[key] is not None and split[key] >= 0, key
    assert run["steps_per_s"] > 0
    header = {k for csv in run_dir.glob("progress*.csv") for k in csv.read_text().splitlines()[0].split(",")}
    for key in ("quadtrack/tracking_error", "quadtrack/reward_proximity", "quadtrack/reward", "train/approx_kl"):
        assert key in header, key
    return run


# ------------------------------------------------------------------------------ MJX
@pytest.fixture(scope="module")
def mjx_run(tmp_path_factory):
    """16 MJX envs x 16 steps, the reference_script preset: 768 steps, then resumed to 1280."""
    pytest.importorskip("jax")
    root = tmp_path_factory.mktemp("mjx")
    cache = root / "jax_cache"
    run_dir = root / "run"
    common = ["--no-progress-bar"]
    run_train(["--preset", "reference", "--backend", "mjx", "--num-envs", 16, "--total-steps", 768, "--checkpoint-every", 256,
               "--trajectories", "line_x", "--preset", "reference_script", "--seed", 1, "--out", run_dir,
               "--tensorboard", *common], root, cache)
    first = read(run_dir / "checkpoint.json")
    first_run = read(run_dir / "run.json")
    resumed = run_train(["--resume", "--out", run_dir, "--total-steps", 1280, "--gamma", 0.5, *common], root, cache)
    return run_dir, first, first_run, resumed


def test_mjx_train_resume_export(mjx_run):
    from stable_baselines3 import PPO

    run_dir, first, first_run, resumed = mjx_run
    assert first["num_timesteps"] == 768 and first["final"]  # 3 rollouts of 16 envs x 16 steps
    assert first_run["status"] == "finished" and first_run["options"]["backend"] == "mjx"
    assert first_run["options"]["n_steps"] == 16 and first_run["options"]["num_envs"] == 16
    assert list((run_dir / "tensorboard").glob("events.out.tfevents.*"))

    run = assert_run_files(run_dir)
    assert (run_dir / "progress.resume1.csv").is_file()
    final = read(run_dir / "checkpoint.json")
    assert final["num_timesteps"] == 1280
    assert PPO.load(run_dir / "checkpoint.zip", device="cpu").num_timesteps == 1280
    assert [s["start_steps"] for s in run["segments"]] == [0, 768]
    assert run["segments"][1]["num_timesteps"] == 1280 and run["total_steps"] == 1280
    # Resume keeps the recorded options (the preset's gamma), warns about the one given.
    assert run["options"]["gamma"] == 0.975 and run["options"]["lr_schedule"] == "kl_adaptive"
    assert "--gamma 0.5 ignored" in resumed.stderr
    assert 1e-6 <= final["learning_rate"] <= 1e-2
    assert_export_matches(run_dir)


def test_export_command(mjx_run, tmp_path):
    run_dir = mjx_run[0]
    out = tmp_path / "exported.npz"
    assert train.main(["export", str(run_dir), "--out", str(out)]) == 0
    assert_export_matches(run_dir, out)
    with np.load(out) as a, np.load(run_dir / "policy.npz") as b:
        for k in b.files:
            if k != "meta":
                np.testing.assert_array_equal(a[k], b[k])


# ------------------------------------------------------------------------------ CPU
def test_cpu_kill_and_resume(tmp_path):
    """SubprocVecEnv over 2 CPU envs: SIGKILL after the first checkpoint, resume, reach the target."""
    run_dir = tmp_path / "run"
    args = ["--preset", "reference", "--backend", "cpu", "--num-envs", 2, "--n-steps", 32, "--total-steps", 10_000_000,
            "--checkpoint-every", 64, "--trajectories", "line_x", "--out", run_dir, "--seed", 5,
            "--no-progress-bar", "--no-tensorboard"]
    proc = subprocess.Popen([*TRAIN, *map(str, args)], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 150
        while not (run_dir / "checkpoint.json").exists():
            if proc.poll() is not None:
                pytest.fail(f"training exited early ({proc.returncode}):\n{proc.stdout.read()}")
            if time.monotonic() > deadline:
                pytest.fail("no checkpoint within 150 s")
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the trainer and its env workers
        proc.wait(timeout=30)
        proc.stdout.close()
    killed = read(run_dir / "checkpoint.json")["num_timesteps"]
    assert killed >= 64 and killed % 64 == 0
    assert read(run_dir / "run.json")["status"] == "running"

    target = killed + 192
    run_train(["--resume", "--out", run_dir, "--total-steps", target, "--no-progress-bar"], tmp_path)
    final = read(run_dir / "checkpoint.json")["num_timesteps"]
    assert final >= killed and final >= target and final == target  # 64-step rollouts divide 192
    run = assert_run_files(run_dir)
    assert run["status"] == "finished"
    assert [s["start_steps"] for s in run["segments"]] == [0, killed]
    assert run["seeds"]["env_seeds"] == [5, 5 + killed]
    assert run["options"]["backend"] == "cpu" and run["options"]["num_envs"] == 2
    assert_export_matches(run_dir)


# ------------------------------------------------------------------------------ JAX learner
def _start(args, cwd: Path, cache: Path) -> subprocess.Popen:
    return subprocess.Popen([*TRAIN, *map(str, args)], cwd=cwd, env=_env(cache),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _wait_for_checkpoint(proc: subprocess.Popen, info: Path, past: int = -1, timeout: float = 240) -> None:
    """Until ``info`` records more than ``past`` env steps."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if read(info)["num_timesteps"] > past:
                return
        except (FileNotFoundError, ValueError, KeyError):
            pass
        if proc.poll() is not None:
            pytest.fail(f"training exited early ({proc.returncode}):\n{proc.stdout.read()}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"no checkpoint past {past} steps within {timeout} s")
        time.sleep(0.05)


def _progress_steps(run_dir: Path) -> list[int]:
    import csv

    with open(run_dir / "progress.csv", newline="") as f:
        return [int(float(row["env_steps"])) for row in csv.DictReader(f)]


def test_jax_sigterm_then_kill_9_then_resume(tmp_path):
    """The default learner: SIGTERM writes a checkpoint and exits 143; the resumed run is killed
    with SIGKILL after its next checkpoint; the second resume continues from that checkpoint's
    update count to --total-steps, and progress.csv holds each update once (rows are logged every
    3 updates, checkpoints every 2, so some rows were pending at each checkpoint and some were
    logged past the one the run resumes from)."""
    pytest.importorskip("jax")
    run_dir = tmp_path / "run"  # the compilation cache is the session's (conftest.py)
    cache = None
    spu = 16 * 8  # env steps an update
    # the rate falls over a 600 s time budget from the first update on: each resume must go on from its
    # checkpoint's rate (it restarted at the full rate before 2026-12-25)
    args = [*TINY_JAX, "--total-steps", 10**7, "--checkpoint-every", 2 * spu, "--log-every", 3, "--out", run_dir,
            "--no-progress-bar", "--lr-schedule", "linear", "--lr-decay-start", "0", "--time-budget", 600]

    proc = _start(args, tmp_path, None)
    try:
        _wait_for_checkpoint(proc, run_dir / "checkpoint.json")
        assert read(run_dir / "run.json")["status"] == "running"  # written at the start, resumable from now on
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, out
    stopped = read(run_dir / "checkpoint.json")
    run = read(run_dir / "run.json")
    assert run["status"] == "stopped: signal SIGTERM" and run["env_steps"] == stopped["num_timesteps"]
    assert (run_dir / "policy.npz").is_file() and "quadtrack-bench --policy" in out
    assert _progress_steps(run_dir) == list(range(spu, stopped["num_timesteps"] + 1, spu))

    proc = _start(["--resume", "--out", run_dir, "--total-steps", 10**7, "--no-progress-bar"], tmp_path, cache)
    try:
        _wait_for_checkpoint(proc, run_dir / "checkpoint.json", past=stopped["num_timesteps"])
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
    killed = read(run_dir / "checkpoint.json")
    assert killed["num_timesteps"] > stopped["num_timesteps"] and killed["num_timesteps"] == killed["update"] * spu

    target = killed["num_timesteps"] + 3 * spu
    res = run_train(["--resume", "--out", run_dir, "--total-steps", target, "--no-progress-bar"], tmp_path, cache)
    final, run = read(run_dir / "checkpoint.json"), read(run_dir / "run.json")
    assert final["num_timesteps"] == target and final["update"] == target // spu and final["final"]
    assert run["status"] == "finished" and run["env_steps"] == target
    assert [g["start_steps"] for g in run["segments"]] == [0, stopped["num_timesteps"], killed["num_timesteps"]]
    assert _progress_steps(run_dir) == list(range(spu, target + 1, spu))  # each update once
    assert f"resuming in {run_dir}" in res.stdout
    with open(run_dir / "progress.csv") as f:
        rates = [float(row["learning_rate"]) for row in csv.DictReader(f)]
    assert rates[0] < 1e-3 and all(b <= a for a, b in zip(rates, rates[1:])), rates  # on through both resumes
    assert 0 < stopped["schedule_time_share"] < killed["schedule_time_share"] < final["schedule_time_share"] < 1

    exported = tmp_path / "exported.npz"
    assert train.main(["export", str(run_dir), "--out", str(exported)]) == 0
    from quad_envs.benchmark.policy_file import load_policy

    a, b = load_policy(exported), load_policy(run_dir / "policy.npz")
    obs = np.random.default_rng(0).normal(size=(8, a.meta["obs_size"]))
    np.testing.assert_array_equal(a(obs), b(obs))  # the export of the final checkpoint is the run's policy


def test_time_budget_stops_at_a_rollout_boundary(tmp_path, capsys):
    """One DummyVecEnv env in-process; the budget is spent in setup, so one rollout runs."""
    out = tmp_path / "run"
    assert train.main(["--preset", "reference", "--backend", "cpu", "--num-envs", "1", "--n-steps", "32", "--total-steps", "100000",
                       "--time-budget", "0.01", "--trajectories", "line_x", "--out", str(out),
                       "--no-tensorboard", "--no-progress-bar"]) == 0
    assert read(out / "checkpoint.json")["num_timesteps"] == 32
    run = read(out / "run.json")
    assert run["status"] == "stopped: time budget" and run["total_steps"] == 32
    assert "steps/s" in capsys.readouterr().out


# ------------------------------------------------------------------------------ options
def test_kl_adaptive_rule():
    from quad_envs.agents.callbacks import kl_adaptive_lr as f
    assert f(1e-3, 0.05, 0.016) == pytest.approx(1e-3 / 1.5)
    assert f(1e-3, 0.001, 0.016) == pytest.approx(1.5e-3)
    assert f(1e-3, 0.016, 0.016) == 1e-3
    assert f(1.2e-6, 1.0, 0.016) == 1e-6
    assert f(9e-3, 0.0, 0.016) == 1e-2


def test_presets_are_the_reference():
    ref, script = preset_options("reference"), preset_options("reference_script")
    assert (ref.gamma, ref.gae_lambda, ref.learning_rate, ref.ent_coef) == (0.98, 0.95, 3e-4, 0.01)
    assert (ref.clip_range, ref.clip_range_vf, ref.n_epochs, ref.mini_batches, ref.max_grad_norm) == (0.2, 0.2, 8, 8, 1.0)
    assert ref.net_arch == (128, 256, 128) and ref.activation == "elu" and ref.norm_obs and ref.norm_reward
    assert (script.gamma, script.learning_rate, script.lr_schedule, script.ent_coef) == (0.975, 1e-3, "kl_adaptive", 0.05)
    assert REFERENCE_N_STEPS == 16  # n_steps on mjx; max(16, 2048 // num_envs) on cpu


def test_every_option_has_help():
    for parser in (build_train_parser(), build_export_parser()):
        for action in parser._actions:
            assert action.help, action.option_strings or action.dest


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--num-envs", "0"], "positive integer"),
        (["--total-steps", "-5"], "positive integer"),
        (["--backend", "gpu"], "invalid choice"),
        (["--reward-variant", "nope"], "invalid choice"),
        (["--trajectories", "no_such_trajectory"], "unknown trajectory"),
        (["--trajectories", "line_x,nope"], "unknown trajectory"),
        (["--gamma", "1.5"], "(0, 1]"),
        (["--net-arch", "a,b"], "layer widths"),
        (["--resume"], "--resume needs --out"),
        (["--resume", "--out", "{tmp}/empty"], "no checkpoint"),
        (["--out", "{tmp}/used"], "already holds a run"),
        (["export", "{tmp}/missing.zip"], "checkpoint not found"),
        (["train", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_arguments_exit_2(argv, message, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "run.json").write_text("{}")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    with pytest.raises(SystemExit) as exc:
        train.main(argv)
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("quadtrack-train") and "error:" in last and message in last, last


def test_console_script_target():
    """The installed entry point ``quad_envs.agents.train:main`` (only when the package is installed)."""
    spec = importlib.util.find_spec("quad_envs.agents")
    if spec is None:
        pytest.skip("quad_envs.agents exists only in an installed package")
    from quad_envs.agents.train import main

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0


def test_the_linear_schedule_sets_sb3s_rate_before_each_update():
    import types

    from quad_envs.agents.callbacks import LinearLR

    opts = preset_options("reference", lr_schedule="linear", learning_rate=1e-3, total_steps=1000)
    callback = LinearLR(opts)
    callback.model = types.SimpleNamespace(num_timesteps=250)
    callback._on_rollout_end()  # SB3 calls it after each rollout, before train() reads lr_schedule
    assert callback.model.learning_rate == pytest.approx(7.5e-4)
    assert callback.model.lr_schedule(1.0) == pytest.approx(7.5e-4)


def test_a_resumed_run_goes_on_along_its_time_budget_schedule():
    """A run resumed where half of its time budget's schedule was done reads the schedule clock from
    there: the rest is spread over this invocation's budget (SB3's callback and the JAX learner alike);
    a checkpoint without the share (written before 2026-12-25) or with a bad one restarts it."""
    import types

    from quad_envs.agents.callbacks import LinearLR
    from quad_envs.agents.run_folder import resumed_time_share

    opts = preset_options("reference", lr_schedule="linear", learning_rate=1e-3, total_steps=10**9, time_budget=100.0)
    assert opts.schedule_clock(0.0, 0.5) == 50.0 and opts.schedule_clock(100.0, 0.5) == 100.0
    assert opts.time_share(opts.schedule_clock(20.0, 0.5), 0.5) == pytest.approx(0.6)
    assert preset_options("reference").time_share(5.0, 0.3) == 0.3  # no budget: the share is kept
    callback = LinearLR(opts, lambda: opts.schedule_clock(0.0, 0.5))
    callback.model = types.SimpleNamespace(num_timesteps=10)
    callback._on_rollout_end()
    assert callback.model.learning_rate == pytest.approx(5e-4)  # halfway, not back at 1e-3
    assert [resumed_time_share(info) for info in ({"schedule_time_share": 0.25}, {}, {"schedule_time_share": True},
                                                 {"schedule_time_share": 1.5})] == [0.25, 0.0, 0.0, 0.0]

"""quadtrack-train's options (one dataclass, the single source of every default), its parse-time
errors, the learner dispatch, and the safety of its run folders: nothing is unpickled unless its
SHA-256 is the one the trainer recorded (or --trust-checkpoint), and a damaged checkpoint gives a
one-line error and the previous intact one to resume from."""

from __future__ import annotations

import dataclasses
import json
import pickle
import sys
import types
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from conftest import TINY_JAX  # noqa: E402

from quad_envs.agents import train  # noqa: E402
from quad_envs.agents import options as options_module  # noqa: E402
from quad_envs.agents.options import PRESETS, TrainOptions, build_train_parser  # noqa: E402


def parse(argv):
    parser = build_train_parser()
    return options_module.options_from_given(options_module.given_options(parser.parse_args(argv)))


def exit_2(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        train.main([str(a) for a in argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and not any("Traceback" in line for line in err), err
    return err[-1]


# ------------------------------------------------------------------------------ one source of defaults
def test_parser_defaults_are_the_dataclass_defaults():
    assert parse(["--preset", "reference"]) == TrainOptions()
    # without --preset, a run takes the recipe; its DR is switched off by name
    assert parse([]).domain_randomization == "train,wind_force=0:0.06" and parse(["--domain-randomization", "off"]).domain_randomization is None
    assert options_module.DEFAULT_PRESET == "recipe" and parse([]) == options_module.preset_options("recipe")
    assert parse([]).learner == "jax" and TrainOptions().learner == "sb3"
    parser = build_train_parser()
    flags = {a.dest: a for a in parser._actions if a.option_strings}
    for f in dataclasses.fields(TrainOptions):
        if not f.metadata["cli"]:
            assert f.name not in flags
            continue
        action = flags[f.name]
        assert action.option_strings[0] == "--" + f.name.replace("_", "-")
        assert options_module.FIELD_DOCS[f.name] in action.help  # the docstring is the help
        assert "(default: " in action.help


def test_every_field_has_a_docstring():
    assert set(options_module.FIELD_DOCS) == {f.name for f in dataclasses.fields(TrainOptions)}
    assert all(len(doc) > 5 for doc in options_module.FIELD_DOCS.values())


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_a_preset_changes_only_the_fields_it_names(name):
    base, preset = TrainOptions(), parse(["--preset", name])  # TrainOptions() is the reference preset
    changed = {f.name for f in dataclasses.fields(TrainOptions) if getattr(base, f.name) != getattr(preset, f.name)}
    assert changed == set(PRESETS[name]) | ({"preset"} if name != base.preset else set())
    for key, value in PRESETS[name].items():
        assert getattr(preset, key) == value
    # An option given explicitly wins over the preset.
    assert parse(["--preset", name, "--gamma", "0.5"]).gamma == 0.5


def test_options_are_frozen_and_round_trip_through_run_json():
    opts = parse(["--net-arch", "64,32", "--seed", "3", "--out", "x"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.gamma = 0.1
    record = json.loads(json.dumps(opts.record()))
    assert "out" not in record and "resume" not in record  # per-invocation flags are not run options
    assert TrainOptions.from_record(record) == dataclasses.replace(opts, out=None)


def test_a_warm_start_takes_the_warm_start_std_unless_one_is_given():
    assert parse([]).init_log_std == PRESETS["recipe"]["init_log_std"] == -0.7  # from scratch: the preset's
    assert parse(["--init-policy", "bc.npz"]).init_log_std is None  # resolved to DEFAULT_INIT_LOG_STD
    assert parse(["--init-policy", "bc.npz", "--init-log-std", "-2"]).init_log_std == -2.0
    assert parse(["--init-log-std", "-1"]).init_log_std == -1.0


@pytest.mark.parametrize("schedule", ["constant", "kl_adaptive"])
def test_another_lr_schedule_leaves_the_presets_linear_shape(schedule):
    opts = parse(["--lr-schedule", schedule])  # the recipe's decay start and floor are linear-only
    assert opts.preset == "recipe" and opts.lr_schedule == schedule
    assert (opts.lr_decay_start, opts.lr_final) == (0.0, 0.0)
    given = parse(["--lr-schedule", schedule, "--lr-final", "0.5"])  # given: kept, then refused by train
    assert given.lr_final == 0.5


def test_an_old_run_json_options_dict_is_read():
    """run.json as written before the options dataclass: a plain dict, lists, no learner field."""
    old = {"backend": "cpu", "num_envs": 2, "trajectories": "line_x", "trajectory_names": ["line_x"],
           "reward_variant": "report", "action_mode": "ctbr", "reset_noise": 0.0, "preset": "reference",
           "n_steps": 32, "gamma": 0.98, "net_arch": [128, 256, 128], "activation": "elu", "seed": 5,
           "total_steps": 1000, "time_budget": None, "checkpoint_every": 64, "device": "auto",
           "torch_threads": None, "progress_bar": None, "tensorboard": False, "init_policy": None,
           "critic_warmup_steps": 0, "target_kl": None, "some_removed_option": 1}
    opts = TrainOptions.from_record(old)
    assert opts.learner == "sb3" and opts.net_arch == (128, 256, 128) and opts.trajectory_names == ("line_x",)
    assert opts.observe_previous_target is False and opts.num_envs == 2 and opts.seed == 5


# ------------------------------------------------------------------------------ parse-time errors
@pytest.mark.parametrize("argv, message", [
    (["--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
    (["--gamma", "2"], "(0, 1]"),
    (["--random-start", "1.5"], "must be a number in [0, 1], got 1.5"),
    (["--stall-steps", "-3"], "must be an integer >= 0"),
    (["--capture-radius", "0"], "must be a positive finite number"),
    (["--domain-randomization", "none"], "must be train, eval or off, got 'none'"),
    (["--domain-randomization", "train,wind=0:1"], "'wind=0:1' is not FIELD=VALUE"),
    (["--trajectories", "nope"], "unknown trajectory"),
    (["--trajectories", "circle,"], "--trajectories 'circle,': 'circle,' has an empty entry"),
    (["--net-arch", "64,,64"], "layer widths"),
    (["--resume-previous"], "--resume-previous goes with --resume"),
    (["--timed-speeds", "3,1"], "must be LO,HI with 0 < LO <= HI (m/s), got '3,1'"),
    (["--timed-speeds", "fast"], "expected LO,HI speeds in m/s, got 'fast'"),
    (["--timed-fraction", "0.3", "--preset", "reference"], "--timed-fraction mixes reference modes in the JAX "
     "learner's batch; it needs --learner jax"),
    (["--timed-fraction", "0.0001", "--num-envs", "64"], "of 64 envs gives the timed reference no env"),
    (["--reward-scales", "timed.schedule_error=-10"], "--reward-scales timed.schedule_error weight the timed "
     "reference, which no env flies without --timed-fraction"),
    (["--timed-fraction", "1", "--reward-scales", "timed.lag=1"], "unknown timed reward terms ['timed.lag']"),
    (["--lr-schedule", "constant", "--lr-decay-start", "0.5"], "--lr-decay-start and --lr-final shape the linear schedule; --lr-schedule is constant"),
    (["--lr-schedule", "linear", "--lr-decay-start", "1"], "--lr-decay-start: must be a number in [0, 1), got 1"),
    (["--lr-schedule", "linear", "--lr-final", "nan"], "--lr-final: must be a number in [0, 1], got nan"),
    (["--dr-curriculum", "hard"], "--dr-curriculum: must be train, eval or off, got 'hard'"),
    (["--dr-curriculum-span", "0.8,0.2"], "must be START,END shares of the run with 0 <= START < END <= 1, got '0.8,0.2'"),
    (["--dr-curriculum", "eval", "--preset", "reference"], "--dr-curriculum moves the JAX learner's DR ranges"),
    (["--dr-curriculum", "eval,push_steps=5"], "a DR curriculum keeps push_steps (20); its end has 5"),
    (["--privileged-critic", "--preset", "reference"], "--privileged-critic is an option of the JAX learner"),
    (["--privileged-critic", "--domain-randomization", "off"], "--privileged-critic shows the critic the DR draw; "
     "it needs --domain-randomization"),
    (["--privileged-critic", "--shared-trunk"], "it cannot share a trunk (--shared-trunk)"),
    (["--action-std-final", "0.05", "--preset", "reference"], "--action-std-final anneals the JAX learner's action noise"),
    (["--action-std-final", "0"], "--action-std-final: must be a positive finite number, got 0"),
    (["--action-std-max", "0.3", "--preset", "reference"], "--action-std-max caps the JAX learner's action noise"),
    (["--action-std-max", "nan"], "--action-std-max: must be a positive finite number, got nan"),
    (["--smooth-temporal", "0.1", "--preset", "reference"], "--smooth-temporal and --smooth-spatial are terms of the "
     "JAX learner's loss"),
    (["--smooth-spatial", "-1"], "--smooth-spatial: must be a finite number >= 0, got -1"),
    (["--preset", "reference", "--mini-batches", "100000", "--num-envs", "1", "--n-steps", "16", "--backend", "cpu"], "is smaller than"),
    # issue 23 row 8: refused by the env's or the JAX learner's checks, now before anything is written
    (["--reward-scales", "bogus=1"], "unknown reward terms ['bogus']"),
    (["--preset", "reference", "--backend", "cpu", "--trajectories", "line_x", "--capture-radius", "0.6"],
     "capture_radius must be a number in (0, corridor_radius"),
    (["--devices", "99"], "--devices 99: JAX sees only"),
    (["--num-envs", "17", "--n-steps", "1", "--mini-batches", "8"], "must be divisible by mini_batches (8)"),
])
def test_parse_errors_exit_2_and_leave_no_out_folder(argv, message, tmp_path, capsys):
    out = tmp_path / "new_run"
    last = exit_2([*argv, "--out", out], capsys)
    assert last.startswith("quadtrack-train") and "error:" in last and message in last, last
    assert not out.exists()


def test_jax_learner_missing_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    import quad_envs.agents

    monkeypatch.setitem(sys.modules, "quad_envs.agents.jax_learner", None)  # import fails as if not installed
    monkeypatch.delattr(quad_envs.agents, "jax_learner", raising=False)
    out = tmp_path / "run"
    last = exit_2(["--learner", "jax", "--trajectories", "line_x", "--out", out], capsys)
    assert "--learner jax: the JAX learner is not installed" in last
    assert not out.exists()


def test_jax_learner_gets_the_options(monkeypatch, tmp_path):
    calls = []
    fake = types.ModuleType("quad_envs.agents.jax_learner")
    fake.train = lambda options, out, resume, **kw: calls.append((options, out, resume)) or {"status": "finished"}
    monkeypatch.setitem(sys.modules, "quad_envs.agents.jax_learner", fake)
    import quad_envs.agents

    monkeypatch.setattr(quad_envs.agents, "jax_learner", fake, raising=False)
    out = tmp_path / "run"
    assert train.main(["--learner", "jax", "--num-envs", "4", "--trajectories", "line_x",
                       "--gamma", "0.9", "--out", str(out)]) == 0
    (options, got_out, resume), = calls
    assert isinstance(options, TrainOptions) and options.learner == "jax" and got_out == out and resume is False
    assert options.gamma == 0.9 and options.num_envs == 4 and options.trajectory_names == ("line_x",)
    assert options.backend == "mjx" and options.n_steps == 16



def test_mixed_procedural_spec_resolves_to_a_flyable_pool_for_both_learners(monkeypatch, tmp_path):
    """"all+procedural": the recorded names keep the procedural token and leave out a trajectory
    the task's rules refuse (here "cross", by a stricter test rule: named explicitly in a list,
    the envs would refuse it); DR reaches the env keywords."""
    import numpy as np

    from quad_envs import trajectories
    from quad_envs.agents.options import ENV_OPTIONS
    from quad_envs.runtimes import pools

    cross = trajectories.load("cross").points
    monkeypatch.setattr(pools, "unflyable_reason",
                        lambda points, task: "a test rule" if np.array_equal(points, cross) else None)

    calls = []
    fake = types.ModuleType("quad_envs.agents.jax_learner")
    fake.train = lambda options, out, resume, **kw: calls.append(options) or {"status": "finished"}
    monkeypatch.setitem(sys.modules, "quad_envs.agents.jax_learner", fake)
    import quad_envs.agents

    monkeypatch.setattr(quad_envs.agents, "jax_learner", fake, raising=False)
    with pytest.warns(UserWarning, match="cross"):
        assert train.main(["--learner", "jax", "--num-envs", "4", "--trajectories", "all+procedural",
                           "--domain-randomization", "train", "--out", str(tmp_path / "run")]) == 0
    (options,) = calls
    names = options.trajectory_names
    assert names[-1] == "procedural" and "cross" not in names and "circle" in names
    assert options.domain_randomization == "train" and "domain_randomization" in ENV_OPTIONS
    assert options.env_kwargs()["domain_randomization"] == "train"

# ------------------------------------------------------------------------------ run folders
class WritesMarker:
    """A pickle payload: unpickling it creates the file ``path`` (standing in for any code)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A finished 64-step CPU run with a checkpoint at 32 (the previous one) and at 64."""
    out = tmp_path_factory.mktemp("train") / "run"
    assert train.main(["--preset", "reference", "--backend", "cpu", "--num-envs", "1", "--n-steps", "32", "--total-steps", "64",
                       "--checkpoint-every", "32", "--trajectories", "line_x", "--out", str(out),
                       "--no-tensorboard", "--no-progress-bar"]) == 0
    return out


def copy_run(run_dir: Path, tmp_path: Path) -> Path:
    import shutil

    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


def test_checkpoints_record_digests_and_keep_the_previous(run_dir):
    from quad_envs._files import sha256_file

    latest, prev = (json.loads((run_dir / n).read_text()) for n in ("checkpoint.json", "checkpoint.prev.json"))
    assert latest["num_timesteps"] == 64 and prev["num_timesteps"] == 32
    assert latest["sha256"] == {"model": sha256_file(run_dir / "checkpoint.zip"),
                                "vecnormalize": sha256_file(run_dir / "vecnormalize.pkl")}
    assert prev["sha256"]["model"] == sha256_file(run_dir / "checkpoint.prev.zip")


def test_a_crafted_pickle_is_refused_and_never_runs(run_dir, tmp_path, capsys):
    run = copy_run(run_dir, tmp_path)
    marker = tmp_path / "pwned"
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(WritesMarker(marker)))
    for argv in (["export", run, "--out", tmp_path / "p.npz"], ["--resume", "--out", run, "--total-steps", "96"]):
        last = exit_2(argv, capsys)
        assert "vecnormalize.pkl does not match the SHA-256" in last, last
        assert not marker.exists()
    # The payload is live: with the user's explicit consent it runs (what export did before).
    assert train.main(["export", str(run), "--out", str(tmp_path / "p.npz"), "--trust-checkpoint"]) == 0
    assert marker.exists()
    marker.unlink()
    # A foreign checkpoint (no run folder record): refused without --trust-checkpoint.
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "model.zip").write_bytes(pickle.dumps(WritesMarker(marker)))
    last = exit_2(["export", foreign / "model.zip"], capsys)
    assert "--trust-checkpoint" in last and not marker.exists()
    # --init-policy reads weights-only files only: a pickle is refused, not run.
    (tmp_path / "init.npz").write_bytes(pickle.dumps(WritesMarker(marker)))
    last = exit_2(["--preset", "reference", "--backend", "cpu", "--trajectories", "line_x", "--init-policy", tmp_path / "init.npz",
                   "--out", tmp_path / "r2"], capsys)
    assert "--init-policy" in last and not marker.exists()


def test_an_old_run_folder_without_digests_resumes_with_trust(run_dir, tmp_path, capsys):
    run = copy_run(run_dir, tmp_path)
    for name in ("checkpoint.json", "checkpoint.prev.json"):
        info = json.loads((run / name).read_text())
        del info["sha256"]
        (run / name).write_text(json.dumps(info))
    last = exit_2(["--resume", "--out", run, "--total-steps", "96"], capsys)
    assert "records no SHA-256" in last and "--trust-checkpoint" in last
    good = (run / "checkpoint.zip").read_bytes()
    (run / "checkpoint.zip").write_bytes(good[:1000])  # truncated, and no digest to tell
    last = exit_2(["--resume", "--out", run, "--total-steps", "96", "--trust-checkpoint"], capsys)
    assert f"{run / 'checkpoint.zip'} cannot be loaded" in last, last
    (run / "checkpoint.zip").write_bytes(good)
    assert train.main(["--resume", "--out", str(run), "--total-steps", "96", "--trust-checkpoint"]) == 0
    assert json.loads((run / "checkpoint.json").read_text())["num_timesteps"] == 96
    assert train.main(["export", str(run)]) == 0  # the new checkpoint records its digests


@pytest.mark.parametrize("damage, name", [("json", "checkpoint.json"), ("zip", "checkpoint.zip")])
def test_a_damaged_checkpoint_names_the_file_and_offers_the_previous(run_dir, tmp_path, capsys, damage, name):
    run = copy_run(run_dir, tmp_path)
    path = run / name
    if damage == "json":
        path.write_text(path.read_text()[:40])
    else:
        path.write_bytes(path.read_bytes()[:1000])  # truncated
    last = exit_2(["--resume", "--out", run, "--total-steps", "96"], capsys)
    assert str(path) in last and "--resume-previous" in last and "32 steps" in last, last
    assert train.main(["--resume", "--resume-previous", "--out", str(run), "--total-steps", "96"]) == 0
    run_json = json.loads((run / "run.json").read_text())
    assert [s["start_steps"] for s in run_json["segments"]] == [0, 32]
    assert json.loads((run / "checkpoint.json").read_text())["num_timesteps"] == 96


def test_damaged_checkpoint_without_an_intact_previous_is_a_one_line_error(run_dir, tmp_path, capsys):
    run = copy_run(run_dir, tmp_path)
    (run / "checkpoint.json").write_text("{not json")
    (run / "checkpoint.prev.json").write_text("[]")
    last = exit_2(["--resume", "--out", run], capsys)
    assert "checkpoint.json is damaged" in last and "--resume-previous" not in last
    last = exit_2(["--resume", "--resume-previous", "--out", run], capsys)
    assert "checkpoint.prev.json is damaged" in last


# ------------------------------------------------------------------------------ one-line errors, output paths
@pytest.mark.parametrize("argv", [["--num-envs", "0"], ["--bogus"], ["train", "--backend", "gpu"],
                                  ["export"], ["imitate", "--rounds", "x"]])
def test_a_parse_error_is_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        train.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadtrack-train") and ": error: " in err[0], err


def test_out_an_existing_file_is_refused_and_left_alone(tmp_path, capsys):
    path = tmp_path / "notes.txt"
    path.write_text("mine")
    last = exit_2(["--trajectories", "line_x", "--out", path], capsys)
    assert f"--out {path} is a file, not a folder" in last
    assert path.read_text() == "mine"


def test_a_non_empty_folder_that_is_no_run_is_refused(tmp_path, capsys):
    """Debatable case of issue 23, decided: a new run goes into a new or empty folder only, so
    that nothing of the user's is overwritten; --resume is for run folders."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "progress.csv").write_text("my data\n")
    last = exit_2(["--trajectories", "line_x", "--out", out], capsys)
    assert f"--out {out} is not empty and holds no quadtrack-train run" in last
    assert [p.name for p in out.iterdir()] == ["progress.csv"] and (out / "progress.csv").read_text() == "my data\n"
    assert "--resume: no checkpoint in" in exit_2(["--resume", "--out", out], capsys)


def test_a_run_folder_in_use_is_refused_and_a_killed_holder_does_not_block(tmp_path, capsys):
    import subprocess
    import signal

    from quad_envs.agents.run_folder import LOCK, RunFolderError, lock_run_folder

    out = tmp_path / "run"
    held = lock_run_folder(out)  # another process's run, as far as the lock is concerned
    try:
        last = exit_2(["--preset", "reference", "--backend", "cpu", "--trajectories", "line_x", "--out", out], capsys)
        assert f"{out} is in use by another quadtrack-train (pid " in last, last
        assert "is in use by another quadtrack-train" in exit_2(["--resume", "--out", out], capsys)
        assert [p.name for p in out.iterdir()] == [LOCK]  # nothing written
        (out / "run.json").write_text("{}")  # the other run has started: still "in use", not "pass --resume"
        assert "is in use by another quadtrack-train" in exit_2(["--trajectories", "line_x", "--out", out], capsys)
    finally:
        held.close()
    code = ("import sys, time; from quad_envs.agents.run_folder import lock_run_folder; "
            "h = lock_run_folder(__import__('pathlib').Path(sys.argv[1])); print('locked', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(RunFolderError, match="in use by another quadtrack-train"):
            lock_run_folder(out)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.stdout.close()
    lock_run_folder(out).close()  # the kernel released the killed holder's lock


def test_export_to_a_directory_is_refused_before_loading(tmp_path, capsys):
    target = tmp_path / "somewhere"
    target.mkdir()
    last = exit_2(["export", tmp_path / "missing_run", "--out", target], capsys)
    assert f"--out {target} is a directory" in last and str(target / "policy.npz") in last
    assert not list(target.iterdir()) and not list(tmp_path.glob(".*.tmp"))


# ------------------------------------------------------------------------------ the JAX learner's run folder
@pytest.fixture(scope="module")
def jax_run(tmp_path_factory):
    """A finished 256-step JAX run with checkpoints at 128 (the previous one) and 256, its console
    output (not a terminal, a progress line at every update) in console.txt beside it."""
    import contextlib
    import io

    pytest.importorskip("jax")
    from quad_envs.agents import console

    out = tmp_path_factory.mktemp("jax") / "run"
    text = io.StringIO()
    every, console.PROGRESS_EVERY_S = console.PROGRESS_EVERY_S, 0.0
    try:
        with contextlib.redirect_stdout(text):
            assert train.main([*TINY_JAX, "--total-steps", "256", "--checkpoint-every", "128", "--out", str(out)]) == 0
    finally:
        console.PROGRESS_EVERY_S = every
    (out.parent / "console.txt").write_text(text.getvalue())
    return out


def _edit_state(run: Path, change) -> None:
    import numpy as np

    path = run / "jax_checkpoint.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    names = json.loads(arrays["paths"].tobytes())
    change(arrays, names)
    np.savez(path, **arrays)


def _leaf(names, prefix):
    return next(f"leaf_{i:04d}" for i, n in enumerate(names) if n.startswith(prefix))


def test_the_jax_console_output_without_a_terminal(jax_run):
    text = (jax_run.parent / "console.txt").read_text()
    lines = text.splitlines()
    assert lines[0].startswith(f"[quadtrack-train] training in {jax_run} | learner jax")
    assert "device cpu" in lines[0] and "budget 0 -> 256 env steps" in lines[0]
    progress = [line for line in lines if " env steps | " in line and "steps/s" in line and "s elapsed" in line]
    assert progress and "tracking error" in text
    assert "finished: 256 env steps in all" in text and "wall-clock" in text
    assert lines[-1] == f"[quadtrack-train] evaluate it: quadtrack-bench --policy {jax_run / 'policy.npz'}"


def test_the_sb3_console_output_is_the_same_report(tmp_path, capsys, monkeypatch):
    from quad_envs.agents import console

    monkeypatch.setattr(console, "PROGRESS_EVERY_S", 0.0)
    out = tmp_path / "run"
    assert train.main(["--preset", "reference", "--backend", "cpu", "--num-envs", "1", "--n-steps", "32",
                       "--total-steps", "64", "--trajectories", "line_x", "--out", str(out), "--no-tensorboard"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"[quadtrack-train] training in {out} | learner sb3") and "budget 0 -> 64" in lines[0]
    assert any(line.startswith("[quadtrack-train] 32/64 env steps | ") for line in lines)
    assert "[quadtrack-train] finished: 64 env steps in all" in "\n".join(lines)
    assert lines[-1] == f"[quadtrack-train] evaluate it: quadtrack-bench --policy {out / 'policy.npz'}"


def test_the_bar_is_on_when_stdout_is_a_terminal(monkeypatch, tmp_path):
    from quad_envs.agents.console import ConsoleReport

    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)
    report = ConsoleReport(tmp_path, "jax", "cpu x1", 0, 100, None, progress_bar=None)
    assert report.bar is not None
    report.close()
    monkeypatch.setattr(sys.stdout, "isatty", lambda: False, raising=False)
    assert ConsoleReport(tmp_path, "jax", "cpu x1", 0, 100, None, progress_bar=None).bar is None


def test_a_jax_run_folder_exports(jax_run, tmp_path):
    from quad_envs.benchmark.policy_file import load_policy

    out = tmp_path / "p.npz"
    assert train.main(["export", str(jax_run), "--out", str(out)]) == 0
    a, b = load_policy(out), load_policy(jax_run / "policy.npz")
    import numpy as np

    obs = np.random.default_rng(1).normal(size=(4, a.meta["obs_size"]))
    np.testing.assert_array_equal(a(obs), b(obs))


def test_tampered_jax_checkpoints_are_refused(jax_run, tmp_path, capsys):
    import numpy as np

    run = copy_run(jax_run, tmp_path)
    good = (run / "jax_checkpoint.npz").read_bytes()

    def nan_weights(arrays, names):
        arrays[_leaf(names, ".params")] = np.full_like(arrays[_leaf(names, ".params")], np.nan)

    _edit_state(run, nan_weights)
    for argv in (["--resume", "--out", run, "--total-steps", "512"], ["export", run, "--out", tmp_path / "p.npz"]):
        last = exit_2(argv, capsys)
        assert "jax_checkpoint.npz does not match the SHA-256 recorded in" in last, last
        last = exit_2([*argv, "--trust-checkpoint"], capsys)
        assert "holds non-finite values (NaN or inf); refusing to load it" in last, last
    assert not (tmp_path / "p.npz").exists()

    (run / "jax_checkpoint.npz").write_bytes(good)

    def rewind(arrays, names):
        arrays[_leaf(names, ".update")] = np.asarray(-50, arrays[_leaf(names, ".update")].dtype)

    _edit_state(run, rewind)
    assert "does not match the SHA-256" in exit_2(["--resume", "--out", run, "--total-steps", "512"], capsys)
    last = exit_2(["--resume", "--out", run, "--total-steps", "512", "--trust-checkpoint"], capsys)
    assert "update count -50 is negative" in last, last

    (run / "jax_checkpoint.npz").write_bytes(good)
    info = json.loads((run / "checkpoint.json").read_text())
    (run / "checkpoint.json").write_text(json.dumps(dict(info, num_timesteps=128)))  # an edited counter
    last = exit_2(["--resume", "--out", run, "--total-steps", "512"], capsys)
    assert "holds update 2 (256 env steps), but" in last and "records 128 steps" in last, last
    assert json.loads((run / "run.json").read_text())["status"] == "finished"  # nothing was overwritten


def test_a_jax_resume_never_trains_past_total_steps(jax_run, tmp_path):
    run = copy_run(jax_run, tmp_path)
    assert train.main(["--resume", "--out", str(run), "--total-steps", "128"]) == 0
    assert json.loads((run / "checkpoint.json").read_text())["num_timesteps"] == 256
    assert json.loads((run / "run.json").read_text())["segments"][-1]["env_steps"] == 256


def test_a_jax_checkpoint_cut_by_a_kill_resumes_from_the_previous(jax_run, tmp_path, capsys):
    """A kill between the new state file and its checkpoint.json: the previous checkpoint is the
    one checkpoint.json still names, so resume takes it (nothing lost); a kill that left the
    previous one older asks for --resume-previous."""
    run = copy_run(jax_run, tmp_path)
    prev = json.loads((run / "checkpoint.prev.json").read_text())
    (run / "checkpoint.json").write_text(json.dumps(dict(prev, final=False)))  # names 128 steps, state holds 256
    assert train.main(["--resume", "--out", str(run), "--total-steps", "256"]) == 0
    run_json = json.loads((run / "run.json").read_text())
    assert [g["start_steps"] for g in run_json["segments"]] == [0, 128]
    assert json.loads((run / "checkpoint.json").read_text())["num_timesteps"] == 256
    steps = [int(float(line.split(",")[0])) for line in (run / "progress.csv").read_text().splitlines()[1:]]
    assert steps == [128, 256]  # the row logged past the resumed checkpoint was dropped, then logged again

    run2 = copy_run(jax_run, tmp_path / "b")
    (run2 / "jax_checkpoint.npz").write_bytes((run2 / "jax_checkpoint.npz").read_bytes()[:500])
    last = exit_2(["--resume", "--out", run2], capsys)
    assert "does not match the SHA-256" in last and "(128 steps, jax_checkpoint.prev.npz) is intact" in last
    assert "--resume-previous" in last

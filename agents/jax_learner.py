"""``quadtrack-train --learner jax``: the PPO of :mod:`agents.ppo_jax` driven over a run folder.

A run folder holds ``jax_checkpoint.npz`` (the whole training state: parameters, optimiser
state, normaliser statistics, the env batch and the RNG key; plain arrays, no pickle),
``checkpoint.json`` (progress and the checkpoint's SHA-256), the previous checkpoint
(``*.prev.*``), ``run.json`` (options, versions, hardware, time split; written when the run
starts, so a killed run resumes), ``progress.csv``, ``tensorboard/`` and, at the end,
``policy.npz`` in the weights-only format that ``quadtrack-bench --policy`` flies. A checkpoint
is loaded only if its SHA-256 is the one checkpoint.json records (or ``--trust-checkpoint``)
and its parameters are finite.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs._files import atomic_write, sha256_file, write_json
from quad_envs.agents.options import DEFAULT_INIT_OBS_COUNT, TrainOptions
from quad_envs.agents.ppo_jax import PPO, Runner, check_settings, to_policy, with_action_std_cap, with_learning_rate
from quad_envs.agents.run_folder import (JAX_CHECKPOINT, JAX_LATEST, POLICY, RUN_INFO, RunFolderError, hardware, now,
                                         read_json, read_verified, resume_checkpoint, resumed_time_share,
                                         verify_checkpoint, versions, write_checkpoint)
from quad_envs.task.model import vehicle_record

PROGRESS = "progress.csv"


class CheckpointError(ValueError):
    """A checkpoint that is missing, damaged or does not fit the run's settings."""


def _options(options) -> TrainOptions:
    """The training options, which must be a :class:`TrainOptions` (``preset_options(...)`` builds them)."""
    if not isinstance(options, TrainOptions):
        raise TypeError(f"the JAX learner takes TrainOptions (see quad_envs.agents.options.preset_options), "
                        f"got {type(options).__name__}")
    return options


# ------------------------------------------------------------------ building
def make_learner(options, devices: int | None = None):
    """(PPO, env) for the options: the MJX batch (``physics`` "mjx" or "rigid_body") and the
    device mesh over ``devices`` local devices (all by default)."""
    from quad_envs.runtimes.mjx_env import MjxQuadTrack, batched
    from quad_envs.runtimes.mjx_mixed import mixed_batched

    s = _options(options)
    check_settings(s)
    env_kwargs = {k: v for k, v in s.env_kwargs().items() if v is not None}
    physics = dict(physics=s.physics, mjx_impl=s.mjx_impl, dr_curriculum_end=s.dr_curriculum)
    trajectories = s.trajectory_names or s.trajectories
    if s.timed_fraction > 0:  # a share of the batch flies the timed reference; the observation says which
        n_timed = round(s.timed_fraction * s.num_envs)
        env = MjxQuadTrack(trajectories, **physics, observe_reference_mode=True, **env_kwargs)
        timed_kwargs = dict(env_kwargs, random_start=0.0, stall_steps=0)
        timed = MjxQuadTrack(trajectories, **physics, observe_reference_mode=True, reference_mode="timed",
                             reference_speed=tuple(s.timed_speeds), **timed_kwargs)
        reset_fn, step_fn = mixed_batched([(env, s.num_envs - n_timed), (timed, n_timed)], privileged=s.privileged_critic)
        if n_timed == s.num_envs:
            env = timed
    else:
        env = MjxQuadTrack(trajectories, **physics, **env_kwargs)
        reset_fn, step_fn = batched(env, privileged=s.privileged_critic)
    n_dev = devices or s.devices or len(jax.local_devices())
    if n_dev > len(jax.local_devices()):
        raise ValueError(f"--devices {n_dev}: only {len(jax.local_devices())} local JAX devices")
    if s.num_envs % n_dev:
        raise ValueError(f"num_envs ({s.num_envs}) must be divisible by the device count ({n_dev})")
    mesh = None
    if n_dev > 1:
        from jax.sharding import Mesh

        mesh = Mesh(np.array(jax.local_devices()[:n_dev]), ("data",))
    return PPO(env, s, step_fn, reset_fn, mesh), env


# ------------------------------------------------------------------ checkpoints
def _leaves(runner: Runner):
    return jax.tree_util.tree_flatten_with_path(runner)[0]


def state_bytes(runner: Runner) -> bytes:
    """The whole training state as an npz of plain arrays (no pickle)."""
    leaves = _leaves(runner)
    arrays = {f"leaf_{i:04d}": np.asarray(jax.device_get(v)) for i, (_, v) in enumerate(leaves)}
    arrays["paths"] = np.frombuffer(json.dumps([jax.tree_util.keystr(p) for p, _ in leaves]).encode(), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def save_checkpoint(path: Path, runner: Runner) -> str:
    """Write the whole training state atomically as plain arrays; returns its SHA-256."""
    data = state_bytes(runner)
    atomic_write(path, lambda f: f.write(data))
    return sha256_file(path)


TRAINED_STATE = ("params", "opt_state", "obs_stats", "ret_stats", "value_stats", "discounted_return")
"""The Runner fields that must be finite in a checkpoint (the env batch may hold a crashed env's NaN)."""


def load_checkpoint(path: Path, template, digest: str | None = None) -> Runner:
    """The state saved in ``path``, placed like ``template`` (same structure, shapes, dtypes; a
    Runner or its ``jax.eval_shape``). With ``digest``, the bytes loaded are checked against
    it. CheckpointError if the file is damaged, does not fit, holds non-finite parameters or
    statistics, or a negative update count."""
    try:
        data = read_verified(path, digest)
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint") from None
    except RunFolderError as exc:
        raise CheckpointError(str(exc)) from None
    except Exception as exc:  # truncated zip, not an npz, ...
        raise CheckpointError(f"{path}: damaged checkpoint ({type(exc).__name__}: {exc})") from None
    leaves = _leaves(template)
    if "paths" not in arrays or len(arrays) - 1 != len(leaves):
        raise CheckpointError(f"{path}: holds {len(arrays) - 1} arrays, this run's state has {len(leaves)}: "
                              "was it written with other settings?")
    new = []
    for i, (p, t) in enumerate(leaves):
        a = arrays[f"leaf_{i:04d}"]
        name = jax.tree_util.keystr(p)
        if a.shape != t.shape or a.dtype != t.dtype:
            raise CheckpointError(f"{path}: {name} is {a.dtype}{list(a.shape)}, expected {t.dtype}{list(t.shape)}")
        if (getattr(p[0], "name", None) in TRAINED_STATE and np.issubdtype(a.dtype, np.inexact)
                and not np.all(np.isfinite(a))):
            raise CheckpointError(f"{path}: {name} holds non-finite values (NaN or inf); refusing to load it")
        if name == ".update" and int(a) < 0:
            raise CheckpointError(f"{path}: update count {int(a)} is negative; refusing to load it")
        sharding = getattr(t, "sharding", None)
        new.append(jax.device_put(a, sharding) if sharding is not None else jnp.asarray(a))
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(template), new)


def verified_checkpoint(out: Path, trust: bool = False, previous: bool = False) -> dict:
    """The info of the checkpoint in ``out`` to resume or export from, its SHA-256 checked
    (see :func:`quad_envs.agents.run_folder.resume_checkpoint`); CheckpointError otherwise."""
    try:
        return resume_checkpoint(out, previous, trust, learner="jax")
    except RunFolderError as exc:
        raise CheckpointError(str(exc)) from None


def load_verified(out: Path, info: dict, template, trust: bool, steps_per_update: int) -> Runner:
    """The runner of the verified checkpoint ``info``, whose update count must be the one the info records."""
    digest = None if trust else (info.get("sha256") or {}).get("state")
    runner = load_checkpoint(out / JAX_CHECKPOINT, template, digest)
    update = int(runner.update)
    if update * steps_per_update != info["num_timesteps"]:
        raise CheckpointError(f"{out / JAX_CHECKPOINT} holds update {update} ({update * steps_per_update:,} env steps), "
                              f"but {out / JAX_LATEST.info} records {info['num_timesteps']:,} steps; refusing to load it")
    return runner


# ------------------------------------------------------------------ run bookkeeping
class _Logger:
    """progress.csv and TensorBoard scalars (TensorBoard when torch's writer is importable)."""

    def __init__(self, out: Path, tensorboard: bool):
        self.path = out / PROGRESS
        self.writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(out / "tensorboard"))
            except Exception as exc:  # optional: the train extra brings it
                print(f"TensorBoard logging off ({type(exc).__name__}: {exc})", file=sys.stderr)
        self._fields = None

    def log(self, step: int, row: dict):
        row = {"env_steps": step, **{k: float(v) for k, v in row.items()}}
        if self._fields is None:
            self._fields = list(row)
            new = not self.path.exists()
            self._file = open(self.path, "a", newline="")
            self._csv = csv.DictWriter(self._file, self._fields, extrasaction="ignore")
            if new:
                self._csv.writeheader()
        self._csv.writerow(row)
        self._file.flush()
        if self.writer is not None:
            for k, v in row.items():
                if k != "env_steps" and math.isfinite(v):
                    self.writer.add_scalar(k if "/" in k else f"train/{k}", v, step)

    def close(self):
        if self._fields is not None:
            self._file.close()
        if self.writer is not None:
            self.writer.close()


# ------------------------------------------------------------------ the policy file
def policy_meta(options: TrainOptions, env, env_steps: int, out: Path) -> dict:
    """The policy file's ``meta``: the env options it was trained with, what the built env adds
    (its target count, the reference-mode entry, the vehicle file's digest) and where it came from."""
    config = env.config
    return {"env": dict(options.env_kwargs(), trajectories=options.trajectories, n_targets=config.task.n_targets,
                        observe_reference_mode=config.task.observe_reference_mode,
                        vehicle_sha256=vehicle_record(config.vehicle)["sha256"],
                        timed_fraction=float(options.timed_fraction), timed_speeds=list(options.timed_speeds)),
            "source": {"learner": "jax", "run": str(out), "env_steps": int(env_steps)}}


def export_run(folder: str | os.PathLike, out: str | os.PathLike | None = None, trust: bool = False) -> Path:
    """Write the weights-only policy of the JAX run folder's latest checkpoint (verified as
    :func:`load_verified` does) to ``out`` (default: the folder's policy.npz); returns the file.
    CheckpointError if the folder's run.json or checkpoint does not serve."""
    folder = Path(folder)
    try:
        run = read_json(folder / RUN_INFO)
        options = TrainOptions.from_record({**run["options"], "learner": "jax"})
        info = verify_checkpoint(folder, JAX_LATEST, trust)
    except RunFolderError as exc:
        raise CheckpointError(str(exc)) from None
    except (KeyError, TypeError, AttributeError) as exc:
        raise CheckpointError(f"cannot read the options in {folder / RUN_INFO} ({type(exc).__name__}: {exc})") from None
    ppo, env = make_learner(options, devices=1)
    template = jax.eval_shape(ppo.init, jax.random.PRNGKey(0))
    runner = load_verified(folder, info, template, trust, ppo.s.num_envs * ppo.s.n_steps)
    meta = policy_meta(options, env, info["num_timesteps"], folder)
    return to_policy(runner.params, runner.obs_stats, ppo.s, meta).save(Path(out) if out is not None else folder / POLICY)


def trim_progress(path: Path, env_steps: int) -> None:
    """Drop the rows of ``path`` (progress.csv) logged past ``env_steps`` (after the checkpoint a
    killed run resumes from) and a last row cut by the kill, so that each update is logged once."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines(keepends=True)
    if not lines:
        return
    keep = [lines[0]] if lines[0].endswith("\n") else []
    for line in lines[1:]:
        if not line.endswith("\n"):
            break  # a row cut by the kill
        try:
            step = float(line.split(",", 1)[0])
        except ValueError:
            continue
        if step <= env_steps:
            keep.append(line)
    if len(keep) != len(lines):
        atomic_write(path, lambda f: f.write("".join(keep).encode()))


# ------------------------------------------------------------------ training
def train(options, out: str | os.PathLike, resume: bool = False, command=None, checkpoint: dict | None = None) -> dict:
    """Train with the JAX learner into run folder ``out``; returns the run summary (run.json).
    On ``resume``, continues from the verified checkpoint info ``checkpoint`` (default: the
    folder's latest, verified here). ``command`` (the invocation's argv) is recorded in run.json
    (default: ``sys.argv``)."""
    from quad_envs.agents.console import ConsoleReport

    t_start = time.perf_counter()
    options = _options(options)
    out = Path(out)
    trust = options.trust_checkpoint
    if resume and checkpoint is None:
        checkpoint = verified_checkpoint(out, trust)
    ppo, env = make_learner(options)
    s = ppo.s
    steps_per_update = s.num_envs * s.n_steps
    n_updates = max(1, math.ceil(s.total_steps / steps_per_update))
    budget = s.time_budget
    ckpt_every = max(1, s.checkpoint_every // steps_per_update)
    log_every = s.log_every

    out.mkdir(parents=True, exist_ok=True)
    runner = ppo.init(jax.random.PRNGKey(s.seed))
    warm = None
    if s.init_policy and not resume:  # a resumed run's checkpoint holds the warm-started state
        from quad_envs.benchmark.policy_file import load_policy

        runner = ppo.warm_start(runner, load_policy(s.init_policy), s.init_log_std,
                                s.init_obs_count or DEFAULT_INIT_OBS_COUNT)
        warm = {"path": str(Path(s.init_policy).resolve()), "sha256": sha256_file(Path(s.init_policy))}
        print(f"[quadtrack-train] actor initialised from {s.init_policy} (log std {s.init_log_std})", flush=True)
    if resume:
        runner = load_verified(out, checkpoint, runner, trust, steps_per_update)
        trim_progress(out / PROGRESS, int(runner.update) * steps_per_update)
    start_update = int(runner.update)
    resumed_share = resumed_time_share(checkpoint) if resume else 0.0
    run = {}
    if resume and (out / RUN_INFO).is_file():
        try:
            run = read_json(out / RUN_INFO)
        except RunFolderError:
            run = {}
    run.setdefault("run_id", out.resolve().name)
    run.setdefault("created_at", now())
    if warm:
        run["init_policy"] = warm
    segments = run.get("segments") if isinstance(run.get("segments"), list) else []
    segment = {"index": len(segments), "started_at": now(), "command": list(command or sys.argv),
               "resume": bool(resume), "start_steps": start_update * steps_per_update, "hardware": hardware()}
    run["segments"] = segments + [segment]
    n_dev = 1 if ppo.mesh is None else int(ppo.mesh.devices.size)
    devs = jax.local_devices()
    run.update(learner="jax", status="running", command=segment["command"], options=options.record(),
               versions=versions(), hardware=segment["hardware"],
               env_steps=start_update * steps_per_update)
    write_json(out / RUN_INFO, run)  # from now on the folder resumes (once a checkpoint is written)

    from quad_envs.runtimes.mjx_mixed import with_dr_level

    rollout = jax.jit(ppo.rollout, donate_argnums=0)
    set_dr_level = jax.jit(lambda r, level: r._replace(batch=with_dr_level(r.batch, level)), donate_argnums=0)
    dr_level = None
    update = jax.jit(ppo.update, donate_argnums=0)
    logger = _Logger(out, s.tensorboard)
    report = ConsoleReport(out, "jax", f"{devs[0].platform} x{n_dev}", start_update * steps_per_update,
                           n_updates * steps_per_update, budget, s.progress_bar, resume,
                           detail=f"physics {s.physics}, {s.num_envs} envs")
    report.start()
    split = {"setup_s": time.perf_counter() - t_start, "compile_s": 0.0, "rollout_s": 0.0, "update_s": 0.0,
             "checkpoint_s": 0.0, "log_s": 0.0}
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name
        signal.signal(signum, signal.SIG_DFL)  # a second one ends the process at once

    old_handlers = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    pending: list = []
    latest: dict = {}
    status = "running"
    t_loop = time.perf_counter()

    def clock(t: float) -> float:
        """The schedules' seconds at ``time.perf_counter()`` ``t``: they go on from a resumed checkpoint's."""
        return s.schedule_clock(t - t_start, resumed_share)

    def flush_log():
        nonlocal latest
        if not pending:
            return
        t0 = time.perf_counter()
        for step, m in jax.device_get(pending):
            elapsed = time.perf_counter() - t_loop
            logger.log(step, dict(m, wall_s=time.perf_counter() - t_start,
                                  steps_per_s=(step - start_update * steps_per_update) / max(elapsed, 1e-9)))
        latest = pending[-1][1]
        pending.clear()
        split["log_s"] += time.perf_counter() - t0

    def summary(status_: str) -> dict:
        trained = (int(runner.update) - start_update) * steps_per_update
        steady = split["rollout_s"] + split["update_s"]
        wall = time.perf_counter() - t_start
        segment.update(status=status_, env_steps=int(runner.update) * steps_per_update, wall_s=round(wall, 3),
                       updated_at=now())
        return dict(run, status=status_, env_steps=int(runner.update) * steps_per_update,
                    time_split=dict({k: round(v, 3) for k, v in split.items()}, wall_s=round(wall, 3),
                                    steps=trained, steps_per_s=trained / max(wall, 1e-9),
                                    steady_steps_per_s=(trained - steps_per_update) / steady if steady > 0 else None))

    def write_state(final: bool, status_: str):
        """The log so far, the checkpoint, then run.json: a kill after any of them resumes."""
        flush_log()
        t0 = time.perf_counter()
        steps = int(runner.update) * steps_per_update
        data = state_bytes(runner)
        share = s.time_share(clock(t0), resumed_share)
        write_checkpoint(out, {"state": lambda f: f.write(data)},
                         {"num_timesteps": steps, "update": int(runner.update), "env_steps": steps, "final": final,
                          "schedule_time_share": share, "saved_at": now()}, learner="jax")
        split["checkpoint_s"] += time.perf_counter() - t0
        write_json(out / RUN_INFO, summary(status_))

    try:
        while int(runner.update) < n_updates:
            first = split["compile_s"] == 0.0
            t0 = time.perf_counter()
            done = int(runner.update) * steps_per_update  # env steps before this iteration
            if s.dr_curriculum is not None:  # the envs that reset during this rollout draw from these ranges
                dr_level = s.dr_level_at(done, clock(t0))
                runner = set_dr_level(runner, jnp.float32(dr_level))
            std_cap = s.action_std_cap_at(done, clock(t0))
            if std_cap is not None:  # the rollout and the update both act with the capped std
                runner = with_action_std_cap(runner, std_cap)
            runner, traj, last_value, roll = rollout(runner)
            jax.block_until_ready(last_value)
            t1 = time.perf_counter()
            if s.lr_schedule == "linear":
                runner = with_learning_rate(runner, s.learning_rate_at(done, clock(t1)))
            runner, upd = update(runner, traj, last_value)
            jax.block_until_ready(runner.params)
            t2 = time.perf_counter()
            if first:  # the first iteration compiles both programs
                split["compile_s"] += t2 - t0
            else:
                split["rollout_s"] += t1 - t0
                split["update_s"] += t2 - t1
            u = int(runner.update)
            pending.append((u * steps_per_update,
                            {**roll, **upd, **({} if dr_level is None else {"dr_level": dr_level})}))
            if len(pending) >= log_every or u >= n_updates:
                flush_log()
            report.update(u * steps_per_update, latest.get("episode_return"), latest.get("tracking_error"))
            if u % ckpt_every == 0 and u < n_updates:
                write_state(False, "running")
            if stop["signal"] is not None:
                status = f"stopped: signal {stop['signal']}"
                break
            if budget is not None and time.perf_counter() - t_start > float(budget):
                status = "stopped: time budget"
                break
        else:
            status = "finished"
        t0 = time.perf_counter()
        write_state(status == "finished", status)
        meta = policy_meta(options, env, int(runner.update) * steps_per_update, out)
        to_policy(runner.params, runner.obs_stats, s, meta).save(out / POLICY)
        split["checkpoint_s"] += time.perf_counter() - t0
    finally:
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        report.close()
        logger.close()
    run = summary(status)
    write_json(out / RUN_INFO, run)
    report.finish(status, int(runner.update) * steps_per_update, run["time_split"]["wall_s"], out / POLICY)
    return run

"""``quadtrack-train --learner jax``: the PPO of :mod:`agents.ppo_jax` driven over a run folder.

A run folder holds ``jax_checkpoint.npz`` (the whole training state: parameters, optimiser
state, normaliser statistics, the env batch and the RNG key; plain arrays, no pickle),
``checkpoint.json`` (progress and the checkpoint's SHA-256), ``run.json`` (options, versions,
hardware, time split), ``progress.csv``, ``tensorboard/`` and, at the end, ``policy.npz`` in
the weights-only format that ``quadtrack-bench --policy`` flies.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import platform
import signal
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs._files import atomic_write, sha256_file, write_json
from quad_envs.agents.ppo_jax import PPO, PPOSettings, Runner, to_policy
from quad_envs.agents.options import DEFAULT_TIMED_SPEEDS
from quad_envs.agents.run_folder import CHECKPOINT_INFO, POLICY, RUN_INFO, versions
from quad_envs.task.model import vehicle_record

CHECKPOINT = "jax_checkpoint.npz"
PROGRESS = "progress.csv"
ENV_KEYS = ("action_mode", "reward_variant", "reset_noise", "random_start", "random_start_speed", "stall_steps",
            "capture_radius",
            "observe_previous_target", "end_on_completion",
            "n_targets", "max_steps", "domain_randomization", "vehicle")
"""Options passed to the env when present (None keeps the env default)."""


class CheckpointError(ValueError):
    """A checkpoint that is missing, damaged or does not fit the run's settings."""


def _get(options, name, default=None):
    if isinstance(options, dict):
        v = options.get(name, default)
    else:
        v = getattr(options, name, default)
    return default if v is None else v


def options_dict(options) -> dict:
    if hasattr(options, "record"):  # TrainOptions
        return options.record()
    if dataclasses.is_dataclass(options):
        return dataclasses.asdict(options)
    return dict(options) if isinstance(options, dict) else dict(vars(options))


# ------------------------------------------------------------------ building
def make_learner(options, devices: int | None = None):
    """(PPO, env) for the options: the MJX batch (``physics`` "mjx" or "rigid_body") and the
    device mesh over ``devices`` local devices (all by default)."""
    from quad_envs.runtimes.mjx_env import MjxQuadTrack, batched, mixed_batched

    settings = PPOSettings.from_options(options)
    env_kwargs = {k: _get(options, k) for k in ENV_KEYS if _get(options, k) is not None}
    if _get(options, "reward_scales"):  # ((term, weight), ...) or a mapping
        env_kwargs["reward_scales"] = dict(_get(options, "reward_scales"))
    trajectories = _get(options, "trajectory_names") or _get(options, "trajectories", "train")
    physics = dict(physics=_get(options, "physics", "mjx"), mjx_impl=_get(options, "mjx_impl", "jax"))
    timed_fraction = float(_get(options, "timed_fraction", 0.0))
    if timed_fraction > 0:  # a share of the batch flies the timed reference; the observation says which
        n_timed = round(timed_fraction * settings.num_envs)
        env = MjxQuadTrack(trajectories, **physics, observe_reference_mode=True, **env_kwargs)
        timed_kwargs = dict(env_kwargs, random_start=0.0, stall_steps=0)
        timed = MjxQuadTrack(trajectories, **physics, observe_reference_mode=True, reference_mode="timed",
                             reference_speed=tuple(_get(options, "timed_speeds", DEFAULT_TIMED_SPEEDS)), **timed_kwargs)
        reset_fn, step_fn = mixed_batched([(env, settings.num_envs - n_timed), (timed, n_timed)])
        if n_timed == settings.num_envs:
            env = timed
    else:
        env = MjxQuadTrack(trajectories, **physics, **env_kwargs)
        reset_fn, step_fn = batched(env)
    n_dev = devices or _get(options, "devices") or len(jax.local_devices())
    if n_dev > len(jax.local_devices()):
        raise ValueError(f"--devices {n_dev}: only {len(jax.local_devices())} local JAX devices")
    if settings.num_envs % n_dev:
        raise ValueError(f"num_envs ({settings.num_envs}) must be divisible by the device count ({n_dev})")
    mesh = None
    if n_dev > 1:
        from jax.sharding import Mesh

        mesh = Mesh(np.array(jax.local_devices()[:n_dev]), ("data",))
    return PPO(env, settings, step_fn, reset_fn, mesh), env


# ------------------------------------------------------------------ checkpoints
def _leaves(runner: Runner):
    return jax.tree_util.tree_flatten_with_path(runner)[0]


def save_checkpoint(path: Path, runner: Runner) -> str:
    """Write the whole training state atomically as plain arrays; returns its SHA-256."""
    leaves = _leaves(runner)
    arrays = {f"leaf_{i:04d}": np.asarray(jax.device_get(v)) for i, (_, v) in enumerate(leaves)}
    arrays["paths"] = np.frombuffer(json.dumps([jax.tree_util.keystr(p) for p, _ in leaves]).encode(), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write(path, lambda f: f.write(buf.getvalue()))
    return sha256_file(path)


def load_checkpoint(path: Path, template: Runner) -> Runner:
    """The state saved in ``path``, placed like ``template`` (same structure, shapes, dtypes)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint") from None
    except Exception as exc:  # truncated zip, not an npz, ...
        raise CheckpointError(f"{path}: damaged checkpoint ({type(exc).__name__}: {exc})") from None
    leaves = _leaves(template)
    if "paths" not in arrays or len(arrays) - 1 != len(leaves):
        raise CheckpointError(f"{path}: holds {len(arrays) - 1} arrays, this run's state has {len(leaves)}: "
                              "was it written with other settings?")
    new = []
    for i, (p, t) in enumerate(leaves):
        a = arrays[f"leaf_{i:04d}"]
        if a.shape != t.shape or a.dtype != t.dtype:
            raise CheckpointError(f"{path}: {jax.tree_util.keystr(p)} is {a.dtype}{list(a.shape)}, "
                                  f"expected {t.dtype}{list(t.shape)}")
        new.append(jax.device_put(a, t.sharding) if hasattr(t, "sharding") else jnp.asarray(a))
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(template), new)


# ------------------------------------------------------------------ run bookkeeping
def hardware() -> dict:
    """The JAX devices and the host (the SB3 learner's record asks torch; this one does not)."""
    devs = jax.local_devices()
    from quad_envs.benchmark.provenance import hardware as host

    return {"platform": devs[0].platform, "devices": [getattr(d, "device_kind", str(d)) for d in devs],
            "cpu_count": os.cpu_count(), "machine": platform.machine(), "node": platform.node(), "host": host()}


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


# ------------------------------------------------------------------ training
def train(options, out: str | os.PathLike, resume: bool = False, command=None) -> dict:
    """Train with the JAX learner into run folder ``out``; returns the run summary (run.json).
    ``command`` (the invocation's argv) is recorded in run.json (default: ``sys.argv``)."""
    t_start = time.perf_counter()
    out = Path(out)
    ppo, env = make_learner(options)
    s = ppo.s
    seed = int(_get(options, "seed", 0))
    steps_per_update = s.num_envs * s.n_steps
    total_steps = int(_get(options, "total_steps", 2_000_000))
    n_updates = max(1, math.ceil(total_steps / steps_per_update))
    budget = _get(options, "time_budget")
    ckpt_every = max(1, int(_get(options, "checkpoint_every", 200_000)) // steps_per_update)
    log_every = max(1, int(_get(options, "log_every", 10)))

    out.mkdir(parents=True, exist_ok=True)
    runner = ppo.init(jax.random.PRNGKey(seed))
    if resume:
        runner = load_checkpoint(out / CHECKPOINT, runner)
    rollout = jax.jit(ppo.rollout, donate_argnums=0)
    update = jax.jit(ppo.update, donate_argnums=0)
    logger = _Logger(out, bool(_get(options, "tensorboard", True)))
    bar = None
    if _get(options, "progress_bar", sys.stdout.isatty()):
        from tqdm import tqdm

        bar = tqdm(total=n_updates * steps_per_update, initial=int(runner.update) * steps_per_update,
                   unit="step", unit_scale=True)
    split = {"setup_s": time.perf_counter() - t_start, "compile_s": 0.0, "rollout_s": 0.0, "update_s": 0.0,
             "checkpoint_s": 0.0, "log_s": 0.0}
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    pending: list = []
    start_update = int(runner.update)
    status = "running"
    t_loop = time.perf_counter()

    def write_state(final: bool):
        t0 = time.perf_counter()
        digest = save_checkpoint(out / CHECKPOINT, runner)
        info = {"update": int(runner.update), "env_steps": int(runner.update) * steps_per_update,
                "checkpoint": CHECKPOINT, "sha256": digest, "final": final}
        write_json(out / CHECKPOINT_INFO, info)
        split["checkpoint_s"] += time.perf_counter() - t0

    def summary(status_: str) -> dict:
        trained = (int(runner.update) - start_update) * steps_per_update
        steady = split["rollout_s"] + split["update_s"]
        return {"learner": "jax", "status": status_, "command": list(command or sys.argv),
                "options": options_dict(options),
                "settings": dataclasses.asdict(s), "versions": versions(), "hardware": hardware(),
                "env_steps": int(runner.update) * steps_per_update,
                "time_split": dict({k: round(v, 3) for k, v in split.items()}, wall_s=round(time.perf_counter() - t_start, 3),
                                   steps=trained, steps_per_s=trained / max(time.perf_counter() - t_start, 1e-9),
                                   steady_steps_per_s=(trained - steps_per_update) / steady if steady > 0 else None)}

    try:
        while int(runner.update) < n_updates:
            first = not pending and split["compile_s"] == 0.0
            t0 = time.perf_counter()
            runner, traj, last_value, roll = rollout(runner)
            jax.block_until_ready(last_value)
            t1 = time.perf_counter()
            runner, upd = update(runner, traj, last_value)
            jax.block_until_ready(runner.params)
            t2 = time.perf_counter()
            if first:  # the first iteration compiles both programs
                split["compile_s"] += t2 - t0
            else:
                split["rollout_s"] += t1 - t0
                split["update_s"] += t2 - t1
            pending.append((int(runner.update) * steps_per_update, {**roll, **upd}))
            u = int(runner.update)
            if bar is not None:
                bar.update(steps_per_update)
            if len(pending) >= log_every or u >= n_updates:
                t0 = time.perf_counter()
                for step, m in jax.device_get(pending):
                    elapsed = time.perf_counter() - t_loop
                    logger.log(step, dict(m, wall_s=time.perf_counter() - t_start,
                                          steps_per_s=(step - start_update * steps_per_update) / max(elapsed, 1e-9)))
                last = pending[-1][1]
                pending.clear()
                split["log_s"] += time.perf_counter() - t0
                if bar is not None:
                    bar.set_postfix(ret=f"{float(last['episode_return']):.1f}", err=f"{100 * float(last['tracking_error']):.1f}cm")
            if u % ckpt_every == 0:
                write_state(False)
            if stop["signal"] is not None:
                status = f"stopped by signal {stop['signal']}"
                break
            if budget is not None and time.perf_counter() - t_start > float(budget):
                status = "time budget reached"
                break
        else:
            status = "finished"
    finally:
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        if bar is not None:
            bar.close()
        logger.close()
    write_state(status == "finished")
    meta = {"env": {k: _get(options, k) for k in ENV_KEYS + ("trajectories",)},
            "source": {"learner": "jax", "run": str(out), "env_steps": int(runner.update) * steps_per_update}}
    meta["env"]["n_targets"] = env.config.task.n_targets
    meta["env"]["action_mode"] = env.config.action_mode
    meta["env"]["observe_previous_target"] = env.config.task.observe_previous_target
    meta["env"]["observe_reference_mode"] = env.config.task.observe_reference_mode
    meta["env"]["vehicle"] = env.config.vehicle
    meta["env"]["vehicle_sha256"] = vehicle_record(env.config.vehicle)["sha256"]
    meta["env"]["timed_fraction"] = float(_get(options, "timed_fraction", 0.0))
    meta["env"]["timed_speeds"] = list(_get(options, "timed_speeds", DEFAULT_TIMED_SPEEDS))
    to_policy(runner.params, runner.obs_stats, s, meta).save(out / POLICY)
    run = summary(status)
    write_json(out / RUN_INFO, run)
    return run

"""The Stable-Baselines3 PPO learner: the VecEnv of a backend, the model, and the learn loop with
its checkpoints (quad_envs.agents.run_folder) and callbacks (quad_envs.agents.callbacks)."""

from __future__ import annotations

import functools
import io
import os
import pickle
import signal
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

from quad_envs.agents.options import DEFAULT_INIT_OBS_COUNT, PROG, TrainOptions
from quad_envs.agents.run_folder import (SB3_CHECKPOINT, POLICY, RUN_INFO, RunFolderError, hardware, now, read_json, read_verified,
                                         resumed_time_share, versions, write_checkpoint, write_run_info)


# ============================================================================ envs
def make_cpu_env(trajectories: Sequence[str], env_kwargs: dict, in_subprocess: bool):
    """One Monitor-wrapped CPU env (runs inside the worker process)."""
    if in_subprocess:  # Ctrl-C / SIGTERM of the process group: the trainer stops cleanly and closes
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the workers (which also exit if it dies)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from stable_baselines3.common.monitor import Monitor

    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    return Monitor(QuadTrackEnv(trajectories=list(trajectories), **env_kwargs))


def build_vec_env(opts: TrainOptions, seed: int):
    """The raw SB3 VecEnv of the options' backend (no normalisation)."""
    names = list(opts.trajectory_names)
    if opts.backend == "mjx":
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # before JAX initialises
        from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

        venv = make_sb3_vec_env(opts.num_envs, trajectories=names, seed=seed, mjx_impl=opts.mjx_impl, **opts.env_kwargs())
    else:
        import multiprocessing

        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        make = functools.partial(make_cpu_env, names, opts.env_kwargs())
        if opts.num_envs == 1:
            venv = DummyVecEnv([functools.partial(make, False)])
        else:
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            venv = SubprocVecEnv([functools.partial(make, True) for _ in range(opts.num_envs)], start_method=method)
    venv.seed(seed)  # env i gets seed + i at its first reset
    return venv


# ============================================================================ model
def build_model(opts: TrainOptions, venv, device: str, seed: int):
    from stable_baselines3 import PPO

    from quad_envs.agents.nets import torch_activation

    n_samples = opts.num_envs * opts.n_steps
    return PPO(
        "MlpPolicy", venv,
        learning_rate=opts.learning_rate, n_steps=opts.n_steps, batch_size=max(1, n_samples // opts.mini_batches),
        n_epochs=opts.n_epochs, gamma=opts.gamma, gae_lambda=opts.gae_lambda, clip_range=opts.clip_range,
        clip_range_vf=opts.clip_range_vf or None, ent_coef=opts.ent_coef, vf_coef=opts.vf_coef,
        max_grad_norm=opts.max_grad_norm, target_kl=opts.target_kl,
        policy_kwargs=dict(net_arch=dict(pi=list(opts.net_arch), vf=list(opts.net_arch)),
                           activation_fn=torch_activation(opts.activation)),
        seed=seed, device=device, verbose=0,
    )


def resolve_device(requested: str, backend: str) -> str:
    import torch

    if requested == "auto":
        return "cuda" if backend == "mjx" and torch.cuda.is_available() else "cpu"
    return requested


def make_logger(out: Path, segment: int, tensorboard: bool):
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, TensorBoardOutputFormat

    name = "progress.csv" if segment == 0 else f"progress.resume{segment}.csv"
    formats = [CSVOutputFormat(str(out / name))]
    if tensorboard:
        try:
            formats.append(TensorBoardOutputFormat(str(out / "tensorboard")))
        except ImportError:
            print(f"{PROG}: warning: tensorboard is not installed; no TensorBoard logs", file=sys.stderr)
    return Logger(folder=str(out), output_formats=formats)


# ============================================================================ session
class Session:
    """One invocation of training: paths, options, timings, checkpoint writer."""

    def __init__(self, opts: TrainOptions, out: Path, resume: bool, t_invocation: float):
        self.opts = opts
        self.out = out
        self.resume = resume
        self.t_invocation = t_invocation
        self.signal_received: str | None = None
        self.report = None  # quad_envs.agents.console.ConsoleReport
        self.base_env = None
        self.venv = None  # VecNormalize
        self.timer = None
        self.monitor = None
        self.start_steps = 0
        self.prior_wall_s = 0.0
        self.resumed_share = 0.0  # of the time budget, at the checkpoint resumed from
        self.next_checkpoint = opts.checkpoint_every
        self.run: dict = {}
        self.segment: dict = {}
        self.t_learn0: float | None = None

    def elapsed(self) -> float:
        return time.perf_counter() - self.t_invocation

    def schedule_clock(self) -> float:
        """The schedules' seconds now (:meth:`TrainOptions.schedule_clock`)."""
        return self.opts.schedule_clock(self.elapsed(), self.resumed_share)

    def time_split(self, model) -> dict[str, Any]:
        total = self.elapsed()
        steps = int(model.num_timesteps) - self.start_steps
        m, t = self.monitor, self.timer
        env_s = (t.step_s + (t.first_step_s or 0.0)) if t else 0.0
        rollout_s = m.rollout_s if m else 0.0
        split = {
            "steps": steps,
            "wall_s": round(total, 3),
            "steps_per_s": round(steps / total, 1) if total > 0 else None,
            "setup_s": round((self.t_learn0 or time.perf_counter()) - self.t_invocation, 3),
            "env_step_s": round(env_s, 3),
            "first_env_step_s": round(t.first_step_s, 3) if t and t.first_step_s is not None else None,
            "policy_inference_s": round(max(rollout_s - env_s, 0.0), 3),
            "learner_update_s": round(m.train_s, 3) if m else 0.0,
            "checkpoint_s": round(m.checkpoint_s, 3) if m else 0.0,
        }
        steady = total - split["setup_s"] - (split["first_env_step_s"] or 0.0) - split["checkpoint_s"]
        split["steady_steps_per_s"] = round(steps / steady, 1) if steady > 0 and steps > 0 else None
        if env_s > 0 and t.n_steps > 1:
            split["env_steps_per_s_inside_step"] = round((t.n_steps - 1) * self.opts.num_envs / max(t.step_s, 1e-9), 1)
        return split

    def write_run(self, model, status: str) -> None:
        """run.json: the latest progress at the top, each invocation's own under ``segments``."""
        split = self.time_split(model)
        progress = {
            "status": status,
            "num_timesteps": int(model.num_timesteps),
            "total_steps_target": self.opts.total_steps,
            "wall_time_s": round(self.prior_wall_s + split["wall_s"], 3),
            "steps_per_s": split["steps_per_s"],
            "time_split": split,
            "learning_rate": float(model.lr_schedule(1.0)),
        }
        self.segment.update(progress, updated_at=now())
        self.run.update(status=status, total_steps=progress["num_timesteps"], wall_time_s=progress["wall_time_s"],
                        steps_per_s=progress["steps_per_s"], time_split=split)
        write_run_info(self.out, self.run)

    def checkpoint(self, model, final: bool, status: str = "running") -> None:
        """Model and statistics with their digests (the previous checkpoint kept until then)."""
        info = {
            "num_timesteps": int(model.num_timesteps),
            "wall_time_s": round(self.prior_wall_s + self.elapsed(), 3),
            "segment": self.segment.get("index", 0),
            "learning_rate": float(model.lr_schedule(1.0)),
            "schedule_time_share": self.opts.time_share(self.schedule_clock(), self.resumed_share),
            "final": final,
            "saved_at": now(),
        }
        write_checkpoint(self.out, {"model": lambda f: model.save(f), "vecnormalize": lambda f: pickle.dump(self.venv, f)},
                         info)
        every = self.opts.checkpoint_every
        self.next_checkpoint = (int(model.num_timesteps) // every + 1) * every
        self.write_run(model, status)

    def report_progress(self, model, last: dict) -> None:
        """Progress to the console: the mean return of the latest episodes and the rollout's tracking error."""
        rew = [e["r"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        self.report.update(int(model.num_timesteps), sum(rew) / len(rew) if rew else None, last.get("tracking_error"))


def _load_checkpoint(s: Session, ckpt: dict, device: str, seed: int):
    """The resumed model and VecNormalize, unpickled from exactly the bytes whose digests
    checkpoint.json records (verified in :func:`quad_envs.agents.run_folder.resume_checkpoint`)."""
    from stable_baselines3 import PPO

    from quad_envs.agents.callbacks import set_learning_rate
    from quad_envs.agents.run_folder import VECNORMALIZE

    digests = ckpt.get("sha256") or {}
    path = s.out / VECNORMALIZE
    try:
        s.venv = pickle.loads(read_verified(path, digests.get("vecnormalize")))
        s.venv.set_venv(s.timer)
        s.venv.training = True
        path = s.out / SB3_CHECKPOINT
        model = PPO.load(io.BytesIO(read_verified(path, digests.get("model"))), env=s.venv, device=device)
    except RunFolderError:
        raise
    except Exception as exc:  # a damaged file let through by --trust-checkpoint: pickle, zipfile, torch errors
        raise RunFolderError(f"{path} cannot be loaded ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    model.set_random_seed(seed)
    if s.opts.lr_schedule == "kl_adaptive" and "learning_rate" in ckpt:
        set_learning_rate(model, float(ckpt["learning_rate"]))
    return model


def _new_model(s: Session, device: str, seed: int):
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from quad_envs.benchmark.policy_file import OBS_EPSILON

    opts = s.opts
    s.venv = VecNormalize(s.timer, norm_obs=opts.norm_obs, norm_reward=opts.norm_reward, clip_obs=opts.clip_obs,
                          gamma=opts.gamma, epsilon=OBS_EPSILON)
    model = build_model(opts, s.venv, device, seed)
    if opts.init_policy:
        from quad_envs.agents.warm_start import load_init_policy
        from quad_envs.benchmark.policy_file import load_policy

        load_init_policy(model, s.venv, load_policy(opts.init_policy), opts.init_log_std,
                         opts.init_obs_count or DEFAULT_INIT_OBS_COUNT)
        print(f"[{PROG}] actor initialised from {opts.init_policy} (log std {opts.init_log_std})", flush=True)
    elif opts.init_log_std is not None:
        with torch.no_grad():
            model.policy.log_std.fill_(float(opts.init_log_std))
    return model


def _callbacks(s: Session) -> list:
    from quad_envs.agents.callbacks import CriticWarmup, KLAdaptiveLR, LinearLR, TrainingMonitor

    s.monitor = TrainingMonitor(s)
    callbacks: list = [s.monitor]
    if s.opts.lr_schedule == "kl_adaptive":  # first, so that a checkpoint holds the adapted rate
        callbacks.insert(0, KLAdaptiveLR(s.opts.kl_threshold))
    elif s.opts.lr_schedule == "linear":
        callbacks.insert(0, LinearLR(s.opts, s.schedule_clock))
    if s.opts.critic_warmup_steps:
        callbacks.insert(0, CriticWarmup(s.opts.critic_warmup_steps))
    return callbacks


def run_training(opts: TrainOptions, out: Path, resume: bool, t_invocation: float | None = None,
                 command: Sequence[str] | None = None, checkpoint: dict | None = None) -> dict:
    """Train (or continue, from the verified ``checkpoint`` info) the run in ``out``; returns
    the final run.json content."""
    t_invocation = time.perf_counter() if t_invocation is None else t_invocation
    if opts.backend == "mjx":
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from quad_envs.agents.callbacks import StepTimer
    from quad_envs.agents.export import export_meta, normalisation_of, policy_from_model

    warnings.filterwarnings("ignore", message="You are trying to run PPO on the GPU")
    out.mkdir(parents=True, exist_ok=True)
    s = Session(opts, out, resume, t_invocation)
    device = resolve_device(opts.device, opts.backend)
    torch.set_num_threads(opts.torch_threads or max(1, min(4, (os.cpu_count() or 1) // 2)))

    if resume:
        s.run = read_json(out / RUN_INFO)
        s.start_steps = int(checkpoint["num_timesteps"])
        s.prior_wall_s = float(checkpoint.get("wall_time_s", 0.0))
        s.resumed_share = resumed_time_share(checkpoint)
        seed = int(opts.seed) + s.start_steps  # fresh episodes, reproducible from the checkpoint
    else:
        seed = int(opts.seed)
        s.run = {"run_id": out.resolve().name, "created_at": now(), "segments": []}
    s.run["learner"] = "sb3"  # as the JAX learner records it
    s.run["options"] = opts.record()
    s.segment = {"index": len(s.run["segments"]), "started_at": now(),
                 "command": list(command) if command is not None else sys.argv, "resume": resume,
                 "start_steps": s.start_steps, "env_seed": seed, "torch_device": device}
    s.run["segments"].append(s.segment)
    s.run["seeds"] = {"seed": opts.seed, "env_seeds": [g["env_seed"] for g in s.run["segments"]],
                      "note": "env i of a segment is seeded env_seed + i; a resumed segment uses seed + its start step"}
    s.run["versions"] = versions()

    s.base_env = build_vec_env(opts, seed)
    s.timer = StepTimer(s.base_env)
    model = _load_checkpoint(s, checkpoint, device, seed) if resume else _new_model(s, device, seed)
    s.run["hardware"] = s.segment["hardware"] = hardware(model.device)  # each segment's own: a run may move machines
    model.set_logger(make_logger(out, s.segment["index"], opts.tensorboard))
    s.next_checkpoint = (s.start_steps // opts.checkpoint_every + 1) * opts.checkpoint_every

    callbacks = _callbacks(s)

    def on_signal(signum, _frame):
        s.signal_received = signal.Signals(signum).name
        signal.signal(signum, signal.SIG_DFL)  # a second one ends the process at once

    old_handlers = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    s.run["status"] = "starting"
    write_run_info(out, s.run)
    from quad_envs.agents.console import ConsoleReport

    s.report = ConsoleReport(out, "sb3", f"torch {device}", s.start_steps, opts.total_steps, opts.time_budget,
                             opts.progress_bar, resume, detail=f"backend {opts.backend}, {opts.num_envs} envs")
    s.report.start()

    status = "finished"
    try:
        remaining = int(opts.total_steps) - int(model.num_timesteps)
        s.t_learn0 = time.perf_counter()
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resume,
                        progress_bar=False, tb_log_name="ppo")
        if s.monitor.stop_reason == "time_budget":
            status = "stopped: time budget"
        elif s.monitor.stop_reason:
            status = f"stopped: {s.monitor.stop_reason}"
        t0 = time.perf_counter()
        s.checkpoint(model, final=True, status=status)
        meta = export_meta(model, opts, s.run["run_id"], str(out / SB3_CHECKPOINT))
        policy_from_model(model, *normalisation_of(s.venv), meta=meta).save(out / POLICY)
        s.monitor.checkpoint_s += time.perf_counter() - t0
        s.write_run(model, status)
    finally:
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        s.report.close()
        model.logger.close()
        s.venv.close()
    _print_summary(s, model, status)
    return s.run


def _print_summary(s: Session, model, status: str) -> None:
    t = s.run["time_split"]
    wall = max(t["wall_s"], 1e-9)

    def part(name, key):
        v = t.get(key) or 0.0
        return f"{name} {v:.1f} s ({100 * v / wall:.0f}%)"

    print(f"[{PROG}] time: " + ", ".join([
        part("setup", "setup_s"), part("env.step", "env_step_s"), part("policy inference", "policy_inference_s"),
        part("PPO updates", "learner_update_s"), part("checkpoints+export", "checkpoint_s")]), flush=True)
    s.report.finish(status, int(model.num_timesteps), t["wall_s"], s.out / POLICY)


__all__ = ["Session", "build_model", "build_vec_env", "make_cpu_env", "run_training"]

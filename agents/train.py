"""quadtrack-train: PPO on QuadTrack, on the MJX batch or CPU MuJoCo envs.

    quadtrack-train                                      # the recipe: JAX PPO, 1024 envs, 25 min
    quadtrack-train --preset reference                   # report Table I: SB3 PPO on 1000 MJX envs
    quadtrack-train --trajectories circle --preset reference_script
    quadtrack-train --backend cpu --trajectories line_x --total-steps 100_000
    quadtrack-train --resume --out runs/20250101-120000  # continue a stopped or killed run
    quadtrack-train export runs/20250101-120000 --out policy.npz
    quadtrack-train imitate --out bc.npz                 # clone the classical controller (DAgger)
    quadtrack-train --observe-previous-target --init-policy bc.npz --critic-warmup-steps 200_000
    quadtrack-train --preset reference --learner jax     # Table I with the JAX PPO (quad_envs.agents.jax_learner)

Every option and default is a field of :class:`quad_envs.agents.options.TrainOptions`; this module
checks them (one-line errors, exit 2, before anything is written) and hands them to a learner:
:mod:`quad_envs.agents.sb3_learner` (Stable-Baselines3) or :mod:`quad_envs.agents.jax_learner`.

A run folder (``--out``, new or empty for a new run) receives ``checkpoint.zip`` (SB3 model) and
``vecnormalize.pkl`` (running statistics), or ``jax_checkpoint.npz`` (the JAX learner's state),
``checkpoint.json`` (with their SHA-256), the previous checkpoint (``*.prev.*``), ``run.json``
(options, versions, hardware, speed; written at the start, so a killed run resumes),
``progress*.csv``, ``tensorboard/`` and, at the end, ``policy.npz`` (the weights-only policy of
:mod:`quad_envs.benchmark.policy_file`). The process holds a lock on the folder while it runs.
See docs/training.md and quad_envs.agents.run_folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Sequence

from quad_envs.agents.export import run_export
from quad_envs.agents.imitate_cli import run_imitate
from quad_envs.agents.option_types import trajectory_spec
from quad_envs.agents.options import (CPU_MAX_DEFAULT_ENVS, CPU_ROLLOUT_SAMPLES, DEFAULT_INIT_LOG_STD,
                                      DEFAULT_INIT_OBS_COUNT, MJX_DEFAULT_ENVS, PROG, REFERENCE_N_STEPS,
                                      RUN_CONTROL, TrainOptions, build_train_parser, given_options,
                                      options_from_given)
from quad_envs.agents.run_folder import (CHECKPOINTS, LOCK, RUN_INFO, RunFolderError,
                                         default_out, has_checkpoint, lock_run_folder, new_run_problem, read_json,
                                         resume_checkpoint)
from quad_envs.agents.warm_start import init_policy_problem
from quad_envs.task.config import TIMED_PREFIX
from quad_envs.task.randomization import curriculum_ranges, resolve_dr


def _jax_usable() -> bool:
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    try:
        import jax

        return len(jax.devices()) > 0
    except Exception:  # no JAX, or no usable backend
        return False


def jax_learner():
    """The JAX learner's module (``train(options, out, resume)``); ImportError when JAX or optax
    is not installed."""
    from quad_envs.agents import jax_learner as module

    return module


@dataclasses.dataclass(frozen=True)
class Resolved:
    """What a training invocation runs: the resolved options, the run folder and, on resume, the
    verified checkpoint info to continue from."""

    options: TrainOptions
    out: Path
    checkpoint: dict | None = None


def _trajectory_names(spec: str, parser: argparse.ArgumentParser) -> list[str]:
    """The pool a spec selects, as the envs fly it: unflyable trajectories that came with a tag are
    left out (with a warning), ``"procedural"`` stays as its token (e.g. ``train+procedural``)."""
    from quad_envs.runtimes.pools import flyable_pool
    from quad_envs.task.config import TaskConfig

    try:
        names, _ = flyable_pool(trajectory_spec(spec), TaskConfig())
    except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
        parser.error(f"--trajectories {spec!r}: {exc}".splitlines()[0])
    if not names:
        parser.error(f"--trajectories {spec!r} selects no trajectory")
    return names


def _resolve_new(opts: TrainOptions, parser: argparse.ArgumentParser) -> TrainOptions:
    """Fill the options whose default depends on others (backend, num_envs, n_steps, warm start)."""
    names = _trajectory_names(opts.trajectories, parser)
    backend = opts.backend
    if opts.learner == "jax":  # the JAX learner steps the MJX batch inside its compiled rollout
        if backend == "cpu":
            parser.error("--learner jax runs on the MJX batch; --backend cpu is for --learner sb3")
        backend = "mjx"
    elif backend == "auto":
        backend = "mjx" if _jax_usable() else "cpu"
    num_envs = opts.num_envs or (MJX_DEFAULT_ENVS if backend == "mjx" else min(os.cpu_count() or 1, CPU_MAX_DEFAULT_ENVS))
    n_steps = opts.n_steps or (REFERENCE_N_STEPS if backend == "mjx"
                               else max(REFERENCE_N_STEPS, CPU_ROLLOUT_SAMPLES // num_envs))
    warm = opts.init_policy is not None
    opts = dataclasses.replace(
        opts, backend=backend, num_envs=num_envs, n_steps=n_steps, trajectory_names=tuple(names),
        init_log_std=opts.init_log_std if opts.init_log_std is not None else (DEFAULT_INIT_LOG_STD if warm else None),
        init_obs_count=opts.init_obs_count if opts.init_obs_count is not None else (DEFAULT_INIT_OBS_COUNT if warm else None),
    )
    if opts.mjx_impl == "warp":
        if backend != "mjx":
            parser.error("--mjx-impl warp steps the MJX batch; it needs --backend mjx")
        from quad_envs.runtimes.mjx_env import warp_problem

        problem = warp_problem()
        if problem:
            parser.error(f"--mjx-impl warp: {problem}")
    if opts.learner != "jax":  # the options of the JAX learner alone
        for given, problem in (
                (opts.timed_fraction > 0, "--timed-fraction mixes reference modes in the JAX learner's batch; it needs"),
                (opts.dr_curriculum is not None, "--dr-curriculum moves the JAX learner's DR ranges during the run; it needs"),
                (opts.action_std_final is not None, "--action-std-final anneals the JAX learner's action noise; it needs"),
                (opts.action_std_max is not None, "--action-std-max caps the JAX learner's action noise; it needs"),
                (opts.smooth_temporal or opts.smooth_spatial,
                 "--smooth-temporal and --smooth-spatial are terms of the JAX learner's loss; they need"),
                (opts.privileged_critic, "--privileged-critic is an option of the JAX learner; it needs")):
            if given:
                parser.error(f"{problem} --learner jax")
    if opts.privileged_critic:
        if opts.shared_trunk:
            parser.error("--privileged-critic gives the critic inputs the actor lacks; it cannot share a trunk "
                         "(--shared-trunk)")
        if opts.domain_randomization is None and opts.dr_curriculum is None:
            parser.error("--privileged-critic shows the critic the DR draw; it needs --domain-randomization")
    curriculum_end = resolve_dr(opts.dr_curriculum)
    if curriculum_end is not None:
        try:
            curriculum_ranges(resolve_dr(opts.domain_randomization), curriculum_end)
        except ValueError as exc:
            parser.error(f"--dr-curriculum {opts.dr_curriculum}: {exc}")
    timed_terms = [k for k, _ in opts.reward_scales or () if k.startswith(TIMED_PREFIX)]
    if timed_terms and opts.timed_fraction == 0:
        parser.error(f"--reward-scales {','.join(timed_terms)} weight the timed reference, which no env flies "
                     "without --timed-fraction")
    if (opts.lr_decay_start, opts.lr_final) != (0.0, 0.0) and opts.lr_schedule != "linear":
        parser.error(f"--lr-decay-start and --lr-final shape the linear schedule; --lr-schedule is {opts.lr_schedule}")
    if 0 < opts.timed_fraction and round(opts.timed_fraction * opts.num_envs) < 1:  # 1: timed only
        parser.error(f"--timed-fraction {opts.timed_fraction} of {opts.num_envs} envs gives the timed reference no env")
    if opts.num_envs * opts.n_steps < opts.mini_batches:
        parser.error(f"num_envs * n_steps = {opts.num_envs * opts.n_steps} is smaller than "
                     f"--mini-batches {opts.mini_batches}")
    problem = _env_problem(opts)
    if problem:
        parser.error(problem)
    if warm:
        problem = init_policy_problem(opts.init_policy, opts)
        if problem:
            parser.error(f"--init-policy {opts.init_policy}: {problem}")
    return opts


def _env_problem(opts: TrainOptions) -> str | None:
    """What the env would refuse in the options (reward scales, capture radius, ...), checked
    by the env's own config before anything is built or written."""
    from quad_envs.task.config import make_config

    try:
        make_config(**opts.env_kwargs())
    except (ValueError, TypeError) as exc:
        return f"env options: {exc}"
    return None


def _jax_problem(opts: TrainOptions) -> str | None:
    """What the JAX learner would refuse in the options: an uneven mini-batch split, more
    devices than there are, an env batch that does not split over them."""
    import jax

    from quad_envs.agents.ppo_jax import check_settings

    try:
        check_settings(opts)
    except ValueError as exc:
        return f"--learner jax: {exc}"
    n = len(jax.local_devices())
    if opts.devices is not None and opts.devices > n:
        return f"--devices {opts.devices}: JAX sees only {n} local device{'s' if n != 1 else ''}"
    n_dev = opts.devices or n
    if opts.num_envs % n_dev:
        return f"--num-envs {opts.num_envs} must be divisible by the device count ({n_dev})"
    return None


def _resolve_resume(given: dict, parser: argparse.ArgumentParser) -> Resolved:
    if given.get("out") is None:
        parser.error("--resume needs --out DIR, the folder of the run to continue")
    out = Path(given["out"])
    found = {learner: has_checkpoint(out, latest) or has_checkpoint(out, previous)
             for learner, (latest, previous) in CHECKPOINTS.items()}

    def no_checkpoint(*learners: str) -> str:
        needs = " or ".join(f"{', '.join(p.name for p in CHECKPOINTS[k][0].write_order(out))} ({k})" for k in learners)
        return f"--resume: no checkpoint in {out} (needs {needs})"

    if not (out / RUN_INFO).is_file():
        parser.error(f"--resume: {out / RUN_INFO} is missing, so the run's options are unknown"
                     if any(found.values()) else no_checkpoint(*CHECKPOINTS))
    try:
        run = read_json(out / RUN_INFO)
        recorded = TrainOptions.from_record({"learner": run.get("learner", "sb3"), **run["options"]})
    except RunFolderError as exc:
        parser.error(f"--resume: {exc}")
    except (KeyError, TypeError, AttributeError) as exc:
        parser.error(f"--resume: cannot read the options in {out / RUN_INFO} ({type(exc).__name__}: {exc})")
    if not found.get(recorded.learner):
        parser.error(no_checkpoint(recorded.learner))
    control = {}
    for key, value in given.items():
        if key in ("out", "resume", "resume_previous", "trust_checkpoint") or key in RUN_CONTROL:
            control[key] = value
        elif key == "backend" and value == "auto":
            continue
        elif getattr(recorded, key) != value:
            print(f"{PROG}: warning: --{key.replace('_', '-')} {value!r} ignored: the run in {out} was started with "
                  f"{getattr(recorded, key)!r} and resumes with its recorded options", file=sys.stderr)
    opts = dataclasses.replace(recorded, **control)
    if opts.trajectory_names is None:  # a run.json that records only the spec
        opts = dataclasses.replace(opts, trajectory_names=tuple(_trajectory_names(opts.trajectories, parser)))
    try:
        checkpoint = resume_checkpoint(out, opts.resume_previous, opts.trust_checkpoint, opts.learner)
    except RunFolderError as exc:
        parser.error(f"--resume: {exc}")
    if opts.resume_previous:
        print(f"[{PROG}] resuming from the previous checkpoint ({checkpoint['num_timesteps']:,} steps); "
              "it replaced the damaged latest one", flush=True)
    return Resolved(opts, out, checkpoint)


def resolve_options(args: argparse.Namespace, parser: argparse.ArgumentParser) -> Resolved:
    """Validated, fully resolved options and the run folder; errors exit 2 via parser.error,
    before anything is written."""
    given = given_options(args)
    if given.get("resume_previous") and not given.get("resume"):
        parser.error("--resume-previous goes with --resume")
    if given.get("resume"):
        resolved = _resolve_resume(given, parser)
    else:
        opts = options_from_given(given)
        out = Path(opts.out) if opts.out is not None else default_out()
        problem = new_run_problem(out)
        if problem:
            parser.error(problem)
        resolved = Resolved(_resolve_new(opts, parser), out)
    opts = resolved.options
    if opts.learner == "jax":
        try:
            jax_learner()
        except ImportError as exc:
            parser.error(f"--learner jax: the JAX learner is not installed ({exc})")
        problem = _jax_problem(opts)
        if problem:
            parser.error(problem)
    elif opts.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            parser.error("--device cuda: torch sees no CUDA device")
    return resolved


def _lock(out: Path, parser: argparse.ArgumentParser):
    """The run folder's lock, held until the returned file is closed or this process ends."""
    try:
        return lock_run_folder(out)
    except RunFolderError as exc:
        parser.error(str(exc))
    except OSError as exc:
        parser.error(f"--out {out}: {exc.strerror or exc}")


def _train(resolved: Resolved, parser: argparse.ArgumentParser, t_invocation: float, command: list[str],
           created: bool) -> dict:
    """Run the resolved training in its (locked) run folder; returns its run.json content."""
    opts, out = resolved.options, resolved.out
    try:
        problem = None if opts.resume else new_run_problem(out, locked=True)  # another run may have started meanwhile
        if problem:
            parser.error(problem)
        if opts.learner == "jax":
            module = jax_learner()
            try:
                return module.train(opts, out, opts.resume, command=command, checkpoint=resolved.checkpoint)
            except getattr(module, "CheckpointError", ()) as exc:
                parser.error(f"--resume: {exc}")
        from quad_envs.agents.sb3_learner import run_training

        return run_training(opts, out, opts.resume, t_invocation, command=command, checkpoint=resolved.checkpoint)
    except RunFolderError as exc:  # a trusted checkpoint that does not load
        parser.error(f"--resume: {exc}")
    except BaseException:
        if created and out.is_dir() and all(p.name == LOCK for p in out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)  # leave no empty run folder behind
        raise


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    t_invocation = time.perf_counter()
    if argv and argv[0] == "export":
        return run_export(argv[1:])
    if argv and argv[0] == "imitate":
        return run_imitate(argv[1:])
    if argv and argv[0] == "train":
        argv = argv[1:]
    parser = build_train_parser()
    args = parser.parse_args(argv)
    given = given_options(args)
    lock = None
    try:
        if given.get("resume") and given.get("out") is not None and Path(given["out"]).is_dir():
            lock = _lock(Path(given["out"]), parser)  # before resuming may copy the previous checkpoint back
        resolved = resolve_options(args, parser)
        out = resolved.out
        created = not out.exists()
        if lock is None:
            lock = _lock(out, parser)
        run = _train(resolved, parser, t_invocation, [PROG, *argv], created)
    finally:
        if lock is not None:
            lock.close()
    status = str((run or {}).get("status", ""))
    if status.startswith("stopped: signal "):  # checkpointed, but report the interruption
        return 128 + signal.Signals[status.rsplit(" ", 1)[1]].value
    return 0


__all__ = ["Resolved", "main", "resolve_options"]

if __name__ == "__main__":
    sys.exit(main())

"""quadtrack-train: PPO (Stable-Baselines3) on QuadTrack, on the MJX batch or CPU MuJoCo envs.

    quadtrack-train                                      # Table I defaults, train split, 1000 MJX envs
    quadtrack-train --trajectories circle --preset reference_script
    quadtrack-train --backend cpu --trajectories line_x --total-steps 100_000
    quadtrack-train --resume --out runs/20250101-120000  # continue a stopped or killed run
    quadtrack-train export runs/20250101-120000 --out policy.npz
    quadtrack-train imitate --out bc.npz                 # clone the classical controller (DAgger)
    quadtrack-train --observe-previous-target --init-policy bc.npz --critic-warmup-steps 200_000

A run folder (``--out``) receives ``checkpoint.zip`` (SB3 model), ``vecnormalize.pkl``
(running statistics), ``checkpoint.json``, ``run.json`` (options, versions, hardware,
speed), ``progress*.csv``, ``tensorboard/`` and, at the end, ``policy.npz`` (the weights-only
policy of :mod:`quad_envs.benchmark.policy_file`). See docs/training.md.

From a source checkout without installing, ``python agents/train.py ...`` works the same.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import pickle
import platform
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Sequence

if not __package__:  # ``python agents/train.py``: import quad_envs from this checkout
    _REPO = Path(__file__).resolve().parent.parent
    if (_REPO / "quad_envs").is_dir() and str(_REPO) not in sys.path:
        sys.path.insert(0, str(_REPO))

PROG = "quadtrack-train"
CHECKPOINT = "checkpoint.zip"
VECNORMALIZE = "vecnormalize.pkl"
CHECKPOINT_INFO = "checkpoint.json"
RUN_INFO = "run.json"
POLICY = "policy.npz"

# PPO settings of the reference (report Table I) and of its training script. Every entry is
# also a command-line option; an option given explicitly overrides the preset.
PRESETS: dict[str, dict[str, Any]] = {
    "reference": {
        "n_steps": 16,
        "gamma": 0.98,
        "gae_lambda": 0.95,
        "learning_rate": 3e-4,
        "lr_schedule": "constant",
        "kl_threshold": 0.016,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
        "clip_range": 0.2,
        "clip_range_vf": 0.2,
        "n_epochs": 8,
        "mini_batches": 8,
        "max_grad_norm": 1.0,
        "net_arch": [128, 256, 128],
        "activation": "elu",
        "norm_obs": True,
        "norm_reward": True,
        "clip_obs": 10.0,
    },
}
PRESETS["reference_script"] = dict(
    PRESETS["reference"], gamma=0.975, learning_rate=1e-3, lr_schedule="kl_adaptive", ent_coef=0.05
)
PPO_KEYS = tuple(PRESETS["reference"])
BACKENDS = ("auto", "mjx", "cpu")
MJX_DEFAULT_ENVS = 1000
CPU_MAX_DEFAULT_ENVS = 8
CPU_ROLLOUT_SAMPLES = 2048  # cpu backend default: n_steps = max(16, 2048 // num_envs)
# Options that may change when a run is resumed; all others are taken from run.json.
RUN_CONTROL = ("total_steps", "time_budget", "checkpoint_every", "device", "torch_threads", "progress_bar", "tensorboard")
DEFAULT_INIT_LOG_STD = -1.6  # std 0.2 of the actions around a warm-started actor's mean
DEFAULT_INIT_OBS_COUNT = 1e9  # VecNormalize count given to a warm start's statistics (see --init-obs-count)
# KL-adaptive learning rate (skrl's KLAdaptiveLR defaults).
KL_FACTOR, LR_FACTOR, MIN_LR, MAX_LR = 2.0, 1.5, 1e-6, 1e-2


# ============================================================================ options
def _number_type(cast, accept, expected: str, must: str):
    """An argparse type: parse with ``cast`` ("_" allowed in integers), then require ``accept``."""

    def parse(text: str):
        try:
            value = cast(text.replace("_", "")) if cast is int else cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"must be {must}, got {value if cast is int else text}")
        return value

    return parse


_positive_int = _number_type(int, lambda v: v >= 1, "a positive integer", "a positive integer")
_nonneg_int = _number_type(int, lambda v: v >= 0, "an integer >= 0", "an integer >= 0")
_positive_float = _number_type(float, lambda v: v > 0 and math.isfinite(v), "a positive number",
                               "a positive finite number")
_finite_float = _number_type(float, math.isfinite, "a number", "a finite number")
_nonneg_float = _number_type(float, lambda v: v >= 0 and math.isfinite(v), "a number >= 0",
                             "a finite number >= 0")


def _unit_float(text: str) -> float:
    value = _positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def _layer_sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated layer widths like 128,256,128, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"layer widths must be positive integers, got {text!r}")
    return sizes


def build_train_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"{PROG} [train]",
        description="Train a PPO policy (Stable-Baselines3) on QuadTrack. Defaults are the reference's "
        "hyper-parameters (report Table I) on 1000 MJX envs.",
        epilog=f"Export a checkpoint to a weights-only policy: {PROG} export CHECKPOINT --out policy.npz "
        f"(see {PROG} export --help). Clone the classical controller as a warm start: {PROG} imitate --out "
        f"bc.npz (see {PROG} imitate --help). Details: docs/training.md.",
    )
    env = p.add_argument_group("environment")
    env.add_argument("--backend", choices=BACKENDS, default=None,
                     help="mjx: one batched MJX env (JAX); cpu: MuJoCo envs in subprocesses; "
                     "auto: mjx, on the GPU when JAX sees one, else on the CPU (measured ~10x faster end "
                     "to end than the cpu backend on a 2-core machine); cpu only if JAX is unusable (default: auto)")
    env.add_argument("--num-envs", type=_positive_int, default=None, metavar="N",
                     help=f"parallel envs (default: {MJX_DEFAULT_ENVS} on mjx, the CPU count capped at "
                     f"{CPU_MAX_DEFAULT_ENVS} on cpu)")
    env.add_argument("--trajectories", default=None, metavar="SPEC",
                     help="trajectory pool drawn from at each reset: a name, a tag (train, common, held_out, "
                     "all, a family) or comma-separated names (default: train, one universal policy)")
    env.add_argument("--reward-variant", choices=("report", "reference_code", "shaped"), default=None,
                     help="reward of the report (eqs. 3-7), of the reference code, or QuadTrack's shaped one "
                     "(default: report)")
    env.add_argument("--action-mode", choices=("ctbr", "rotor_thrust", "body_torque"), default=None,
                     help="policy output: collective thrust and body rates, rotor thrusts, or body torque "
                     "(default: ctbr)")
    env.add_argument("--reset-noise", type=_nonneg_float, default=None, metavar="M",
                     help="uniform start perturbation (m, and proportional velocity/attitude noise) "
                     "(default: 0, the reference start)")
    env.add_argument("--domain-randomization", choices=("train", "eval"), default=None,
                     help="per-episode draws of mass, inertia, thrust, drag, motor lag, delay, noise, wind "
                     "(default: off; see docs/env.md)")
    env.add_argument("--observe-previous-target", action=argparse.BooleanOptionalAction, default=None,
                     help="append previous target - position to the observation (22 numbers instead of the "
                     "reference's 19; the start of the segment the tracking error is measured from) (default: off)")
    env.add_argument("--end-on-completion", action=argparse.BooleanOptionalAction, default=None,
                     help="end an episode when its last waypoint is reached instead of hovering there until "
                     "the step limit (the reference holds the final point) (default: off)")

    warm = p.add_argument_group("warm start")
    warm.add_argument("--init-policy", type=Path, default=None, metavar="PATH.npz",
                      help="start PPO's actor from this weights-only policy file (e.g. from `imitate`): its "
                      "layers and observation statistics are copied in; architecture and observation size must "
                      "match the run's (default: none, a fresh actor)")
    warm.add_argument("--init-log-std", type=_finite_float, default=None, metavar="X",
                      help="initial log std of PPO's Gaussian actions (default: -1.6, std 0.2, with "
                      "--init-policy; SB3's 0 otherwise)")
    warm.add_argument("--init-obs-count", type=_positive_float, default=None, metavar="N",
                      help="sample count credited to the file's observation statistics: the running mean/var "
                      "then drift by about steps / (N + steps); drifted statistics change what the cloned actor "
                      "computes, so the default keeps them practically fixed (default: 1e9 with --init-policy)")
    warm.add_argument("--critic-warmup-steps", type=_nonneg_int, default=None, metavar="N",
                      help="keep the actor (and its log std) frozen for the PPO updates of the first N env "
                      "steps, so the value function fits before the policy moves (default: 0)")

    ppo = p.add_argument_group("PPO (each overrides the preset)")
    ppo.add_argument("--preset", choices=tuple(PRESETS), default=None,
                     help="reference: report Table I; reference_script: the training script's variants "
                     "(gamma 0.975, lr 1e-3 KL-adaptive, ent_coef 0.05) (default: reference)")
    ppo.add_argument("--n-steps", type=_positive_int, default=None, metavar="N",
                     help="rollout length per env (default: 16 on mjx; max(16, 2048 // num_envs) on cpu)")
    ppo.add_argument("--gamma", type=_unit_float, default=None, help="discount (reference 0.98, script 0.975)")
    ppo.add_argument("--gae-lambda", type=_unit_float, default=None, help="GAE lambda (0.95)")
    ppo.add_argument("--learning-rate", type=_positive_float, default=None, metavar="LR",
                     help="Adam learning rate (reference 3e-4, script 1e-3)")
    ppo.add_argument("--lr-schedule", choices=("constant", "kl_adaptive"), default=None,
                     help="constant, or skrl-style KL-adaptive after each update (reference constant, "
                     "script kl_adaptive)")
    ppo.add_argument("--kl-threshold", type=_positive_float, default=None,
                     help="KL-adaptive target: lr / 1.5 above 2x, lr x 1.5 below 1/2 of it (0.016)")
    ppo.add_argument("--ent-coef", type=_nonneg_float, default=None, help="entropy coefficient (reference 0.01, script 0.05)")
    ppo.add_argument("--vf-coef", type=_positive_float, default=None, help="value-loss coefficient (SB3's 0.5)")
    ppo.add_argument("--clip-range", type=_positive_float, default=None, help="policy ratio clip (0.2)")
    ppo.add_argument("--clip-range-vf", type=_nonneg_float, default=None,
                     help="value clip around the old value, in normalised-reward units; 0 disables (0.2)")
    ppo.add_argument("--n-epochs", type=_positive_int, default=None, help="epochs per update (8)")
    ppo.add_argument("--mini-batches", type=_positive_int, default=None,
                     help="mini-batches per epoch: batch_size = num_envs * n_steps / this (8)")
    ppo.add_argument("--max-grad-norm", type=_positive_float, default=None, help="gradient-norm clip (1.0)")
    ppo.add_argument("--target-kl", type=_positive_float, default=None, metavar="KL",
                     help="SB3's early stop: end an update's epochs once its approx_kl exceeds 1.5 x KL; a "
                     "guard for fine-tuning a warm-started actor (default: none, as the reference)")
    ppo.add_argument("--net-arch", type=_layer_sizes, default=None, metavar="W,W,...",
                     help="hidden widths of the policy and of the (separate) value MLP (128,256,128)")
    ppo.add_argument("--activation", choices=("elu", "tanh", "relu"), default=None, help="hidden activation (elu)")
    ppo.add_argument("--norm-obs", action=argparse.BooleanOptionalAction, default=None,
                     help="running observation normalisation (VecNormalize) (on)")
    ppo.add_argument("--norm-reward", action=argparse.BooleanOptionalAction, default=None,
                     help="running reward normalisation, standing in for skrl's value normalisation (on)")
    ppo.add_argument("--clip-obs", type=_positive_float, default=None, help="clip of normalised observations (10)")

    run = p.add_argument_group("run")
    run.add_argument("--seed", type=int, default=None, help="seed of torch, the policy and env i (seed + i) (default: 0)")
    run.add_argument("--total-steps", type=_positive_int, default=None, metavar="N",
                     help="stop when this many env steps were trained on in all (default: 2_000_000)")
    run.add_argument("--time-budget", type=_positive_float, default=None, metavar="S",
                     help="wall-clock seconds for this invocation; stops at the first rollout boundary past "
                     "it (default: none)")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="run folder (default: runs/<timestamp>)")
    run.add_argument("--checkpoint-every", type=_positive_int, default=None, metavar="N",
                     help="env steps between checkpoints (default: 200_000)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out from its last checkpoint, with the options of its run.json")
    run.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                     help="torch device (default: auto = cuda with the mjx backend when available, else cpu)")
    run.add_argument("--torch-threads", type=_positive_int, default=None, metavar="N",
                     help="torch CPU threads (default: min(4, CPU count // 2), at least 1; tiny MLP updates "
                     "slow down with more threads on a busy machine)")
    run.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=None,
                     help="SB3's progress bar (default: on when stdout is a terminal)")
    run.add_argument("--tensorboard", action=argparse.BooleanOptionalAction, default=None,
                     help="TensorBoard logs in DIR/tensorboard (default: on)")
    return p


def build_export_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"{PROG} export",
        description="Convert an SB3 checkpoint (+ its vecnormalize.pkl) to a weights-only policy file "
        "(quad_envs.benchmark.policy_file format, loads without pickle).",
    )
    p.add_argument("checkpoint", type=Path, metavar="CHECKPOINT",
                   help="a run folder or its checkpoint.zip")
    p.add_argument("--out", type=Path, default=None, help="policy file to write, .npz (default: policy.npz beside the checkpoint)")
    p.add_argument("--vecnormalize", type=Path, default=None,
                   help="VecNormalize statistics (default: vecnormalize.pkl beside the checkpoint)")
    return p


def _imitation_defaults() -> dict[str, Any]:
    """behaviour_clone's keyword defaults: the single source of the imitate options' defaults."""
    import inspect

    from quad_envs.agents.imitation import behaviour_clone

    return {k: v.default for k, v in inspect.signature(behaviour_clone).parameters.items()
            if v.default is not inspect.Parameter.empty}


def build_imitate_parser() -> argparse.ArgumentParser:
    d = _imitation_defaults()
    p = argparse.ArgumentParser(
        prog=f"{PROG} imitate",
        description="Behaviour-clone the classical controller (quad_envs.agents.baseline) into PPO's MLP with "
        "DAgger (quad_envs.agents.imitation.behaviour_clone) and save a weights-only policy file, the warm start "
        f"for `{PROG} --init-policy`. Defaults take about 4-6 minutes on the train split on 2 CPU cores.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="PATH.npz", help="policy file to write (.npz)")
    p.add_argument("--trajectories", default="train", metavar="SPEC",
                   help="trajectories flown: a name, a tag or comma-separated names (default: train)")
    p.add_argument("--rounds", type=_positive_int, default=d["rounds"],
                   help=f"collect-fit rounds: the first flies the expert with noise, later ones mix in the "
                   f"learner (default: {d['rounds']})")
    p.add_argument("--episodes", type=_positive_int, default=d["episodes_per_trajectory"], metavar="E",
                   help=f"episodes per trajectory in the first round (default: {d['episodes_per_trajectory']})")
    p.add_argument("--dagger-episodes", type=_positive_int, default=d["dagger_episodes_per_trajectory"],
                   metavar="E", help="episodes per trajectory in each later round "
                   f"(default: {d['dagger_episodes_per_trajectory']})")
    betas = ",".join(f"{b:g}" for b in d["betas"])
    p.add_argument("--betas", default=betas, metavar="B,B,...",
                   help="per round, the probability that the expert, not the learner, acts at a step; round 1 "
                   f"has no learner yet, the last value repeats (default: {betas})")
    p.add_argument("--action-noise", type=_nonneg_float, default=d["action_noise"], metavar="S",
                   help="largest std of the correlated exploration noise on executed actions; each episode "
                   f"draws its std from [0, S] (default: {d['action_noise']})")
    p.add_argument("--reset-noise", type=_nonneg_float, default=d["reset_noise"], metavar="M",
                   help=f"start-state perturbation of the env (default: {d['reset_noise']})")
    p.add_argument("--epochs", type=_positive_int, default=d["epochs"],
                   help=f"epochs of the first fit (default: {d['epochs']})")
    p.add_argument("--refit-epochs", type=_positive_int, default=d["refit_epochs"],
                   help=f"epochs of each later refit on the aggregate (default: {d['refit_epochs']})")
    p.add_argument("--lr", type=_positive_float, default=d["lr"],
                   help=f"Adam learning rate of the fits (default: {d['lr']})")
    p.add_argument("--observe-previous-target", action=argparse.BooleanOptionalAction,
                   default=d["observe_previous_target"],
                   help="the learner also observes the previous target; train with --observe-previous-target "
                   f"then (default: {'on' if d['observe_previous_target'] else 'off'})")
    arch = ",".join(str(h) for h in d["hidden"])
    p.add_argument("--net-arch", type=_layer_sizes, default=list(d["hidden"]), metavar="W,W,...",
                   help=f"hidden widths, as PPO's --net-arch (default: {arch})")
    p.add_argument("--activation", choices=("elu", "tanh", "relu"), default=d["activation"],
                   help=f"hidden activation (default: {d['activation']})")
    p.add_argument("--seed", type=int, default=d["seed"], help=f"seed of the episodes and the fits (default: {d['seed']})")
    p.add_argument("--torch-threads", type=_positive_int, default=d["torch_threads"], metavar="N",
                   help=f"torch CPU threads for the fits (default: {d['torch_threads']})")
    return p


def run_imitate(argv: Sequence[str]) -> int:
    parser = build_imitate_parser()
    args = parser.parse_args(argv)
    if args.out.suffix != ".npz":
        parser.error(f"--out must end in .npz, got {args.out}")
    from quad_envs.dataset import resolve_trajectories

    spec = args.trajectories
    items = [t.strip() for t in spec.split(",") if t.strip()] if "," in spec else spec
    try:
        names = resolve_trajectories(items)
    except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
        parser.error(f"--trajectories {spec!r}: {exc}".splitlines()[0])
    try:
        betas = [float(b) for b in args.betas.split(",") if b.strip()]
    except ValueError:
        betas = []
    if not betas or not all(0.0 <= b <= 1.0 for b in betas):
        parser.error(f"--betas: expected comma-separated numbers in [0, 1], got {args.betas!r}")
    from quad_envs.agents.imitation import behaviour_clone

    t0 = time.perf_counter()
    policy = behaviour_clone(
        names, rounds=args.rounds, episodes_per_trajectory=args.episodes,
        dagger_episodes_per_trajectory=args.dagger_episodes, betas=betas, action_noise=args.action_noise,
        reset_noise=args.reset_noise, seed=args.seed, observe_previous_target=args.observe_previous_target,
        hidden=args.net_arch, activation=args.activation, epochs=args.epochs, refit_epochs=args.refit_epochs,
        lr=args.lr, torch_threads=args.torch_threads, log=lambda msg: print(msg, flush=True),
    )
    policy.meta["source"]["command"] = [PROG, "imitate", *argv]
    path = policy.save(args.out)
    print(f"[{PROG}] wrote {path} ({policy.meta['source']['samples']:,} samples, "
          f"{time.perf_counter() - t0:.0f} s); evaluate with: quadtrack-bench --policy {path}", flush=True)
    return 0


def _jax_usable() -> bool:
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    try:
        import jax

        return len(jax.devices()) > 0
    except Exception:  # no JAX, or no usable backend
        return False


def _read_json(path: Path) -> dict:
    with open(path) as f:
        return json.load(f)


def has_checkpoint(out: Path) -> bool:
    return all((out / name).is_file() for name in (CHECKPOINT, VECNORMALIZE, CHECKPOINT_INFO))


def _given(args: argparse.Namespace) -> dict[str, Any]:
    """Options the user gave on the command line (argparse defaults are all None)."""
    return {k: v for k, v in vars(args).items() if v is not None and k not in ("resume", "out")}


def resolve_options(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple[dict, Path]:
    """Validated, fully resolved options and the run folder; errors exit 2 via parser.error."""
    from quad_envs.dataset import resolve_trajectories

    if args.resume:
        if args.out is None:
            parser.error("--resume needs --out DIR, the folder of the run to continue")
        out = args.out
        if not has_checkpoint(out):
            parser.error(f"--resume: no checkpoint in {out} (needs {CHECKPOINT}, {VECNORMALIZE} and {CHECKPOINT_INFO})")
        if not (out / RUN_INFO).is_file():
            parser.error(f"--resume: {out / RUN_INFO} is missing, so the run's options are unknown")
        try:
            recorded = dict(_read_json(out / RUN_INFO)["options"])
        except (OSError, ValueError, KeyError) as exc:
            parser.error(f"--resume: cannot read the options in {out / RUN_INFO} ({exc})")
        given = _given(args)
        for key, value in given.items():
            if key in RUN_CONTROL:
                recorded[key] = value
            elif key == "backend" and value == "auto":
                continue
            elif recorded.get(key) != value:
                flag = "--" + key.replace("_", "-")
                print(f"{PROG}: warning: {flag} {value!r} ignored: the run in {out} was started with "
                      f"{recorded.get(key)!r} and resumes with its recorded options", file=sys.stderr)
        opts = recorded
    else:
        out = args.out or _default_out()
        if (out / RUN_INFO).exists() or (out / CHECKPOINT_INFO).exists():
            parser.error(f"{out} already holds a run; pass --resume to continue it or choose another --out")
        opts = {}
        spec = args.trajectories or "train"
        items = [s.strip() for s in spec.split(",") if s.strip()] if "," in spec else spec
        try:
            names = resolve_trajectories(items)
        except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
            parser.error(f"--trajectories {spec!r}: {exc}".splitlines()[0])
        if not names:
            parser.error(f"--trajectories {spec!r} selects no trajectory")
        backend = args.backend or "auto"
        if backend == "auto":
            backend = "mjx" if _jax_usable() else "cpu"
        num_envs = args.num_envs or (MJX_DEFAULT_ENVS if backend == "mjx" else min(os.cpu_count() or 1, CPU_MAX_DEFAULT_ENVS))
        preset = args.preset or "reference"
        ppo = {k: (getattr(args, k) if getattr(args, k) is not None else v) for k, v in PRESETS[preset].items()}
        if args.n_steps is None and backend == "cpu":
            ppo["n_steps"] = max(PRESETS[preset]["n_steps"], CPU_ROLLOUT_SAMPLES // num_envs)
        opts.update(
            backend=backend,
            num_envs=num_envs,
            trajectories=spec,
            trajectory_names=list(names),
            reward_variant=args.reward_variant or "report",
            action_mode=args.action_mode or "ctbr",
            reset_noise=args.reset_noise if args.reset_noise is not None else 0.0,
            observe_previous_target=bool(args.observe_previous_target),
            end_on_completion=bool(args.end_on_completion),
            domain_randomization=args.domain_randomization,
            preset=preset,
            **ppo,
            seed=args.seed if args.seed is not None else 0,
            total_steps=args.total_steps or 2_000_000,
            time_budget=args.time_budget,
            checkpoint_every=args.checkpoint_every or 200_000,
            device=args.device or "auto",
            torch_threads=args.torch_threads,
            progress_bar=args.progress_bar,
            tensorboard=True if args.tensorboard is None else args.tensorboard,
            init_policy=str(args.init_policy) if args.init_policy is not None else None,
            init_log_std=(args.init_log_std if args.init_log_std is not None
                          else (DEFAULT_INIT_LOG_STD if args.init_policy is not None else None)),
            init_obs_count=(args.init_obs_count if args.init_obs_count is not None
                            else (DEFAULT_INIT_OBS_COUNT if args.init_policy is not None else None)),
            critic_warmup_steps=args.critic_warmup_steps or 0,
            target_kl=args.target_kl,
        )
        if opts["num_envs"] * opts["n_steps"] < opts["mini_batches"]:
            parser.error(f"num_envs * n_steps = {opts['num_envs'] * opts['n_steps']} is smaller than "
                         f"--mini-batches {opts['mini_batches']}")
        if args.init_policy is not None:
            problem = init_policy_problem(args.init_policy, opts)
            if problem:
                parser.error(f"--init-policy {args.init_policy}: {problem}")
    if opts["device"] == "cuda":
        import torch

        if not torch.cuda.is_available():
            parser.error("--device cuda: torch sees no CUDA device")
    return opts, out


def _default_out() -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out, k = Path("runs") / stamp, 1
    while out.exists():
        k += 1
        out = Path("runs") / f"{stamp}-{k}"
    return out


# ============================================================================ envs
def _make_cpu_env(rank: int, opts: dict, in_subprocess: bool):
    """One Monitor-wrapped CPU env (runs inside the worker process)."""
    if in_subprocess:  # Ctrl-C / SIGTERM of the process group: the trainer stops cleanly and closes
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the workers (which also exit if it dies)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from stable_baselines3.common.monitor import Monitor

    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    env = QuadTrackEnv(trajectories=opts["trajectory_names"], **env_options(opts))
    return Monitor(env)


def env_options(opts: dict) -> dict:
    """The env keywords of a run's options, the same for both backends (older runs lack some)."""
    return dict(
        reward_variant=opts["reward_variant"],
        action_mode=opts["action_mode"],
        reset_noise=opts["reset_noise"],
        observe_previous_target=bool(opts.get("observe_previous_target", False)),
        end_on_completion=bool(opts.get("end_on_completion", False)),
        domain_randomization=opts.get("domain_randomization"),
    )


def build_vec_env(opts: dict, seed: int):
    """The raw SB3 VecEnv of the options' backend (no normalisation)."""
    if opts["backend"] == "mjx":
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # before JAX initialises
        from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

        venv = make_sb3_vec_env(opts["num_envs"], trajectories=opts["trajectory_names"], seed=seed,
                                **env_options(opts))
    else:
        import functools
        import multiprocessing

        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        n = opts["num_envs"]
        if n == 1:
            venv = DummyVecEnv([functools.partial(_make_cpu_env, 0, opts, False)])
        else:
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            venv = SubprocVecEnv([functools.partial(_make_cpu_env, i, opts, True) for i in range(n)], start_method=method)
    venv.seed(seed)  # env i gets seed + i at its first reset
    return venv


def _sb3_vec_env_wrapper():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


def make_step_timer(venv):
    """Wrap ``venv`` so that the time inside its step (async + wait) is summed."""
    VecEnvWrapper = _sb3_vec_env_wrapper()

    class StepTimer(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.step_s = 0.0  # all steps but the first
            self.first_step_s = None  # includes JIT compilation on mjx
            self.n_steps = 0
            self._t0 = 0.0

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions):
            self._t0 = time.perf_counter()
            self.venv.step_async(actions)

        def step_wait(self):
            out = self.venv.step_wait()
            dt = time.perf_counter() - self._t0
            if self.first_step_s is None:
                self.first_step_s = dt
            else:
                self.step_s += dt
            self.n_steps += 1
            return out

    return StepTimer(venv)


# ============================================================================ callbacks
def _base_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


def kl_adaptive_lr(lr: float, kl: float, threshold: float) -> float:
    """skrl's KLAdaptiveLR step: divide by 1.5 above 2x the threshold, multiply below half."""
    if kl > threshold * KL_FACTOR:
        lr = max(lr / LR_FACTOR, MIN_LR)
    elif kl < threshold / KL_FACTOR:
        lr = min(lr * LR_FACTOR, MAX_LR)
    return lr


def make_kl_callback(threshold: float):
    """After each PPO update, adapt the learning rate to that update's mean approx_kl.

    SB3 sets the optimiser's lr from ``model.lr_schedule`` at the start of each ``train()``,
    so the new rate is installed as a constant schedule (and as ``model.learning_rate``, which
    ``PPO.load`` rebuilds the schedule from)."""
    BaseCallback = _base_callback()

    class KLAdaptiveLR(BaseCallback):
        def __init__(self):
            super().__init__()
            self.threshold = threshold
            self.lr = None
            self._seen_updates = None

        def _on_training_start(self) -> None:
            self.lr = float(self.model.lr_schedule(1.0))
            self._seen_updates = self.model._n_updates

        def _on_rollout_start(self) -> None:
            if self.model._n_updates == self._seen_updates:
                return  # no update since the last look
            self._seen_updates = self.model._n_updates
            if getattr(self.model, "quadtrack_actor_frozen", False):
                return  # a critic-warmup update: the policy did not move, its KL says nothing
            kl = self.model.logger.name_to_value.get("train/approx_kl")
            if kl is None or not math.isfinite(float(kl)):
                return
            self.set_lr(kl_adaptive_lr(self.lr, float(kl), self.threshold))

        def set_lr(self, lr: float) -> None:
            from stable_baselines3.common.utils import ConstantSchedule

            self.lr = float(lr)
            self.model.learning_rate = self.lr
            self.model.lr_schedule = ConstantSchedule(self.lr)

        def _on_step(self) -> bool:
            return True

    return KLAdaptiveLR()


def actor_parameters(model) -> list:
    """The parameters of SB3 PPO's actor: its MLP, the action layer and the log std."""
    import torch

    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


def set_actor_frozen(model, frozen: bool) -> None:
    """Freeze (no gradients, so Adam leaves them alone) or thaw the actor's parameters."""
    for p in actor_parameters(model):
        p.requires_grad_(not frozen)
        if frozen:
            p.grad = None
    model.quadtrack_actor_frozen = bool(frozen)


def make_critic_warmup_callback(steps: int):
    """Keep the actor frozen for the PPO updates that follow rollouts ending at or before
    ``steps`` env steps in all; only the value network learns from them."""
    BaseCallback = _base_callback()

    class CriticWarmup(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps = int(steps)

        def _decide(self) -> None:
            frozen = self.model.num_timesteps <= self.steps
            if frozen != getattr(self.model, "quadtrack_actor_frozen", False):
                set_actor_frozen(self.model, frozen)
                if not frozen:
                    print(f"[{PROG}] critic warm-up over at {self.model.num_timesteps:,} steps: the actor learns "
                          "from now on", flush=True)

        def _on_training_start(self) -> None:
            if self.model.num_timesteps < self.steps:
                set_actor_frozen(self.model, True)

        def _on_rollout_end(self) -> None:  # before the update that learns from this rollout
            self._decide()

        def _on_training_end(self) -> None:
            set_actor_frozen(self.model, False)  # a saved model has a trainable actor

        def _on_step(self) -> bool:
            return True

    return CriticWarmup()


def init_policy_problem(path, opts: dict) -> str | None:
    """Why the policy file at ``path`` cannot start this run's actor, or None if it can."""
    from quad_envs.task.config import TaskConfig
    from quad_envs.benchmark.policy_file import load_policy
    from quad_envs.task.tracking import obs_size

    try:
        policy = load_policy(path)
    except (OSError, ValueError) as exc:
        return " ".join(str(exc).split())
    n_obs = obs_size(TaskConfig().n_targets, bool(opts.get("observe_previous_target", False)))
    prev = opts.get("observe_previous_target", False)
    env_meta = policy.meta.get("env") or {}
    if policy.obs_size != n_obs:
        hint = ""
        if env_meta.get("observe_previous_target") and not prev:
            hint = " (it was made with observe_previous_target: add --observe-previous-target)"
        elif prev and env_meta.get("observe_previous_target") is False:
            hint = " (it was made without observe_previous_target: drop --observe-previous-target)"
        return f"it takes observations of size {policy.obs_size}, the run's are {n_obs}{hint}"
    if policy.action_size != 4:
        return f"it outputs {policy.action_size} actions, the run's action space has 4"
    hidden = [w.shape[0] for w in policy.weights[:-1]]
    if hidden != list(opts["net_arch"]):
        return f"its hidden layers are {hidden}, the run's --net-arch is {list(opts['net_arch'])}"
    if policy.activation != opts["activation"]:
        return f"its activation is {policy.activation}, the run's --activation is {opts['activation']}"
    if env_meta.get("action_mode") not in (None, opts["action_mode"]):
        return f"it was made for action mode {env_meta['action_mode']!r}, the run's is {opts['action_mode']!r}"
    if env_meta.get("observe_previous_target") is not None and bool(env_meta["observe_previous_target"]) != bool(prev):
        return (f"it was made with observe_previous_target={env_meta['observe_previous_target']}, the run has "
                f"{bool(prev)}")
    if (policy.obs_mean is not None) != bool(opts["norm_obs"]):
        return ("it has observation statistics but the run has --no-norm-obs" if policy.obs_mean is not None
                else "it has no observation statistics but the run normalises observations (--norm-obs)")
    if policy.obs_mean is not None and policy.obs_clip != opts["clip_obs"]:
        return f"its observation clip is {policy.obs_clip}, the run's --clip-obs is {opts['clip_obs']}"
    return None


def load_init_policy(model, vecnorm, policy, log_std: float | None = DEFAULT_INIT_LOG_STD,
                     obs_count: float = DEFAULT_INIT_OBS_COUNT) -> None:
    """Copy an :class:`MLPPolicy`'s layers into SB3 PPO's actor (policy_net's Linear layers,
    then action_net), its observation statistics into ``vecnorm.obs_rms`` (credited with
    ``obs_count`` samples, so they drift by about steps / (obs_count + steps)) and fill the
    actor's log std with ``log_std``.
    The architecture must match (see :func:`init_policy_problem`); raises ValueError if not."""
    import numpy as np
    import torch

    sb3 = model.policy
    linears = [m for m in sb3.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [sb3.action_net]
    shapes = [tuple(m.weight.shape) for m in linears]
    if shapes != [w.shape for w in policy.weights]:
        raise ValueError(f"policy layers {[w.shape for w in policy.weights]} do not fit the actor's {shapes}")
    with torch.no_grad():
        for m, w, b in zip(linears, policy.weights, policy.biases):
            m.weight.copy_(torch.as_tensor(w, dtype=m.weight.dtype))
            m.bias.copy_(torch.as_tensor(b, dtype=m.bias.dtype))
        if log_std is not None:
            sb3.log_std.fill_(float(log_std))
    if policy.obs_mean is not None:
        if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
            raise ValueError("the policy has observation statistics but the run does not normalise observations")
        vecnorm.obs_rms.mean = np.array(policy.obs_mean, dtype=np.float64)
        vecnorm.obs_rms.var = np.array(policy.obs_var, dtype=np.float64)
        vecnorm.obs_rms.count = float(obs_count)
        vecnorm.epsilon = policy.obs_epsilon
    elif vecnorm is not None and getattr(vecnorm, "norm_obs", False):
        raise ValueError("the policy has no observation statistics but the run normalises observations")


TRACKED_INFO_KEYS = ("tracking_error", "distance_to_target", "speed", "captured")


def make_monitor_callback(session: "Session"):
    """Timing, per-term reward logging, checkpoints, time budget and clean stops."""
    BaseCallback = _base_callback()
    import numpy as np

    class TrainingMonitor(BaseCallback):
        def __init__(self):
            super().__init__()
            self.s = session
            self.rollout_s = 0.0
            self.train_s = 0.0
            self.checkpoint_s = 0.0
            self.stop_reason: str | None = None
            self._phase = None
            self._t_phase = 0.0
            self._steps_in_rollout = 0
            self._last_print = time.perf_counter()
            self._reset_stats()

        def _reset_stats(self):
            self._sums: dict[str, float] = {}
            self._count = 0
            self._episodes = 0
            self._timeouts = 0
            self._completed = 0
            self._with_completed = 0
            self._reward_sum = 0.0

        # ---- SB3 hooks
        def _on_training_start(self) -> None:
            self._phase = None

        def _on_rollout_start(self) -> None:
            now = time.perf_counter()
            if self._phase == "train":
                self.train_s += now - self._t_phase
            steps = self.model.num_timesteps
            if steps >= self.s.next_checkpoint:
                t0 = time.perf_counter()
                self.s.checkpoint(self.model, final=False)
                self.checkpoint_s += time.perf_counter() - t0
            budget = self.s.opts.get("time_budget")
            if (self.stop_reason is None and budget and steps > self.s.start_steps
                    and time.perf_counter() - self.s.t_invocation >= budget):
                self.stop_reason = "time_budget"
            self._steps_in_rollout = 0
            self._phase, self._t_phase = "rollout", time.perf_counter()

        def _on_step(self) -> bool:
            self._steps_in_rollout += 1
            if self.stop_reason is None and self.s.signal_received is not None:
                self.stop_reason = f"signal {self.s.signal_received}"
            if self.stop_reason is not None:
                # Drop the unfinished rollout from the count: it is never trained on.
                self.model.num_timesteps -= self._steps_in_rollout * self.training_env.num_envs
                return False
            self._accumulate()
            return True

        def _on_rollout_end(self) -> None:
            now = time.perf_counter()
            self.rollout_s += now - self._t_phase
            self._record()
            self._maybe_print()
            self._phase, self._t_phase = "train", time.perf_counter()

        def _on_training_end(self) -> None:
            now = time.perf_counter()
            if self._phase == "train":
                self.train_s += now - self._t_phase
            elif self._phase == "rollout":
                self.rollout_s += now - self._t_phase
            self._phase = None

        # ---- metrics
        def _accumulate(self):
            infos = self.locals.get("infos") or []
            dones = self.locals.get("dones")
            metrics = getattr(self.s.base_env, "last_metrics", None)
            sums = self._sums
            if metrics:  # mjx: one dict of batch means per step
                for k, v in metrics.items():
                    sums[k] = sums.get(k, 0.0) + float(v)
                self._count += 1
            else:  # cpu: one info dict per env
                for info in infos:
                    for k, v in info.items():
                        if k.startswith("reward_") or k in TRACKED_INFO_KEYS:
                            sums[k] = sums.get(k, 0.0) + float(v)
                self._count += len(infos)
            raw = self.training_env.get_original_reward() if hasattr(self.training_env, "get_original_reward") else None
            if raw is not None:
                self._reward_sum += float(np.mean(raw)) * (1 if metrics else len(infos))
            if dones is not None and np.any(dones):
                for i in np.flatnonzero(dones):
                    info = infos[i] if i < len(infos) else {}
                    self._episodes += 1
                    self._timeouts += bool(info.get("TimeLimit.truncated", False))
                    if "completed" in info:
                        self._with_completed += 1
                        self._completed += bool(info["completed"])

        def _record(self):
            if self._count:
                for k, v in sorted(self._sums.items()):
                    self.logger.record(f"quadtrack/{k}", v / self._count)
                self.logger.record("quadtrack/reward", self._reward_sum / self._count)
            self.logger.record("quadtrack/episodes", self._episodes)
            if self._episodes:
                self.logger.record("quadtrack/timeout_rate", self._timeouts / self._episodes)
            if self._with_completed:
                self.logger.record("quadtrack/completion_rate", self._completed / self._with_completed)
            self.last = {k: v / max(self._count, 1) for k, v in self._sums.items()}
            self.last["reward"] = self._reward_sum / max(self._count, 1)
            self._reset_stats()

        def _maybe_print(self):
            if self.s.progress_bar or time.perf_counter() - self._last_print < 30.0:
                return
            self._last_print = time.perf_counter()
            self.s.print_status(self.model, getattr(self, "last", {}))

    return TrainingMonitor()


# ============================================================================ files
def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:
        pass
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _atomic_write(path: Path, write) -> None:
    """``write(file)`` into a temporary file beside ``path``, fsync, then rename over it."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json(path: Path, data: dict) -> None:
    text = json.dumps(data, indent=2, sort_keys=False, default=_json_default).encode() + b"\n"
    _atomic_write(path, lambda f: f.write(text))


def versions() -> dict[str, str | None]:
    from importlib import metadata

    import quad_envs

    out: dict[str, str | None] = {"python": platform.python_version(), "quad_envs": quad_envs.__version__}
    for dist in ("quadtrack", "stable-baselines3", "torch", "jax", "jaxlib", "mujoco", "mujoco-mjx", "gymnasium", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    out["git_commit"] = _git_commit(Path(quad_envs.__file__).resolve().parent.parent)
    return out


def _git_commit(folder: Path) -> str | None:
    if not (folder / ".git").exists():
        return None
    import subprocess

    try:
        res = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return res.stdout.strip() or None if res.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def hardware(device) -> dict[str, Any]:
    import torch

    info: dict[str, Any] = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "cpu_count": os.cpu_count(),
        "torch_device": str(device),
        "torch_threads": torch.get_num_threads(),
        "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
    if "jax" in sys.modules:  # imported by the mjx backend or by --backend auto's GPU check
        try:
            import jax

            info["jax_devices"] = [str(d) for d in jax.devices()]
        except Exception as exc:  # JAX without a usable backend
            info["jax_devices"] = f"unavailable ({type(exc).__name__})"
    else:
        info["jax_devices"] = "not initialised (cpu backend chosen explicitly)"
    return info


# ============================================================================ export
_ACTIVATION_NAMES = {"ELU": "elu", "Tanh": "tanh", "ReLU": "relu"}


def policy_from_model(model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8, meta: dict | None = None):
    """The SB3 PPO policy's deterministic actor as a :class:`quad_envs.benchmark.policy_file.MLPPolicy`."""
    import torch

    from quad_envs.benchmark.policy_file import MLPPolicy, PolicyFileError

    policy = model.policy
    linears, acts = [], set()
    for module in policy.mlp_extractor.policy_net:
        if isinstance(module, torch.nn.Linear):
            linears.append(module)
        else:
            name = _ACTIVATION_NAMES.get(type(module).__name__)
            if name is None or (name == "elu" and getattr(module, "alpha", 1.0) != 1.0):
                raise PolicyFileError(f"cannot export activation {module!r}")
            acts.add(name)
    if len(acts) > 1:
        raise PolicyFileError(f"mixed activations {sorted(acts)} cannot be exported")
    linears.append(policy.action_net)
    weights = [m.weight.detach().cpu().double().numpy() for m in linears]
    biases = [m.bias.detach().cpu().double().numpy() for m in linears]
    mean = var = None
    if obs_rms is not None:
        mean, var = obs_rms.mean, obs_rms.var
    return MLPPolicy(weights, biases, acts.pop() if acts else "elu", mean, var, obs_clip=clip_obs,
                     obs_epsilon=epsilon, meta=meta)


def _normalisation_of(vecnorm) -> tuple[Any, float, float]:
    """(obs_rms or None, clip_obs, epsilon) of a VecNormalize."""
    if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
        return None, 10.0, 1e-8
    return vecnorm.obs_rms, float(vecnorm.clip_obs), float(vecnorm.epsilon)


def export_meta(model, opts: dict | None, run_id: str | None, checkpoint: str | None) -> dict:
    import stable_baselines3

    from quad_envs.task.tracking import obs_size

    opts = opts or {}
    n_obs = int(model.observation_space.shape[0])
    previous = bool(opts.get("observe_previous_target", False))
    n_targets = (n_obs - 10 - (3 if previous else 0)) // 3
    if n_targets < 1 or obs_size(n_targets, previous) != n_obs:
        n_targets = None
    env = {
        "action_mode": opts.get("action_mode"),
        "n_targets": n_targets,
        "observe_previous_target": previous,
        "reward_variant": opts.get("reward_variant"),
        "trajectories": opts.get("trajectory_names"),
        "trajectory_spec": opts.get("trajectories"),
        "reset_noise": opts.get("reset_noise"),
        "backend": opts.get("backend"),
    }
    source = {
        "algorithm": f"PPO (stable-baselines3 {stable_baselines3.__version__})",
        "num_timesteps": int(model.num_timesteps),
        "run_id": run_id,
        "checkpoint": checkpoint,
        "preset": opts.get("preset"),
        "seed": opts.get("seed"),
        "exported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    return {"env": env, "source": source}


def export_checkpoint(checkpoint: Path, out: Path | None = None, vecnormalize: Path | None = None) -> Path:
    """Write the weights-only policy of an SB3 checkpoint; returns the file written."""
    from stable_baselines3 import PPO

    checkpoint = Path(checkpoint)
    zip_path = checkpoint / CHECKPOINT if checkpoint.is_dir() else checkpoint
    folder = zip_path.parent
    vn_path = Path(vecnormalize) if vecnormalize is not None else folder / VECNORMALIZE
    model = PPO.load(zip_path, device="cpu")
    vecnorm = None
    if vn_path.is_file():
        with open(vn_path, "rb") as f:
            vecnorm = pickle.load(f)  # SB3's own format; the exported file needs no pickle
    else:
        warnings.warn(f"{vn_path} not found: exporting without observation normalisation", stacklevel=2)
    opts = None
    if (folder / RUN_INFO).is_file():
        try:
            opts = _read_json(folder / RUN_INFO).get("options")
        except (OSError, ValueError):
            opts = None
    meta = export_meta(model, opts, folder.resolve().name, str(zip_path))
    policy = policy_from_model(model, *_normalisation_of(vecnorm), meta=meta)
    return policy.save(out if out is not None else folder / POLICY)


# ============================================================================ training
class Session:
    """One invocation of training: paths, options, timings, checkpoint writer."""

    def __init__(self, opts: dict, out: Path, resume: bool, t_invocation: float):
        self.opts = opts
        self.out = out
        self.resume = resume
        self.t_invocation = t_invocation
        self.signal_received: str | None = None
        self.progress_bar = False
        self.base_env = None
        self.venv = None  # VecNormalize
        self.timer = None
        self.monitor = None
        self.kl = None
        self.start_steps = 0
        self.prior_wall_s = 0.0
        self.next_checkpoint = opts["checkpoint_every"]
        self.run: dict = {}
        self.segment: dict = {}
        self.t_learn0 = None

    # ---- bookkeeping
    def elapsed(self) -> float:
        return time.perf_counter() - self.t_invocation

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
            split["env_steps_per_s_inside_step"] = round(
                (t.n_steps - 1) * self.opts["num_envs"] / max(t.step_s, 1e-9), 1)
        return split

    def progress(self, model, status: str) -> dict:
        split = self.time_split(model)
        return {
            "status": status,
            "num_timesteps": int(model.num_timesteps),
            "total_steps_target": self.opts["total_steps"],
            "wall_time_s": round(self.prior_wall_s + split["wall_s"], 3),
            "steps_per_s": split["steps_per_s"],
            "time_split": split,
            "learning_rate": float(model.lr_schedule(1.0)),
        }

    def write_run(self, model, status: str) -> None:
        """run.json: the latest progress at the top, each invocation's own under ``segments``."""
        progress = self.progress(model, status)
        self.segment.update(progress, updated_at=_now())
        self.run.update(status=status, total_steps=progress["num_timesteps"], wall_time_s=progress["wall_time_s"],
                        steps_per_s=progress["steps_per_s"], time_split=progress["time_split"])
        write_json(self.out / RUN_INFO, self.run)

    def checkpoint(self, model, final: bool, status: str = "running") -> None:
        """Model, then statistics, then checkpoint.json, each written atomically."""
        out = self.out
        _atomic_write(out / CHECKPOINT, lambda f: model.save(f))
        _atomic_write(out / VECNORMALIZE, lambda f: pickle.dump(self.venv, f))
        info = {
            "num_timesteps": int(model.num_timesteps),
            "wall_time_s": round(self.prior_wall_s + self.elapsed(), 3),
            "segment": self.segment.get("index", 0),
            "learning_rate": float(model.lr_schedule(1.0)),
            "final": final,
            "saved_at": _now(),
            "files": [CHECKPOINT, VECNORMALIZE],
        }
        write_json(out / CHECKPOINT_INFO, info)
        every = self.opts["checkpoint_every"]
        self.next_checkpoint = (int(model.num_timesteps) // every + 1) * every
        self.write_run(model, status)

    def print_status(self, model, last: dict) -> None:
        import numpy as np

        steps = int(model.num_timesteps)
        rew = [e["r"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        err = last.get("tracking_error")
        parts = [f"{steps:,}/{self.opts['total_steps']:,} steps",
                 f"{(steps - self.start_steps) / max(self.elapsed(), 1e-9):,.0f} steps/s"]
        if rew:
            parts.append(f"ep_rew_mean {np.mean(rew):.1f}")
        if err is not None:
            parts.append(f"tracking_error {100 * err:.1f} cm")
        print(f"[{PROG}] " + " | ".join(parts), flush=True)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def resolve_device(requested: str, backend: str) -> str:
    import torch

    if requested == "auto":
        return "cuda" if backend == "mjx" and torch.cuda.is_available() else "cpu"
    return requested


def _progress_bar_usable() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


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


def build_model(opts: dict, venv, device: str, seed: int):
    import torch
    from stable_baselines3 import PPO

    acts = {"elu": torch.nn.ELU, "tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
    n_samples = opts["num_envs"] * opts["n_steps"]
    batch_size = max(1, n_samples // opts["mini_batches"])
    return PPO(
        "MlpPolicy",
        venv,
        learning_rate=opts["learning_rate"],
        n_steps=opts["n_steps"],
        batch_size=batch_size,
        n_epochs=opts["n_epochs"],
        gamma=opts["gamma"],
        gae_lambda=opts["gae_lambda"],
        clip_range=opts["clip_range"],
        clip_range_vf=opts["clip_range_vf"] or None,
        ent_coef=opts["ent_coef"],
        vf_coef=opts["vf_coef"],
        max_grad_norm=opts["max_grad_norm"],
        target_kl=opts.get("target_kl"),
        policy_kwargs=dict(
            net_arch=dict(pi=list(opts["net_arch"]), vf=list(opts["net_arch"])),
            activation_fn=acts[opts["activation"]],
        ),
        seed=seed,
        device=device,
        verbose=0,
    )


def run_training(opts: dict, out: Path, resume: bool, t_invocation: float | None = None,
                 command: Sequence[str] | None = None) -> dict:
    """Train (or continue) the run in ``out``; returns the final run.json content."""
    t_invocation = time.perf_counter() if t_invocation is None else t_invocation
    if opts["backend"] == "mjx":
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    warnings.filterwarnings("ignore", message="You are trying to run PPO on the GPU")
    out.mkdir(parents=True, exist_ok=True)
    s = Session(opts, out, resume, t_invocation)
    device = resolve_device(opts["device"], opts["backend"])
    torch.set_num_threads(opts.get("torch_threads") or max(1, min(4, (os.cpu_count() or 1) // 2)))

    if resume:
        s.run = _read_json(out / RUN_INFO)
        ckpt = _read_json(out / CHECKPOINT_INFO)
        s.start_steps = int(ckpt["num_timesteps"])
        s.prior_wall_s = float(ckpt.get("wall_time_s", 0.0))
        seed = int(opts["seed"]) + s.start_steps  # fresh episodes, reproducible from the checkpoint
        s.run["options"] = opts
    else:
        seed = int(opts["seed"])
        s.run = {
            "run_id": out.resolve().name,
            "created_at": _now(),
            "options": opts,
            "segments": [],
        }
    s.segment = {"index": len(s.run["segments"]), "started_at": _now(),
                 "command": list(command) if command is not None else sys.argv, "resume": resume,
                 "start_steps": s.start_steps, "env_seed": seed, "torch_device": device}
    s.run["segments"].append(s.segment)
    s.run["seeds"] = {"seed": opts["seed"], "env_seeds": [g["env_seed"] for g in s.run["segments"]],
                      "note": "env i of a segment is seeded env_seed + i; a resumed segment uses seed + its start step"}
    s.run["versions"] = versions()

    s.base_env = build_vec_env(opts, seed)
    s.timer = make_step_timer(s.base_env)
    if resume:
        s.venv = VecNormalize.load(str(out / VECNORMALIZE), s.timer)
        s.venv.training = True
        model = PPO.load(out / CHECKPOINT, env=s.venv, device=device)
        model.set_random_seed(seed)
        if opts["lr_schedule"] == "kl_adaptive" and "learning_rate" in ckpt:
            from stable_baselines3.common.utils import ConstantSchedule

            model.learning_rate = float(ckpt["learning_rate"])
            model.lr_schedule = ConstantSchedule(model.learning_rate)
    else:
        s.venv = VecNormalize(s.timer, norm_obs=opts["norm_obs"], norm_reward=opts["norm_reward"],
                              clip_obs=opts["clip_obs"], gamma=opts["gamma"])
        model = build_model(opts, s.venv, device, seed)
        if opts.get("init_policy"):
            from quad_envs.benchmark.policy_file import load_policy

            load_init_policy(model, s.venv, load_policy(opts["init_policy"]), opts.get("init_log_std"),
                             opts.get("init_obs_count") or DEFAULT_INIT_OBS_COUNT)
            print(f"[{PROG}] actor initialised from {opts['init_policy']} (log std {opts.get('init_log_std')})",
                  flush=True)
        elif opts.get("init_log_std") is not None:
            import torch

            with torch.no_grad():
                model.policy.log_std.fill_(float(opts["init_log_std"]))
    s.run["hardware"] = hardware(model.device)
    model.set_logger(make_logger(out, s.segment["index"], opts["tensorboard"]))
    s.next_checkpoint = (s.start_steps // opts["checkpoint_every"] + 1) * opts["checkpoint_every"]

    progress_bar = opts.get("progress_bar")
    if progress_bar is None:
        progress_bar = sys.stdout.isatty()
    if progress_bar and not _progress_bar_usable():
        print(f"{PROG}: warning: the progress bar needs tqdm and rich; continuing without", file=sys.stderr)
        progress_bar = False
    s.progress_bar = progress_bar

    s.monitor = make_monitor_callback(s)
    callbacks = [s.monitor]
    if opts["lr_schedule"] == "kl_adaptive":  # first, so that a checkpoint holds the adapted rate
        s.kl = make_kl_callback(opts["kl_threshold"])
        callbacks.insert(0, s.kl)
    if opts.get("critic_warmup_steps"):
        callbacks.insert(0, make_critic_warmup_callback(opts["critic_warmup_steps"]))
    from stable_baselines3.common.callbacks import CallbackList

    def on_signal(signum, _frame):
        s.signal_received = signal.Signals(signum).name
        signal.signal(signum, signal.SIG_DFL)  # a second one ends the process at once

    import threading

    old_handlers = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread
        old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    s.run["status"] = "starting"
    write_json(out / RUN_INFO, s.run)
    print(f"[{PROG}] {'resuming' if resume else 'training'} in {out} | backend {opts['backend']}, "
          f"{opts['num_envs']} envs, torch {device} | {s.start_steps:,} -> {opts['total_steps']:,} steps", flush=True)

    status = "finished"
    try:
        remaining = int(opts["total_steps"]) - int(model.num_timesteps)
        s.t_learn0 = time.perf_counter()
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resume,
                        progress_bar=progress_bar, tb_log_name="ppo")
        if s.monitor.stop_reason == "time_budget":
            status = "stopped: time budget"
        elif s.monitor.stop_reason:
            status = f"stopped: {s.monitor.stop_reason}"
        t0 = time.perf_counter()
        s.checkpoint(model, final=True, status=status)
        meta = export_meta(model, opts, s.run["run_id"], str(out / CHECKPOINT))
        policy_from_model(model, *_normalisation_of(s.venv), meta=meta).save(out / POLICY)
        s.monitor.checkpoint_s += time.perf_counter() - t0
        s.write_run(model, status)
    finally:
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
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

    print(f"[{PROG}] {status}: {int(model.num_timesteps):,} steps in all, {t['steps']:,} in {t['wall_s']:.1f} s "
          f"-> {t['steps_per_s'] or 0:,.0f} steps/s end to end ({t['steady_steps_per_s'] or 0:,.0f} excluding setup, "
          f"first step and checkpoints)", flush=True)
    print(f"[{PROG}] time: " + ", ".join([
        part("setup", "setup_s"), part("env.step", "env_step_s"), part("policy inference", "policy_inference_s"),
        part("PPO updates", "learner_update_s"), part("checkpoints+export", "checkpoint_s")]), flush=True)
    print(f"[{PROG}] wrote {s.out / CHECKPOINT}, {s.out / POLICY}, {s.out / RUN_INFO}", flush=True)


# ============================================================================ entry point
def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    t_invocation = time.perf_counter()
    if argv and argv[0] == "export":
        parser = build_export_parser()
        args = parser.parse_args(argv[1:])
        zip_path = args.checkpoint / CHECKPOINT if args.checkpoint.is_dir() else args.checkpoint
        if not zip_path.is_file():
            parser.error(f"checkpoint not found: {zip_path}")
        if args.vecnormalize is not None and not args.vecnormalize.is_file():
            parser.error(f"--vecnormalize: file not found: {args.vecnormalize}")
        if args.out is not None and args.out.suffix != ".npz":
            parser.error(f"--out must end in .npz, got {args.out}")
        path = export_checkpoint(zip_path, args.out, args.vecnormalize)
        print(f"[{PROG}] wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
        return 0
    if argv and argv[0] == "imitate":
        return run_imitate(argv[1:])
    if argv and argv[0] == "train":
        argv = argv[1:]
    parser = build_train_parser()
    args = parser.parse_args(argv)
    opts, out = resolve_options(args, parser)
    run = run_training(opts, out, args.resume, t_invocation, command=[PROG, *argv])
    if run["status"].startswith("stopped: signal "):  # checkpointed, but report the interruption
        return 128 + signal.Signals[run["status"].rsplit(" ", 1)[1]].value
    return 0


if __name__ == "__main__":
    sys.exit(main())

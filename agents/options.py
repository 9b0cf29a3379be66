"""The options of ``quadtrack-train``: one frozen dataclass, the single source of every default.

CleanRL-style: each field of :class:`TrainOptions` has a docstring under it; the command line
(:func:`build_train_parser`) is generated from the fields, their docstrings (the help text) and
their ``metadata`` (the parse-time check, choices, group). A field's default is appended to its
help from the field itself, and the presets are the field values that :data:`PRESETS` names.

Fields whose default is ``None`` are resolved when a run starts (see their docstrings and
:func:`quad_envs.agents.train.resolve_options`); the resolved options are what run.json records.
Both learners read the resolved ``TrainOptions`` itself (no copy of its fields), and
:meth:`TrainOptions.env_kwargs` is the one map from options to env keywords.

Why the field defaults are Table I (``--preset reference``) and not the recipe that
``quadtrack-train`` runs: a field added later must default to "off" (the behaviour before it
existed), so that :meth:`TrainOptions.from_record` reads an older run.json as it ran; the recipe
is the named set of changes :data:`PRESETS` holds. Why not tyro: the presets and ``--resume``
need to know which options were given (argparse's ``SUPPRESS`` defaults give exactly that), and
every parse error must be one line (``OneLineParser``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Mapping, Sequence

from quad_envs._cli import OneLineParser
from quad_envs.agents.option_types import (dr_ranges, finite_float, layer_sizes, nonneg_float, nonneg_int,
                                           positive_float, positive_int, probability, reward_scales,
                                           run_span, share_before_end, speed_range_text, unit_float, vehicle_spec)
from quad_envs.agents.schedules import TrainingSchedules
from quad_envs.benchmark.policy_file import ACTIVATIONS, OBS_CLIP
from quad_envs.task.config import CONFIG_SHORTCUTS, TaskConfig
from quad_envs.task.randomization import DR_PRESETS

PROG = "quadtrack-train"
DEFAULT_PRESET = "recipe"
"""The preset a quadtrack-train run takes when ``--preset`` is not given. The field defaults
(``TrainOptions()``) are the report's Table I, which is ``--preset reference``."""


DEFAULT_TIMED_SPEEDS = (0.5, 4.0)
"""m/s: the timed reference's speed range in training (``--timed-speeds``)."""


def _opt(default, group: str, *, type: Callable | None = None, choices: Sequence | None = None,
         metavar: str | None = None, flag: str = "optional", cli: bool = True, invocation: bool = False,
         default_text: str | None = None):
    """A field with its command-line description (``flag``: optional / bool / store_true)."""
    meta = dict(group=group, type=type, choices=tuple(choices) if choices else None, metavar=metavar,
                flag=flag, cli=cli, invocation=invocation, default_text=default_text)
    return field(default=default, metadata=meta)


PPO = "PPO (each overrides the preset)"  # a group of options
LEARNERS = ("sb3", "jax")
LR_SCHEDULES = ("constant", "kl_adaptive", "linear")
BACKENDS = ("auto", "mjx", "cpu")
MJX_DEFAULT_ENVS = 1000
CPU_MAX_DEFAULT_ENVS = 8
REFERENCE_N_STEPS = 16  # report Table I's rollout length per env
CPU_ROLLOUT_SAMPLES = 2048  # cpu backend default: n_steps = max(16, 2048 // num_envs)
DEFAULT_INIT_LOG_STD = -1.6  # std 0.2 of the actions around a warm-started actor's mean
DEFAULT_INIT_OBS_COUNT = 1e9  # VecNormalize count given to a warm start's statistics


@dataclass(frozen=True)
class TrainOptions(TrainingSchedules):
    """Every option of a training run. The defaults are the reference (report Table I) on 1000
    MJX envs; ``--preset reference_script`` changes the fields in :data:`PRESETS`."""

    # ---------------------------------------------------------------- learner
    learner: str = _opt("sb3", "learner", choices=LEARNERS)
    """PPO implementation: sb3 (Stable-Baselines3, torch) or jax (quad_envs.agents.jax_learner, on the MJX batch)"""

    # ---------------------------------------------------------------- environment
    backend: str = _opt("auto", "environment", choices=BACKENDS)
    """mjx: one batched MJX env (JAX); cpu: MuJoCo envs in subprocesses; auto: mjx, on the GPU when JAX sees
    one, else on the CPU (measured ~10x faster end to end than the cpu backend on a 2-core machine); cpu only
    if JAX is unusable"""
    num_envs: int | None = _opt(None, "environment", type=positive_int, metavar="N",
                                default_text=f"{MJX_DEFAULT_ENVS} on mjx, the CPU count capped at "
                                f"{CPU_MAX_DEFAULT_ENVS} on cpu")
    """parallel envs"""
    trajectories: str = _opt("train", "environment", metavar="SPEC")
    """trajectory pool drawn from at each reset: a name, a tag (train, common, held_out, all, a family),
    comma-separated names, procedural (a new random path at every reset) or a mix joined by + such as
    train+procedural (half the resets procedural) (train: one universal policy)"""
    vehicle: str = _opt("crazyflie", "environment", type=vehicle_spec, metavar="NAME|MJCF")
    """the quadrotor trained on: crazyflie (the Crazyflie 2.x of the reference), hummingbird (AscTec Hummingbird,
    RotorS / OmniDrones parameters), racer (Agilicious-class racer, thrust-to-weight 4.6), or the path of your own
    MJCF in the convention of docs/env.md; the policy file records it and quadtrack-bench flies it only on that
    vehicle"""
    reward_variant: str = _opt("report", "environment", choices=("report", "reference_code", "shaped"))
    """reward of the report (eqs. 3-7), of the reference code, or QuadTrack's shaped one"""
    action_mode: str = _opt("ctbr", "environment", choices=("ctbr", "rotor_thrust", "body_torque"))
    """policy output: collective thrust and body rates, rotor thrusts, or body torque"""
    reset_noise: float = _opt(0.0, "environment", type=nonneg_float, metavar="M")
    """uniform start perturbation (m, and proportional velocity/attitude noise); 0 is the reference start"""
    random_start: float = _opt(0.0, "environment", type=probability, metavar="P")
    """probability that an episode starts at a random waypoint of its path, flying towards the next one at up to
    --random-start-speed (training only; the benchmark starts at point 0 at rest)"""
    random_start_speed: float = _opt(1.0, "environment", type=nonneg_float, metavar="M/S")
    """largest speed of a random start (m/s)"""
    stall_steps: int = _opt(0, "environment", type=nonneg_int, metavar="N")
    """end an episode as failed (paying the crash term) when no waypoint was reached for N steps (training only;
    0: never)"""
    capture_radius: float = _opt(TaskConfig.capture_radius, "environment", type=positive_float, metavar="M")
    """distance at which a waypoint counts as reached in training (m); the benchmark always uses the task's
    0.05 m, so a smaller one trains the policy to pass closer to each waypoint than it is judged by"""
    timed_fraction: float = _opt(0.0, "environment", type=probability, metavar="F")
    """share of the training envs that fly the timed reference (the target moving along the path, see
    docs/env.md) at a speed drawn per episode from --timed-speeds, the others the waypoints; F > 0 adds
    the reference-mode entry to the observation (JAX learner only)"""
    timed_speeds: tuple[float, float] = _opt(DEFAULT_TIMED_SPEEDS, "environment", type=speed_range_text, metavar="LO,HI")
    """range of the timed reference's speed in training (m/s), with --timed-fraction"""
    observe_previous_target: bool = _opt(False, "environment", flag="bool")
    """append previous target - position to the observation (22 numbers instead of the reference's 19; the
    start of the segment the tracking error is measured from)"""
    observe_error_integral: bool = _opt(False, "environment", flag="bool")
    """append the error vector low-passed over 0.5 s (3 numbers: an integral action against a constant
    force such as wind; see docs/env.md)"""
    observe_previous_action: bool = _opt(False, "environment", flag="bool")
    """append the policy's previous action (4 numbers, clipped; zeros at reset) to the observation: what it
    commanded before motor lag and action delay show it in the state"""
    observe_feed_forward: bool = _opt(False, "environment", flag="bool")
    """append the timed reference's velocity and acceleration (6 numbers, zeros on waypoints) to the
    observation: the feed-forward a tracking controller adds (with --timed-fraction)"""
    observe_schedule_past_end: bool = _opt(False, "environment", flag="bool")
    """the observed timed schedule points go on along the last segment past the last waypoint instead of
    stopping there (with --timed-fraction; the error and completion are unchanged)"""
    end_on_completion: bool = _opt(False, "environment", flag="bool")
    """end an episode when its last waypoint is reached instead of hovering there until the step limit (the
    reference holds the final point)"""

    domain_randomization: str | None = _opt(None, "environment", type=dr_ranges, metavar="{" + ",".join([*DR_PRESETS, "off"]) + "}[,FIELD=LO:HI]",
                                            default_text="off")
    """per-episode draws of mass, inertia, thrust, drag, motor lag, action delay, observation noise, wind and a
    push (train: the training ranges; eval: the wider evaluation ones; off: none; see docs/env.md); a set
    with some fields changed: train,wind_force=0:0.06 (FIELD=LO:HI, or one number for the noise stds)"""
    dr_curriculum: str | None = _opt(None, "environment", type=dr_ranges, metavar="{" + ",".join(DR_PRESETS) + "}[,FIELD=LO:HI]",
                                     default_text="none")
    """a DR curriculum's end: the ranges move linearly from --domain-randomization's (nominal when off) to these
    over --dr-curriculum-span of the run, observation noise too, e.g. eval (JAX learner only)"""
    dr_curriculum_span: tuple[float, float] = _opt((0.0, 1.0), "environment", type=run_span, metavar="START,END")
    """shares of the run (by steps or by the time budget, as --lr-schedule linear) at which the curriculum
    leaves the start ranges and reaches the end ones"""
    reward_scales: tuple[tuple[str, float], ...] | None = _opt(None, "environment", type=reward_scales, metavar="TERM=W,...",
                                                                default_text="the variant's own weights")
    """weights of some of the reward variant's terms, e.g. proximity=0,crash=-50 (the other terms keep the
    variant's defaults; an unknown term is refused); timed.TERM weights a term of the timed reference
    (proximity, on_schedule, schedule_error, crash; with --timed-fraction), e.g. timed.schedule_error=-10"""

    # ---------------------------------------------------------------- warm start
    init_policy: str | None = _opt(None, "warm start", type=str, metavar="PATH.npz", default_text="none, a fresh actor")
    """start PPO's actor from this weights-only policy file (a policy to fine-tune, e.g. on wider DR ranges,
    or a clone from `imitate`; never unpickled): its layers and observation statistics are copied in, the
    critic starts fresh; architecture and observation size must match the run's (either learner)"""
    init_log_std: float | None = _opt(None, "warm start", type=finite_float, metavar="X",
                                      default_text=f"{DEFAULT_INIT_LOG_STD}, std 0.2, with --init-policy; else the preset's "
                                      "(recipe -0.7), SB3's 0 without one")
    """initial log std of PPO's Gaussian actions"""
    init_obs_count: float | None = _opt(None, "warm start", type=positive_float, metavar="N",
                                        default_text=f"{DEFAULT_INIT_OBS_COUNT:g} with --init-policy")
    """sample count credited to the file's observation statistics: the running mean/var then drift by about
    steps / (N + steps); drifted statistics change what the cloned actor computes, so the default keeps them
    practically fixed"""
    critic_warmup_steps: int = _opt(0, "warm start", type=nonneg_int, metavar="N")
    """keep the actor (and its log std) frozen for the PPO updates of the first N env steps, so the value
    function fits before the policy moves (either learner)"""

    # ---------------------------------------------------------------- PPO
    preset: str = _opt("reference", PPO, choices=("reference", "reference_script", "recipe"),
                       default_text=DEFAULT_PRESET)
    """recipe (what quadtrack-train runs without options): QuadTrack's from-scratch recipe with the JAX learner;
    reference: report Table I with SB3 (the field defaults); reference_script: the training script's variants
    (gamma 0.975, lr 1e-3 KL-adaptive, ent_coef 0.05)"""
    n_steps: int | None = _opt(None, PPO, type=positive_int, metavar="N",
                               default_text=f"{REFERENCE_N_STEPS} on mjx; max({REFERENCE_N_STEPS}, "
                               f"{CPU_ROLLOUT_SAMPLES} // num_envs) on cpu")
    """rollout length per env"""
    gamma: float = _opt(0.98, PPO, type=unit_float)
    """discount"""
    gae_lambda: float = _opt(0.95, PPO, type=unit_float)
    """GAE lambda"""
    learning_rate: float = _opt(3e-4, PPO, type=positive_float, metavar="LR")
    """Adam learning rate"""
    lr_schedule: str = _opt("constant", PPO, choices=LR_SCHEDULES)
    """constant; kl_adaptive: skrl-style, after each update; linear: from --learning-rate down to
    --lr-final at the end of the run (--total-steps or --time-budget, whichever comes first)"""
    lr_decay_start: float = _opt(0.0, PPO, type=share_before_end, metavar="SHARE")
    """linear: the share of the run flown at --learning-rate before the decay starts"""
    lr_final: float = _opt(0.0, PPO, type=probability, metavar="SHARE")
    """linear: the rate at the end of the run, as a share of --learning-rate"""
    kl_threshold: float = _opt(0.016, PPO, type=positive_float)
    """KL-adaptive target: lr / 1.5 above 2x, lr x 1.5 below 1/2 of it"""
    ent_coef: float = _opt(0.01, PPO, type=nonneg_float)
    """entropy coefficient"""
    vf_coef: float = _opt(0.5, PPO, type=positive_float)
    """value-loss coefficient"""
    clip_range: float = _opt(0.2, PPO, type=positive_float)
    """policy ratio clip"""
    clip_range_vf: float = _opt(0.2, PPO, type=nonneg_float)
    """value clip around the old value, in normalised-reward units; 0 disables"""
    n_epochs: int = _opt(8, PPO, type=positive_int)
    """epochs per update"""
    mini_batches: int = _opt(8, PPO, type=positive_int)
    """mini-batches per epoch: batch_size = num_envs * n_steps / this"""
    max_grad_norm: float = _opt(1.0, PPO, type=positive_float)
    """gradient-norm clip"""
    target_kl: float | None = _opt(None, PPO, type=positive_float, metavar="KL",
                                   default_text="none, as the reference")
    """early stop: end an update's epochs once its approx_kl exceeds 1.5 x KL; a guard for fine-tuning a
    warm-started actor"""
    net_arch: tuple[int, ...] = _opt((128, 256, 128), PPO, type=layer_sizes,
                                     metavar="W,W,...")
    """hidden widths of the policy and of the (separate) value MLP"""
    activation: str = _opt("elu", PPO, choices=tuple(ACTIVATIONS))
    """hidden activation"""
    norm_obs: bool = _opt(True, PPO, flag="bool")
    """running observation normalisation (VecNormalize)"""
    norm_reward: bool = _opt(True, PPO, flag="bool")
    """running reward normalisation, standing in for skrl's value normalisation"""
    clip_obs: float = _opt(OBS_CLIP, PPO, type=positive_float)
    """clip of normalised observations"""

    # ---------------------------------------------------------------- JAX learner
    physics: str = _opt("mjx", "JAX learner", choices=("mjx", "rigid_body"))
    """env physics of the JAX learner's batch: mjx.step, or the hand-written rigid-body step of the same
    dynamics (quad_envs.task.rigid_body; tested against mj_step, several times faster on the CPU)"""
    mjx_impl: str = _opt("jax", "environment", choices=("jax", "warp"))  # quad_envs.runtimes.mjx_env.MJX_IMPLS
    """MJX's implementation of mj_step in the MJX batch (with --physics mjx, either learner): its JAX one, or
    MuJoCo Warp through MJX (pip install '.[warp]'; a CUDA GPU, or the CPU for tests)"""
    shared_trunk: bool = _opt(False, "JAX learner", flag="bool")
    """one trunk (net_arch) for policy and value, with two linear heads, as the reference's skrl model"""
    privileged_critic: bool = _opt(False, "JAX learner", flag="bool")
    """asymmetric actor-critic: the critic also sees the episode's DR draw and the hidden actuator state
    (motor thrusts, queued actions); the actor, and so the policy file, is unchanged. Needs domain randomisation"""
    action_std_final: float | None = _opt(None, "JAX learner", type=unit_float, metavar="STD",
                                          default_text="none, the learned std")
    """anneal the action noise: from --lr-decay-start's share of the run, cap the std of the Gaussian actions
    at a value falling log-linearly from the initial std (--init-log-std) to STD at the end (by steps or by the
    time budget, as the LR); a learned std below the cap is kept"""
    action_std_max: float | None = _opt(None, "JAX learner", type=unit_float, metavar="STD",
                                        default_text="none, the learned std")
    """a constant cap on the std of the Gaussian actions for the whole run (with --action-std-final, the lower
    of the two caps holds); a learned std below it is kept. Against a std that grows under a constant LR:
    the env clips actions to [-1, 1], so a large std costs the learner little while the benchmark flies the mean"""
    smooth_temporal: float = _opt(0.0, "JAX learner", type=nonneg_float, metavar="W")
    """CAPS temporal smoothness (Mysore et al. 2021): W x |mean(s_t+1) - mean(s_t)|^2 of the actor's mean actions
    over consecutive steps of an episode, added to the PPO loss; against a chattering policy"""
    smooth_spatial: float = _opt(0.0, "JAX learner", type=nonneg_float, metavar="W")
    """CAPS spatial smoothness: W x |mean(s + noise) - mean(s)|^2, the noise normal with std 0.05 in
    normalised observation units (ppo_jax.SMOOTH_SPATIAL_STD), added to the PPO loss"""
    value_norm: bool = _opt(False, "JAX learner", flag="bool")
    """running standardiser for value targets (skrl's value preprocessor)"""
    devices: int | None = _opt(None, "JAX learner", type=positive_int, metavar="N", default_text="all local devices")
    """JAX devices to shard the env batch and the update over (data-parallel)"""
    log_every: int = _opt(10, "JAX learner", type=positive_int, metavar="K")
    """updates between the transfers of logged scalars to the host"""

    # ---------------------------------------------------------------- run
    seed: int = _opt(0, "run", type=nonneg_int)
    """seed of torch, the policy and env i (seed + i)"""
    total_steps: int = _opt(2_000_000, "run", type=positive_int, metavar="N")
    """stop when this many env steps were trained on in all"""
    time_budget: float | None = _opt(None, "run", type=positive_float, metavar="S", default_text="none")
    """wall-clock seconds for this invocation; stops at the first rollout boundary past it"""
    out: str | None = _opt(None, "run", type=str, metavar="DIR", invocation=True, default_text="runs/<timestamp>")
    """run folder"""
    checkpoint_every: int = _opt(200_000, "run", type=positive_int, metavar="N")
    """env steps between checkpoints"""
    resume: bool = _opt(False, "run", flag="store_true", invocation=True)
    """continue the run in --out from its last checkpoint, with the options of its run.json"""
    resume_previous: bool = _opt(False, "run", flag="store_true", invocation=True)
    """with --resume: continue from the previous (older, intact) checkpoint, which every checkpoint write keeps
    until the new one is complete; for when the latest one is damaged"""
    trust_checkpoint: bool = _opt(False, "run", flag="store_true", invocation=True)
    """allow unpickling checkpoint files whose SHA-256 is not the one this program recorded in the run's
    checkpoint.json (a run folder written before digests were recorded, or files changed since): only for
    files you trust, unpickling can run arbitrary code"""
    device: str = _opt("auto", "run", choices=("auto", "cpu", "cuda"))
    """torch device (auto = cuda with the mjx backend when available, else cpu)"""
    torch_threads: int | None = _opt(None, "run", type=positive_int, metavar="N",
                                     default_text="min(4, CPU count // 2), at least 1")
    """torch CPU threads (tiny MLP updates slow down with more threads on a busy machine)"""
    progress_bar: bool | None = _opt(None, "run", flag="bool", default_text="on when stdout is a terminal")
    """a tqdm progress bar (either learner); without it, a progress line about every 30 s"""
    tensorboard: bool = _opt(True, "run", flag="bool")
    """TensorBoard logs in DIR/tensorboard"""

    # ---------------------------------------------------------------- resolved when a run starts
    trajectory_names: tuple[str, ...] | None = _opt(None, "", cli=False)
    """the trajectories that ``trajectories`` selects, resolved once when the run is created"""

    # ---------------------------------------------------------------- records
    def record(self) -> dict[str, Any]:
        """The run's options as run.json records them (JSON types; no per-invocation flags)."""
        out = {}
        for f in fields(self):
            if f.metadata["invocation"]:
                continue
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def env_kwargs(self) -> dict[str, Any]:
        """The env keywords of these options (:data:`ENV_OPTIONS`), the same for both learners and
        backends: what the env constructors and :func:`quad_envs.task.config.make_config` take."""
        kwargs = {name: getattr(self, name) for name in ENV_OPTIONS}
        kwargs["reward_scales"] = dict(self.reward_scales) if self.reward_scales else None
        return kwargs

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> "TrainOptions":
        """Options from a run.json ``options`` dict, also one written by an older version (fields it
        lacks take their defaults, keys that are no field are ignored)."""
        known = {f.name: f for f in fields(cls) if not f.metadata["invocation"]}
        values = {}
        for key, value in record.items():
            if key in known:
                values[key] = _tuples(value)
        return cls(**values)


def _tuples(value):
    """JSON lists back to the tuples the fields hold, nested ones too (reward_scales' pairs)."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


ENV_OPTIONS = tuple(f.name for f in fields(TrainOptions)
                    if f.name in CONFIG_SHORTCUTS or f.name in ("reward_variant", "reward_scales", "domain_randomization"))
"""The options that are env settings of the same name (the others configure the learner or the run)."""

PRESETS: dict[str, dict[str, Any]] = {
    "reference": {},  # the defaults above are report Table I
    "reference_script": {"gamma": 0.975, "learning_rate": 1e-3, "lr_schedule": "kl_adaptive", "ent_coef": 0.05},
    # QuadTrack's from-scratch recipe (docs/training.md, "The recipe"): the JAX learner, the shaped reward
    # without its hover-paying proximity term and with half the progress again paid near the path, the
    # previous target, the error integral and the previous action observed, episodes ending on completion,
    # half the resets on procedural paths, the training DR ranges with the eval wind, waypoints counted as
    # reached at 3.5 cm, the rate annealed over the last 40%.
    "recipe": {"learner": "jax", "physics": "rigid_body", "num_envs": 1024, "reward_variant": "shaped",
               "trajectories": "train+procedural", "domain_randomization": "train,wind_force=0:0.06",
               "capture_radius": 0.035,
               "reward_scales": (("proximity", 0.0), ("cross_track", -10.0), ("crash", -50.0), ("yaw", -0.5),
                                 ("path_progress", 25.0)),
               "observe_previous_target": True, "observe_error_integral": True, "observe_previous_action": True,
               "end_on_completion": True, "reset_noise": 0.02, "random_start": 0.3, "stall_steps": 200,
               "init_log_std": -0.7, "learning_rate": 1e-3, "lr_schedule": "linear", "lr_decay_start": 0.6,
               "lr_final": 0.1, "ent_coef": 0.0, "gamma": 0.99, "n_epochs": 5, "net_arch": (128, 128),
               "time_budget": 1500.0, "total_steps": 10**9, "checkpoint_every": 2_000_000},
}
"""The fields each ``--preset`` changes from the :class:`TrainOptions` defaults."""

RUN_CONTROL = ("total_steps", "time_budget", "checkpoint_every", "device", "torch_threads", "progress_bar",
               "tensorboard")
"""Options that may change when a run is resumed; all others are taken from run.json."""


def preset_options(name: str = DEFAULT_PRESET, **changes) -> TrainOptions:
    """The defaults with preset ``name`` applied, then ``changes``."""
    return dataclasses.replace(TrainOptions(), **{**PRESETS[name], "preset": name, **changes})


def _field_docs(cls) -> dict[str, str]:
    """The docstring under each field of a dataclass (the help texts), read from its source."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):  # no source shipped: the help shows field names only
        return {f.name: f.name.replace("_", " ") for f in fields(cls)}
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


FIELD_DOCS = _field_docs(TrainOptions)


def _show(value) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    if isinstance(value, int):
        return f"{value:_}" if value >= 10_000 else str(value)
    return str(value)


def field_help(f: dataclasses.Field) -> str:
    """A field's docstring plus its default (and what a preset changes it to)."""
    default = f.metadata["default_text"] or _show(f.default)
    others = [f"{name}{' (the default)' if name == DEFAULT_PRESET else ''}: {_show(changes[f.name])}"
              for name, changes in PRESETS.items() if f.name in changes]
    if not others:
        return f"{FIELD_DOCS[f.name]} (default: {default})"
    return f"{FIELD_DOCS[f.name]} (default: {default} with --preset reference; {'; '.join(others)})"


def add_field_arguments(parser: argparse.ArgumentParser, cls=TrainOptions) -> None:
    """One option per CLI field of ``cls``, in groups; its default is argparse.SUPPRESS, so the
    parsed namespace holds exactly the options given (see :func:`given_options`)."""
    groups: dict[str, Any] = {}
    for f in fields(cls):
        m = f.metadata
        if not m["cli"]:
            continue
        group = groups.get(m["group"]) or groups.setdefault(m["group"], parser.add_argument_group(m["group"]))
        flag = "--" + f.name.replace("_", "-")
        kwargs: dict[str, Any] = dict(dest=f.name, default=argparse.SUPPRESS, help=field_help(f))
        if m["flag"] == "bool":
            kwargs["action"] = argparse.BooleanOptionalAction
        elif m["flag"] == "store_true":
            kwargs["action"] = "store_true"
        else:
            if m["type"] is not None:
                kwargs["type"] = m["type"]
            if m["choices"]:
                kwargs["choices"] = m["choices"]
            if m["metavar"]:
                kwargs["metavar"] = m["metavar"]
        group.add_argument(flag, **kwargs)


def build_train_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=PROG, usage=f"{PROG} [train] [OPTIONS]  (every option: {PROG} --help)",
        description="Train a PPO policy on QuadTrack. Without options: QuadTrack's from-scratch recipe "
        "(--preset recipe: the JAX learner on 1024 envs, 25 min). --preset reference: the report's "
        "Table I hyper-parameters on 1000 MJX envs, with Stable-Baselines3.",
        epilog=f"Export a checkpoint to a weights-only policy: {PROG} export RUN_DIR --out policy.npz "
        f"(see {PROG} export --help). Clone the classical controller as a warm start: {PROG} imitate --out "
        f"bc.npz (see {PROG} imitate --help). Details: docs/training.md.",
    )
    add_field_arguments(p)
    return p


def given_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options given on the command line, by field name."""
    return dict(vars(args))


def options_from_given(given: Mapping[str, Any]) -> TrainOptions:
    """The defaults, the preset given (or the default one), then the options given; not resolved.
    A warm start (``init_policy``) without ``init_log_std`` takes the warm-start default
    (:data:`DEFAULT_INIT_LOG_STD`), not the preset's from-scratch one; an ``lr_schedule`` other than
    linear leaves the preset's linear shape (``lr_decay_start``, ``lr_final``) unless those are given."""
    values = {k: v for k, v in given.items()}
    if values.get("init_policy") is not None and "init_log_std" not in values:
        values["init_log_std"] = None
    if values.get("lr_schedule", "linear") != "linear":
        values.setdefault("lr_decay_start", 0.0)
        values.setdefault("lr_final", 0.0)
    return preset_options(values.pop("preset", DEFAULT_PRESET), **values)


__all__ = ["BACKENDS", "ENV_OPTIONS", "LEARNERS", "PRESETS", "RUN_CONTROL", "TrainOptions", "add_field_arguments",
           "build_train_parser", "given_options", "options_from_given", "preset_options"]

"""Export an SB3 PPO checkpoint to a weights-only policy file (quad_envs.benchmark.policy_file),
or a policy to an ONNX model for deployment outside Python.

    quadtrack-train export RUN_DIR [--out policy.npz]
    quadtrack-train export RUN_DIR_OR_POLICY.npz --format onnx [--out policy.onnx]

The ONNX model (``pip install 'quadtrack[onnx]'``) takes ``obs`` (float32, [batch, obs_size]) and
gives ``action`` (float32, [batch, 4]): the observation normalisation is inside it (computed in
float64, as the policy file does), then the MLP (float32, the weights' precision) and the clip to
[-1, 1]. Its ``metadata_props`` hold the policy file's ``meta`` as JSON under ``quadtrack_meta``
(the vehicle, the observation layout).

A JAX learner's run folder (``jax_checkpoint.npz``, no pickle) is exported by
:func:`quad_envs.agents.jax_learner.export_run`; the rest of this module is the SB3 side.

The checkpoint and its ``vecnormalize.pkl`` are unpickled, so they are loaded only when their
SHA-256 is the one recorded in the run folder's ``checkpoint.json`` when the trainer wrote them
(see quad_envs.agents.run_folder), or with ``--trust-checkpoint``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import io
import pickle
import warnings
from pathlib import Path
from typing import Any, Sequence

from quad_envs._cli import OneLineParser
from quad_envs.agents.nets import activation_name
from quad_envs.agents.options import PROG, TrainOptions
from quad_envs.agents.run_folder import (SB3_CHECKPOINT, JAX_CHECKPOINT, POLICY, RUN_INFO, RunFolderError, read_json, read_verified,
                                         trusted_model_files)
from quad_envs.benchmark.policy_file import OBS_CLIP, OBS_EPSILON
from quad_envs.task.model import DEFAULT_VEHICLE, vehicle_record


def policy_from_model(model, obs_rms=None, clip_obs: float = OBS_CLIP, epsilon: float = OBS_EPSILON,
                      meta: dict | None = None):
    """The SB3 PPO policy's deterministic actor as a :class:`quad_envs.benchmark.policy_file.MLPPolicy`."""
    import torch

    from quad_envs.benchmark.policy_file import MLPPolicy, PolicyFileError

    policy = model.policy
    linears, acts = [], set()
    for module in policy.mlp_extractor.policy_net:
        if isinstance(module, torch.nn.Linear):
            linears.append(module)
        else:
            name = activation_name(module)
            if name is None:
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
    return MLPPolicy(weights, biases, acts.pop() if acts else TrainOptions.activation, mean, var,
                     obs_clip=clip_obs, obs_epsilon=epsilon, meta=meta)


def normalisation_of(vecnorm) -> tuple[Any, float, float]:
    """(obs_rms or None, clip_obs, epsilon) of a VecNormalize."""
    if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
        return None, OBS_CLIP, OBS_EPSILON
    return vecnorm.obs_rms, float(vecnorm.clip_obs), float(vecnorm.epsilon)


def n_targets_of(n_obs: int, observe_previous_target: bool, observe_error_integral: bool = False,
                 observe_previous_action: bool = False, observe_feed_forward: bool = False) -> int | None:
    """The number of future targets an observation of size ``n_obs`` holds, or None if no
    :class:`quad_envs.task.observation.ObsLayout` has that size."""
    from quad_envs.task.observation import ObsLayout

    return next((k for k in range(1, n_obs + 1) if ObsLayout(
        k, observe_previous_target, observe_error_integral=observe_error_integral,
        observe_previous_action=observe_previous_action, observe_feed_forward=observe_feed_forward).size == n_obs),
                None)


def export_meta(model, opts: TrainOptions | None, run_id: str | None, checkpoint: str | None) -> dict:
    import stable_baselines3

    n_obs = int(model.observation_space.shape[0])
    previous = bool(opts.observe_previous_target) if opts else False
    integral = bool(opts.observe_error_integral) if opts else False
    action = bool(opts.observe_previous_action) if opts else False
    feed_forward = bool(opts.observe_feed_forward) if opts else False
    env = {
        "action_mode": opts.action_mode if opts else None,
        "n_targets": n_targets_of(n_obs, previous, integral, action, feed_forward),
        "observe_previous_target": previous,
        "observe_error_integral": integral,
        "observe_previous_action": action,
        "observe_feed_forward": feed_forward,
        "observe_schedule_past_end": bool(opts.observe_schedule_past_end) if opts else False,
        "reward_variant": opts.reward_variant if opts else None,
        "trajectories": list(opts.trajectory_names) if opts and opts.trajectory_names else None,
        "trajectory_spec": opts.trajectories if opts else None,
        "reset_noise": opts.reset_noise if opts else None,
        "domain_randomization": opts.domain_randomization if opts else None,
        "backend": opts.backend if opts else None,
        "vehicle": opts.vehicle if opts else DEFAULT_VEHICLE,
        "vehicle_sha256": vehicle_record(opts.vehicle if opts else DEFAULT_VEHICLE)["sha256"],
    }
    source = {
        "algorithm": f"PPO (stable-baselines3 {stable_baselines3.__version__})",
        "num_timesteps": int(model.num_timesteps),
        "run_id": run_id,
        "checkpoint": checkpoint,
        "preset": opts.preset if opts else None,
        "seed": opts.seed if opts else None,
        "exported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    return {"env": env, "source": source}


ONNX_OPSET = 17
ONNX_META_KEY = "quadtrack_meta"
_ONNX_ACTIVATIONS = {"elu": ("Elu", {"alpha": 1.0}), "tanh": ("Tanh", {}), "relu": ("Relu", {})}


def onnx_model(policy):
    """The :class:`quad_envs.benchmark.policy_file.MLPPolicy` as an ``onnx.ModelProto`` (built with
    onnx.helper; no torch): obs -> normalisation -> MLP -> clip(-1, 1)."""
    import json

    import numpy as np
    from onnx import TensorProto, checker, helper, numpy_helper

    nodes, inits = [], []

    def const(name, value, dtype):
        inits.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    nodes.append(helper.make_node("Cast", ["obs"], ["obs64"], to=TensorProto.DOUBLE))
    h = "obs64"
    if policy.obs_mean is not None:
        std = np.sqrt(policy.obs_var + policy.obs_epsilon)
        nodes += [helper.make_node("Sub", [h, const("obs_mean", policy.obs_mean, np.float64)], ["centred"]),
                  helper.make_node("Div", ["centred", const("obs_std", std, np.float64)], ["scaled"]),
                  helper.make_node("Clip", ["scaled", const("lo", -policy.obs_clip, np.float64),
                                            const("hi", policy.obs_clip, np.float64)], ["normalised"])]
        h = "normalised"
    nodes.append(helper.make_node("Cast", [h], ["x0"], to=TensorProto.FLOAT))
    h = "x0"
    op, attrs = _ONNX_ACTIVATIONS[policy.activation]
    last = len(policy.weights) - 1
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        out = f"z{i}"
        nodes.append(helper.make_node("Gemm", [h, const(f"w{i}", w, np.float32), const(f"b{i}", b, np.float32)],
                                      [out], transB=1))
        if i < last:
            nodes.append(helper.make_node(op, [out], [f"h{i}"], **attrs))
            h = f"h{i}"
        else:
            h = out
    nodes.append(helper.make_node("Clip", [h, const("a_lo", -1.0, np.float32), const("a_hi", 1.0, np.float32)],
                                  ["action"]))
    graph = helper.make_graph(
        nodes, "quadtrack_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", policy.obs_size])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", policy.action_size])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
                              producer_name="quadtrack")
    model.ir_version = 8  # opset 17's minimum: the widest range of runtimes loads it
    helper.set_model_props(model, {ONNX_META_KEY: json.dumps(policy.meta, sort_keys=True)})
    checker.check_model(model)
    return model


def write_onnx(policy, out: Path) -> Path:
    """Write :func:`onnx_model` of ``policy`` atomically to ``out`` (.onnx)."""
    from quad_envs._files import atomic_write

    data = onnx_model(policy).SerializeToString()
    return atomic_write(out, lambda f: f.write(data))


def policy_of_checkpoint(checkpoint: Path, vecnormalize: Path | None = None, trust_checkpoint: bool = False):
    """The :class:`quad_envs.benchmark.policy_file.MLPPolicy` of an SB3 checkpoint (a run folder or
    its checkpoint file). RunFolderError if the files are not the ones the trainer recorded and
    ``trust_checkpoint`` is off; nothing is unpickled then."""
    from stable_baselines3 import PPO

    checkpoint = Path(checkpoint)
    zip_path = checkpoint / SB3_CHECKPOINT if checkpoint.is_dir() else checkpoint
    folder = zip_path.parent
    info, vn_path = trusted_model_files(zip_path, vecnormalize, trust_checkpoint)
    digests = (info or {}).get("sha256") or {}
    model_bytes = read_verified(zip_path, None if trust_checkpoint else digests.get("model"))
    model = PPO.load(io.BytesIO(model_bytes), device="cpu")
    vecnorm = None
    if vn_path.is_file():
        vn_digest = None if trust_checkpoint else digests.get("vecnormalize")
        vecnorm = pickle.loads(read_verified(vn_path, vn_digest))  # SB3's format; the export needs no pickle
    else:
        warnings.warn(f"{vn_path} not found: exporting without observation normalisation", stacklevel=2)
    opts = None
    if (folder / RUN_INFO).is_file():
        try:
            opts = TrainOptions.from_record(read_json(folder / RUN_INFO).get("options") or {})
        except (RunFolderError, TypeError):
            opts = None
    meta = export_meta(model, opts, folder.resolve().name, str(zip_path))
    return policy_from_model(model, *normalisation_of(vecnorm), meta=meta)


def export_checkpoint(checkpoint: Path, out: Path | None = None, vecnormalize: Path | None = None,
                      trust_checkpoint: bool = False) -> Path:
    """Write the weights-only policy of an SB3 checkpoint (see :func:`policy_of_checkpoint`);
    returns the file written (default: policy.npz beside the checkpoint)."""
    checkpoint = Path(checkpoint)
    folder = (checkpoint if checkpoint.is_dir() else checkpoint.parent)
    policy = policy_of_checkpoint(checkpoint, vecnormalize, trust_checkpoint)
    return policy.save(out if out is not None else folder / POLICY)


def build_export_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=f"{PROG} export",
        description="Convert a run folder's checkpoint (SB3: checkpoint.zip + vecnormalize.pkl; JAX: "
        "jax_checkpoint.npz) to a weights-only policy file "
        "(quad_envs.benchmark.policy_file format, loads without pickle). Only files whose SHA-256 the trainer "
        "recorded in the run folder's checkpoint.json are unpickled, unless --trust-checkpoint.",
    )
    p.add_argument("checkpoint", type=Path, metavar="CHECKPOINT",
                   help="a run folder (of either learner) or its checkpoint.zip (or checkpoint.prev.zip); with --format onnx "
                        "also a "
                        ".npz policy file (a JAX run's policy.npz, a shipped policy)")
    p.add_argument("--format", choices=("npz", "onnx"), default="npz",
                   help="npz: the weights-only policy file; onnx: an ONNX model with the observation normalisation "
                        "inside (needs pip install 'quadtrack[onnx]') (default: npz)")
    p.add_argument("--out", type=Path, default=None,
                   help="file to write, .npz or .onnx (default: policy.npz / policy.onnx beside the checkpoint)")
    p.add_argument("--vecnormalize", type=Path, default=None,
                   help="VecNormalize statistics (default: vecnormalize.pkl beside the checkpoint)")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="unpickle the checkpoint even if it is not one this program recorded in a run folder "
                   "(unpickling can run arbitrary code: only for files you trust)")
    return p


def _run_onnx_export(args, parser) -> int:
    from quad_envs.benchmark.policy_file import PolicyFileError, load_policy

    try:
        import onnx  # noqa: F401
    except ImportError:
        parser.error("--format onnx needs the onnx package: pip install 'quadtrack[onnx]'")
    if args.out is not None and args.out.suffix != ".onnx":
        parser.error(f"--out must end in .onnx with --format onnx, got {args.out}")
    source = args.checkpoint
    folder = source if source.is_dir() else source.parent
    try:
        if source.suffix == ".npz" or (source.is_dir() and not (source / SB3_CHECKPOINT).is_file()
                                       and (source / POLICY).is_file()):
            path = source / POLICY if source.is_dir() else source
            if not path.is_file():
                parser.error(f"policy file not found: {path}")
            policy = load_policy(path)
        else:
            zip_path = source / SB3_CHECKPOINT if source.is_dir() else source
            if not zip_path.is_file():
                parser.error(f"checkpoint not found: {zip_path} (nor a {POLICY} beside it)")
            policy = policy_of_checkpoint(zip_path, args.vecnormalize, args.trust_checkpoint)
    except (RunFolderError, PolicyFileError) as exc:
        parser.error(" ".join(str(exc).split()))
    out = write_onnx(policy, args.out if args.out is not None else folder / "policy.onnx")
    print(f"[{PROG}] wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


def run_export(argv: Sequence[str]) -> int:
    parser = build_export_parser()
    args = parser.parse_args(argv)
    if args.out is not None and args.out.is_dir():
        parser.error(f"--out {args.out} is a directory; give the file to write, e.g. {args.out / POLICY}")
    if args.format == "onnx":
        return _run_onnx_export(args, parser)
    if args.out is not None and args.out.suffix != ".npz":
        parser.error(f"--out must end in .npz, got {args.out}")
    jax_folder = args.checkpoint if args.checkpoint.name == JAX_CHECKPOINT else args.checkpoint / JAX_CHECKPOINT
    if jax_folder.is_file() and not (jax_folder.parent / SB3_CHECKPOINT).is_file():  # a JAX learner's run folder
        if args.vecnormalize is not None:
            parser.error("--vecnormalize is for SB3 checkpoints; a JAX checkpoint holds its statistics")
        from quad_envs.agents.jax_learner import CheckpointError, export_run

        try:
            path = export_run(jax_folder.parent, args.out, args.trust_checkpoint)
        except CheckpointError as exc:
            parser.error(str(exc))
    else:
        path = _export_sb3(parser, args)
    print(f"[{PROG}] wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


def _export_sb3(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path:
    zip_path = args.checkpoint / SB3_CHECKPOINT if args.checkpoint.is_dir() else args.checkpoint
    if not zip_path.is_file():
        parser.error(f"checkpoint not found: {zip_path}")
    if args.vecnormalize is not None and not args.vecnormalize.is_file():
        parser.error(f"--vecnormalize: file not found: {args.vecnormalize}")
    try:
        return export_checkpoint(zip_path, args.out, args.vecnormalize, args.trust_checkpoint)
    except RunFolderError as exc:
        parser.error(str(exc))
    except Exception as exc:  # a damaged file that passed --trust-checkpoint: zipfile, pickle, torch errors
        parser.error(f"cannot load {zip_path} as an SB3 checkpoint ({type(exc).__name__}: "
                     f"{' '.join(str(exc).split())})")


__all__ = ["build_export_parser", "export_checkpoint", "export_meta", "n_targets_of", "normalisation_of",
           "onnx_model", "policy_from_model", "policy_of_checkpoint", "run_export", "write_onnx"]

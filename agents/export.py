"""Export a checkpoint to a weights-only policy file (quad_envs.benchmark.policy_file).

    quadtrack-train export RUN_DIR [--out policy.npz]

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
from quad_envs.agents.run_folder import (CHECKPOINT, JAX_CHECKPOINT, POLICY, RUN_INFO, RunFolderError, read_json, read_verified,
                                         trusted_model_files)
from quad_envs.benchmark.policy_file import OBS_CLIP, OBS_EPSILON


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


def n_targets_of(n_obs: int, observe_previous_target: bool) -> int | None:
    """The number of future targets an observation of size ``n_obs`` holds, or None if no
    :class:`quad_envs.task.observation.ObsLayout` has that size."""
    from quad_envs.task.observation import ObsLayout

    return next((k for k in range(1, n_obs + 1) if ObsLayout(k, observe_previous_target).size == n_obs), None)


def export_meta(model, opts: TrainOptions | None, run_id: str | None, checkpoint: str | None) -> dict:
    import stable_baselines3

    n_obs = int(model.observation_space.shape[0])
    previous = bool(opts.observe_previous_target) if opts else False
    env = {
        "action_mode": opts.action_mode if opts else None,
        "n_targets": n_targets_of(n_obs, previous),
        "observe_previous_target": previous,
        "reward_variant": opts.reward_variant if opts else None,
        "trajectories": list(opts.trajectory_names) if opts and opts.trajectory_names else None,
        "trajectory_spec": opts.trajectories if opts else None,
        "reset_noise": opts.reset_noise if opts else None,
        "domain_randomization": opts.domain_randomization if opts else None,
        "backend": opts.backend if opts else None,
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


def export_checkpoint(checkpoint: Path, out: Path | None = None, vecnormalize: Path | None = None,
                      trust_checkpoint: bool = False) -> Path:
    """Write the weights-only policy of an SB3 checkpoint (a run folder or its checkpoint file);
    returns the file written. RunFolderError if the files are not the ones the trainer recorded
    and ``trust_checkpoint`` is off; nothing is unpickled then."""
    from stable_baselines3 import PPO

    checkpoint = Path(checkpoint)
    zip_path = checkpoint / CHECKPOINT if checkpoint.is_dir() else checkpoint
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
    policy = policy_from_model(model, *normalisation_of(vecnorm), meta=meta)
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
                   help="a run folder (of either learner) or its checkpoint.zip (or checkpoint.prev.zip)")
    p.add_argument("--out", type=Path, default=None, help="policy file to write, .npz (default: policy.npz beside the checkpoint)")
    p.add_argument("--vecnormalize", type=Path, default=None,
                   help="VecNormalize statistics (default: vecnormalize.pkl beside the checkpoint)")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="unpickle the checkpoint even if it is not one this program recorded in a run folder "
                   "(unpickling can run arbitrary code: only for files you trust)")
    return p


def run_export(argv: Sequence[str]) -> int:
    parser = build_export_parser()
    args = parser.parse_args(argv)
    if args.out is not None and args.out.is_dir():
        parser.error(f"--out {args.out} is a directory; give the policy file to write, e.g. {args.out / POLICY}")
    if args.out is not None and args.out.suffix != ".npz":
        parser.error(f"--out must end in .npz, got {args.out}")
    jax_folder = args.checkpoint if args.checkpoint.name == JAX_CHECKPOINT else args.checkpoint / JAX_CHECKPOINT
    if jax_folder.is_file() and not (jax_folder.parent / CHECKPOINT).is_file():  # a JAX learner's run folder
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
    zip_path = args.checkpoint / CHECKPOINT if args.checkpoint.is_dir() else args.checkpoint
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
           "policy_from_model", "run_export"]

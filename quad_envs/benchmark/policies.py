"""Turning what a user passes as a policy into ``obs -> action``."""

from __future__ import annotations
import os
from pathlib import Path
from typing import Any, Callable, Mapping
import numpy as np
from quad_envs.benchmark.policy_file import OBS_CLIP, OBS_EPSILON
from quad_envs.task.control import ACTION_SIZE
from quad_envs.benchmark.results import UntrustedCheckpointError

POLICY_ENTRY_POINTS = "quadtrack.policies"
"""Entry-point group of named policies: ``name = "module:factory"``, ``factory(env_config) -> policy``.
The agents layer registers ``baseline``, ``pretrained`` and others there (pyproject.toml); other
packages may add theirs."""


def named_policies() -> dict:
    """Named policies registered by installed packages, by name (entry points)."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=POLICY_ENTRY_POINTS)}


class SB3Policy:
    """A trusted Stable-Baselines3 PPO checkpoint as ``obs -> action``: deterministic, with the
    VecNormalize observation statistics of a ``vecnormalize.pkl`` beside it when present."""

    def __init__(self, path: Path):
        import pickle

        from stable_baselines3 import PPO

        self.path = Path(path)
        self.model = PPO.load(str(self.path), device="cpu")
        self.obs_mean = self.obs_var = None
        self.clip_obs, self.epsilon = OBS_CLIP, OBS_EPSILON
        vn_path = self.path.parent / "vecnormalize.pkl"
        if vn_path.is_file():
            with open(vn_path, "rb") as f:  # trusted: the user passed --trust-checkpoint
                vecnorm = pickle.load(f)
            if getattr(vecnorm, "norm_obs", True) and getattr(vecnorm, "obs_rms", None) is not None:
                self.obs_mean = np.asarray(vecnorm.obs_rms.mean, dtype=np.float64)
                self.obs_var = np.asarray(vecnorm.obs_rms.var, dtype=np.float64)
                self.clip_obs = float(getattr(vecnorm, "clip_obs", OBS_CLIP))
                self.epsilon = float(getattr(vecnorm, "epsilon", OBS_EPSILON))
        self.normalised = self.obs_mean is not None

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if self.obs_mean is not None:
            x = np.clip((x - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)
        action, _ = self.model.predict(x.astype(np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def load_policy_spec(policy, env_config=None, trust_checkpoint: bool = False) -> tuple[Callable, str]:
    """(callable obs -> action, a description) for a callable, a path, "baseline" or "pretrained".

    Raises FileNotFoundError for a missing file, :class:`UntrustedCheckpointError` for a
    ``.zip`` without ``trust_checkpoint``, ValueError (PolicyFileError) for a bad file.
    """
    from quad_envs.benchmark.policy_file import load_policy

    if callable(policy) and not isinstance(policy, (str, os.PathLike)):
        return policy, getattr(policy, "__name__", type(policy).__name__)
    if isinstance(policy, str) and policy in named_policies():
        return named_policies()[policy].load()(env_config), policy
    if not isinstance(policy, (str, os.PathLike)):
        raise TypeError(f"policy must be a callable, a path, 'baseline' or 'pretrained', got {type(policy).__name__}")
    path = Path(policy)
    suffix = path.suffix.lower()
    if suffix == ".zip":
        if not trust_checkpoint:
            raise UntrustedCheckpointError(
                f"refusing to load {path}: a Stable-Baselines3 .zip checkpoint is unpickled when loaded and can "
                f"run arbitrary code; if quadtrack-train wrote it into a run folder, export it to a weights-only "
                f"file with `quadtrack-train export {path} --out policy.npz` (it checks the SHA-256 recorded at "
                "training time) and pass that; otherwise pass --trust-checkpoint only if you trust where it came from"
            )
        if not path.is_file():
            raise FileNotFoundError(f"policy file not found: {path}")
        try:
            return SB3Policy(path), f"sb3 checkpoint {path}"
        except ImportError as exc:
            raise ValueError(f"loading {path} needs stable-baselines3 ({exc}); pip install 'quadtrack[train]'") from None
        except Exception as exc:  # a corrupt or foreign file: zipfile, pickle, torch errors
            raise ValueError(f"cannot load {path} as a Stable-Baselines3 PPO checkpoint: {exc}") from None
    if not path.is_file():
        raise FileNotFoundError(
            f"policy file not found: {path} (expected a .npz policy file, 'baseline' or 'pretrained')"
        )
    if suffix != ".npz":
        raise ValueError(f"unknown policy file type {path.suffix!r} for {path}: expected a .npz policy file "
                         "(or a .zip SB3 checkpoint with --trust-checkpoint)")
    return load_policy(path), f"policy file {path}"


POLICY_ENV_KEYS = ("action_mode", "n_targets", "observe_previous_target", "observe_reference_mode",
                   "observe_error_integral", "observe_previous_action", "observe_feed_forward",
                   "observe_schedule_past_end")
"""Settings of a policy file's ``meta["env"]`` that the evaluation env is built with."""


def policy_env_kwargs(policy) -> dict[str, Any]:
    """The env settings (:data:`POLICY_ENV_KEYS`) recorded in a loaded policy's ``meta["env"]``
    (e.g. a :class:`quad_envs.benchmark.policy_file.MLPPolicy`); entries that are missing or null are left
    out, so the env's defaults apply."""
    meta = getattr(policy, "meta", None)
    env = meta.get("env") if isinstance(meta, Mapping) else None
    if not isinstance(env, Mapping):
        return {}
    return {k: env[k] for k in POLICY_ENV_KEYS if env.get(k) is not None}


def policy_vehicle(policy) -> dict[str, str | None] | None:
    """``{"name", "sha256"}`` of the vehicle a loaded policy was trained on, from its
    ``meta["env"]`` (``vehicle``, ``vehicle_sha256``); a policy file that records none was trained
    before vehicles existed, on the Crazyflie. None for a policy without ``meta`` (a callable,
    the baseline: built for whatever vehicle it flies)."""
    from quad_envs.task.model import DEFAULT_VEHICLE

    meta = getattr(policy, "meta", None)
    if not isinstance(meta, Mapping):
        return None
    env = meta.get("env") if isinstance(meta.get("env"), Mapping) else {}
    return {"name": env.get("vehicle") or DEFAULT_VEHICLE, "sha256": env.get("vehicle_sha256")}


def vehicles_differ(policy, vehicle: str) -> tuple[str, str] | None:
    """(trained, flown) vehicle names if ``policy`` was trained on another vehicle than
    ``vehicle``, else None. Equal MJCF digests count as the same vehicle whatever their names;
    without a recorded digest the names are compared."""
    from quad_envs.task.model import vehicle_record

    trained = policy_vehicle(policy)
    if trained is None:
        return None
    flown = vehicle_record(vehicle)
    same = trained["sha256"] == flown["sha256"] if trained["sha256"] else trained["name"] == flown["name"]
    return None if same else (trained["name"], flown["name"])


def vehicle_mismatch(policy, vehicle: str) -> str | None:
    """Why ``policy`` should not fly ``vehicle`` (another vehicle than it was trained on, by
    :func:`vehicles_differ`), or None."""
    differ = vehicles_differ(policy, vehicle)
    if differ is None:
        return None
    trained, flown = differ
    return (f"the policy was trained on vehicle {trained!r}, not {flown!r}; fly it on its own with "
            f"--vehicle {trained}, or pass --allow-vehicle-mismatch to fly it anyway (the result then "
            "records both)")


def check_policy_action(action, name: str) -> np.ndarray:
    """A policy's action as a float64 array of shape (4,); a one-line ValueError naming trajectory ``name`` else."""
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (ACTION_SIZE,):
        raise ValueError(f"policy returned an action of shape {arr.shape} on {name}; expected shape ({ACTION_SIZE},) "
                         "(body rates x, y, z and collective thrust, each in [-1, 1])")
    return arr

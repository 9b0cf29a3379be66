"""Weights-only policy files: an MLP and its observation normalisation in one ``.npz``.

The file holds only numeric arrays (loaded with ``allow_pickle=False``) and one JSON
description stored as bytes under ``meta``. Format ``quadtrack-policy-v1``::

    meta     uint8 JSON: {"format", "activation", "hidden", "obs_size", "action_size",
                          "obs_norm": {"clip", "epsilon"} or null, "env": {...}, "source": {...}}
    w0, b0, w1, b1, ...   layers in order; the last one is the action mean (no activation)
    obs_mean, obs_var     running statistics (when obs_norm is not null)

Acting: x = clip((obs - mean) / sqrt(var + eps), -clip, clip); h = act(W h + b) ...;
action = clip(W_last h + b_last, -1, 1). No SB3, torch or unpickling needed.

``env.vehicle`` and ``env.vehicle_sha256`` name the vehicle trained on and the digest of its
MJCF (a file without them is a Crazyflie policy); ``quadtrack-bench`` flies it on no other
vehicle unless ``--allow-vehicle-mismatch``.
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from quad_envs._files import atomic_write
from quad_envs.task.config import ACTION_MODES

FORMAT = "quadtrack-policy-v1"
OBS_CLIP = 10.0
"""Default clip of normalised observations (Stable-Baselines3 VecNormalize's clip_obs)."""
OBS_EPSILON = 1e-8
"""Default epsilon in sqrt(var + eps) (VecNormalize's epsilon)."""
ACTIVATIONS = {
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0))),
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0),
}
"""The hidden activations a policy file may name; every framework's table is keyed by these names."""


class PolicyFileError(ValueError):
    """A policy file that is missing pieces, inconsistent or not of this format."""


class MLPPolicy:
    """A deterministic policy from a weights-only file: ``policy(obs) -> action`` in [-1, 1]^4."""

    def __init__(self, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], activation: str,
                 obs_mean=None, obs_var=None, obs_clip: float = OBS_CLIP, obs_epsilon: float = OBS_EPSILON,
                 meta: dict | None = None):
        if activation not in ACTIVATIONS:
            raise PolicyFileError(f"unknown activation {activation!r}; known: {sorted(ACTIVATIONS)}")
        self.weights = [np.asarray(w, np.float64) for w in weights]
        self.biases = [np.asarray(b, np.float64) for b in biases]
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, np.float64)
        self.obs_var = None if obs_var is None else np.asarray(obs_var, np.float64)
        self.obs_clip = float(obs_clip)
        self.obs_epsilon = float(obs_epsilon)
        self.meta = dict(meta or {})
        self._check()

    @property
    def obs_size(self) -> int:
        return self.weights[0].shape[1]

    @property
    def action_size(self) -> int:
        return self.weights[-1].shape[0]

    def _check(self):
        if not self.weights or len(self.weights) != len(self.biases):
            raise PolicyFileError("policy needs one bias per weight matrix and at least one layer")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise PolicyFileError(f"layer {i}: weight {w.shape} and bias {b.shape} do not fit")
            if i and w.shape[1] != self.weights[i - 1].shape[0]:
                raise PolicyFileError(f"layer {i} takes {w.shape[1]} inputs but layer {i - 1} gives {self.weights[i - 1].shape[0]}")
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise PolicyFileError(f"layer {i} has non-finite weights")
        if (self.obs_mean is None) != (self.obs_var is None):
            raise PolicyFileError("obs_mean and obs_var come together")
        if self.obs_mean is not None:
            if self.obs_mean.shape != (self.obs_size,) or self.obs_var.shape != (self.obs_size,):
                raise PolicyFileError(f"normalisation statistics must have shape ({self.obs_size},)")
            if not (np.isfinite(self.obs_mean).all() and np.isfinite(self.obs_var).all()) or (self.obs_var < 0).any():
                raise PolicyFileError("normalisation statistics must be finite with var >= 0")

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_mean is None:
            return obs
        x = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.obs_epsilon)
        return np.clip(x, -self.obs_clip, self.obs_clip)

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"policy expects observations of size {self.obs_size}, got shape {obs.shape}")
        h = self.normalize(obs)
        for w, b in zip(self.weights[:-1], self.biases[:-1]):
            h = self._act(h @ w.T + b)
        out = h @ self.weights[-1].T + self.biases[-1]
        return np.clip(out, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temporary file, then rename)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"policy files end in .npz, got {path}")
        meta = dict(self.meta, format=FORMAT, activation=self.activation,
                    hidden=[w.shape[0] for w in self.weights[:-1]], obs_size=self.obs_size,
                    action_size=self.action_size,
                    obs_norm=None if self.obs_mean is None else {"clip": self.obs_clip, "epsilon": self.obs_epsilon})
        arrays: dict[str, Any] = {"meta": np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            arrays[f"w{i}"] = w.astype(np.float32)
            arrays[f"b{i}"] = b.astype(np.float32)
        if self.obs_mean is not None:
            arrays["obs_mean"] = self.obs_mean.astype(np.float64)
            arrays["obs_var"] = self.obs_var.astype(np.float64)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return atomic_write(path, lambda f: f.write(buffer.getvalue()))


def load_policy(path: str | os.PathLike) -> MLPPolicy:
    """Load a ``quadtrack-policy-v1`` file; never unpickles. Errors name the file and problem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except ValueError as exc:
        raise PolicyFileError(f"{path}: not a weights-only policy file ({exc})") from None
    except Exception as exc:  # zipfile.BadZipFile, OSError, ...
        raise PolicyFileError(f"{path}: cannot read as .npz ({exc})") from None
    if "meta" not in arrays:
        raise PolicyFileError(f"{path}: no 'meta' entry; not a {FORMAT} file")
    not_arrays = sorted(k for k, v in arrays.items() if not isinstance(v, np.ndarray))
    if not_arrays:
        raise PolicyFileError(f"{path}: members {not_arrays} are not .npy arrays; not a {FORMAT} file")
    try:
        meta = json.loads(arrays["meta"].tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyFileError(f"{path}: 'meta' is not JSON ({exc})") from None
    problem = meta_problem(meta)
    if problem:
        raise PolicyFileError(f"{path}: {problem}")
    n_layers = len(meta.get("hidden", [])) + 1
    missing = [k for i in range(n_layers) for k in (f"w{i}", f"b{i}") if k not in arrays]
    if missing:
        raise PolicyFileError(f"{path}: missing arrays {missing}")
    if f"w{n_layers}" in arrays:  # a shorter meta.hidden would silently drop layers
        raise PolicyFileError(f"{path}: meta.hidden lists {n_layers - 1} hidden layer(s) but the file holds more "
                              f"weight matrices (w{n_layers})")
    norm = meta.get("obs_norm")
    if norm is not None and not {"obs_mean", "obs_var"} <= set(arrays):
        raise PolicyFileError(f"{path}: obs_norm is set but obs_mean / obs_var are missing")
    try:
        policy = MLPPolicy(
            [arrays[f"w{i}"] for i in range(n_layers)],
            [arrays[f"b{i}"] for i in range(n_layers)],
            meta.get("activation", "elu"),
            arrays.get("obs_mean") if norm else None,
            arrays.get("obs_var") if norm else None,
            obs_clip=(norm or {}).get("clip", OBS_CLIP),
            obs_epsilon=(norm or {}).get("epsilon", OBS_EPSILON),
            meta=meta,
        )
    except PolicyFileError as exc:
        raise PolicyFileError(f"{path}: {exc}") from None
    widths = [w.shape[0] for w in policy.weights[:-1]]
    for key, recorded, actual in (("hidden", meta.get("hidden"), widths), ("obs_size", meta.get("obs_size"), policy.obs_size),
                                  ("action_size", meta.get("action_size"), policy.action_size)):
        if recorded is not None and recorded != actual:
            raise PolicyFileError(f"{path}: meta.{key} is {json.dumps(recorded)} but the weights give {actual}")
    return policy


# ---------------------------------------------------------------------- meta schema
def _positive_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _number(v, lo: float = 0.0) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= lo


# field -> (check, what it must be); optional unless "format"
_META_SCHEMA = {
    "format": (lambda v: v == FORMAT, f"the string {FORMAT!r}"),
    "activation": (lambda v: v in ACTIVATIONS, f"one of {sorted(ACTIVATIONS)}"),
    "hidden": (lambda v: isinstance(v, list) and all(_positive_int(h) for h in v), "a list of layer widths >= 1"),
    "obs_size": (_positive_int, "an integer >= 1"),
    "action_size": (_positive_int, "an integer >= 1"),
    "obs_norm": (lambda v: v is None or (isinstance(v, dict) and _number(v.get("clip", OBS_CLIP), 1e-12)
                                         and _number(v.get("epsilon", OBS_EPSILON))),
                 'null or {"clip": number > 0, "epsilon": number >= 0}'),
    "env": (lambda v: isinstance(v, dict), "an object"),
    "source": (lambda v: isinstance(v, dict), "an object"),
}
_ENV_SCHEMA = {
    "action_mode": (lambda v: v is None or v in ACTION_MODES, f"null or one of {list(ACTION_MODES)}"),
    "n_targets": (lambda v: v is None or _positive_int(v), "null or an integer >= 1"),
    "observe_previous_target": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "observe_reference_mode": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "observe_error_integral": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "observe_previous_action": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "observe_feed_forward": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "observe_schedule_past_end": (lambda v: v is None or isinstance(v, bool), "null, true or false"),
    "vehicle": (lambda v: v is None or (isinstance(v, str) and bool(v)), "null or a vehicle name / MJCF path"),
    "vehicle_sha256": (lambda v: v is None or (isinstance(v, str) and len(v) == 64), "null or a SHA-256 hex digest"),
}


def meta_problem(meta) -> str | None:
    """What is wrong with a policy file's ``meta`` (naming the field), or None."""
    if not isinstance(meta, dict):
        return f"'meta' must be a JSON object, got {type(meta).__name__}"
    if "format" not in meta:
        return f"meta has no 'format'; not a {FORMAT} file"
    for schema, where, values in ((_META_SCHEMA, "meta", meta), (_ENV_SCHEMA, "meta.env", meta.get("env") or {})):
        for key, (ok, what) in schema.items():
            if key in values and not ok(values[key]):
                return f"{where}.{key} must be {what}, got {json.dumps(values[key])}"
    return None

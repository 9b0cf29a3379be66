"""Weights-only policy files: an MLP and its observation normalisation in one ``.npz``.

The file holds only numeric arrays (loaded with ``allow_pickle=False``) and one JSON
description stored as bytes under ``meta``. Format ``quadtrack-policy-v1``::

    meta     uint8 JSON: {"format", "activation", "hidden", "obs_size", "action_size",
                          "obs_norm": {"clip", "epsilon"} or null, "env": {...}, "source": {...}}
    w0, b0, w1, b1, ...   layers in order; the last one is the action mean (no activation)
    obs_mean, obs_var     running statistics (when obs_norm is not null)

Acting: x = clip((obs - mean) / sqrt(var + eps), -clip, clip); h = act(W h + b) ...;
action = clip(W_last h + b_last, -1, 1). No SB3, torch or unpickling needed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

FORMAT = "quadtrack-policy-v1"
OBS_CLIP = 10.0
OBS_EPSILON = 1e-8
"""Observation normalisation defaults (clip of the normalised values, epsilon under the square
root): those of SB3's VecNormalize, which the trainer uses and a policy file records."""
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
        path.parent.mkdir(parents=True, exist_ok=True)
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
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
        return path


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
    try:
        meta = json.loads(arrays["meta"].tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyFileError(f"{path}: 'meta' is not JSON ({exc})") from None
    if meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    n_layers = len(meta.get("hidden", [])) + 1
    missing = [k for i in range(n_layers) for k in (f"w{i}", f"b{i}") if k not in arrays]
    if missing:
        raise PolicyFileError(f"{path}: missing arrays {missing}")
    norm = meta.get("obs_norm")
    if norm is not None and not {"obs_mean", "obs_var"} <= set(arrays):
        raise PolicyFileError(f"{path}: obs_norm is set but obs_mean / obs_var are missing")
    try:
        return MLPPolicy(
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

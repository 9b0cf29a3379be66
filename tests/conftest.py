"""Shared test helpers."""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TRAIN = [sys.executable, "-m", "quad_envs.agents.train"]
"""quadtrack-train as a subprocess command (this interpreter's installed package)."""
TINY_JAX = ["--learner", "jax", "--physics", "rigid_body", "--trajectories", "line_x", "--domain-randomization", "off",
            "--num-envs", "16", "--n-steps", "8", "--mini-batches", "4", "--n-epochs", "1", "--net-arch", "16,16",
            "--no-tensorboard"]
"""quadtrack-train options of a tiny JAX learner run: 128 env steps an update, seconds once compiled."""


def pytest_configure(config):
    """One persistent JAX compilation cache for the session: programs compiled again with the
    same shapes (the same env or learner built twice) load instead of recompiling."""
    import os
    import tempfile

    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="quadtrack-jax-cache-"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

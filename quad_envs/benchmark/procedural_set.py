"""The procedural test set: ``quadtrack-bench --trajectories procedural:N`` flies N seeded paths
of the procedural generator (:mod:`quad_envs.dataset.procedural`), a generalisation score over
many paths that no policy trained on.

Path k (k = 0, 1, ...) is ``draw(np.random.Generator(np.random.PCG64(SeedSequence(
PROCEDURAL_SET_ENTROPY, spawn_key=(k,)))))``, rounded to millimetres as a dataset CSV is.
``PROCEDURAL_SET_ENTROPY`` is a 128-bit number fixed by the benchmark version (the SHA-256 of
:data:`PROCEDURAL_SET_NAMESPACE`), so the set is fixed by the version and k alone: ``procedural:10``
is the first 10 paths of ``procedural:100``. Training never draws from this stream: the CPU env's
procedural pool draws from Gymnasium's ``np_random`` (``SeedSequence(seed)`` of the reset seed, no
spawn key), the MJX env from ``jax.random`` keys (Threefry) of the training seed. Each path's
digest is the SHA-256 of its CSV text (:func:`quad_envs.dataset.format_csv`), recorded in the
result's ``meta.trajectory_set`` like a dataset file's.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np

from quad_envs import dataset
from quad_envs.dataset.procedural import PROCEDURAL, draw
from quad_envs.task.version import BENCHMARK_VERSION

PROCEDURAL_SET_PREFIX = f"{PROCEDURAL}:"
"""``--trajectories procedural:N``: the first N paths of the set."""

MEMBER_PREFIX = f"{PROCEDURAL}#"
"""The spec of one path of the set, ``procedural#k`` (as results and provenance record it)."""

MAX_PATHS = 10_000
"""The largest N of ``procedural:N``; paths are named ``procedural_0000`` .. ``procedural_9999``."""

PROCEDURAL_SET_NAMESPACE = f"quadtrack/benchmark/{BENCHMARK_VERSION}/procedural-test-set"
PROCEDURAL_SET_ENTROPY = int.from_bytes(hashlib.sha256(PROCEDURAL_SET_NAMESPACE.encode()).digest()[:16], "big")
"""The SeedSequence entropy of the set (a training seed, a small integer, never equals it)."""


def parse_set_spec(text: str) -> int | None:
    """N of ``"procedural:N"``; None for any other spec; ValueError (one line) for a bad N."""
    if not isinstance(text, str) or not text.startswith(PROCEDURAL_SET_PREFIX):
        return None
    raw = text[len(PROCEDURAL_SET_PREFIX):].strip()
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"{text!r}: procedural:N needs a whole number of paths N, got {raw!r}") from None
    if not 1 <= n <= MAX_PATHS:
        raise ValueError(f"{text!r}: procedural:N needs 1 <= N <= {MAX_PATHS}, got {n}")
    return n


def member_index(spec) -> int | None:
    """k of a member spec ``"procedural#k"``; None for any other spec."""
    if isinstance(spec, str) and spec.startswith(MEMBER_PREFIX) and spec[len(MEMBER_PREFIX):].isdigit():
        k = int(spec[len(MEMBER_PREFIX):])
        return k if k < MAX_PATHS else None
    return None


def member_rng(k: int) -> np.random.Generator:
    """The generator path k is drawn with (its own spawn key of the set's entropy)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(PROCEDURAL_SET_ENTROPY, spawn_key=(int(k),))))


@functools.lru_cache(maxsize=None)
def member(k: int) -> dataset.Trajectory:
    """Path k of the set: tags ``("procedural", <generator family>, "held_out")``."""
    points, family = draw(member_rng(k))
    points = np.round(points, 3) + 0.0  # as its CSV holds it: the digest and the flight agree
    return dataset.Trajectory(f"procedural_{k:04d}", points, (PROCEDURAL, family, "held_out"))


def member_specs(n: int) -> list[str]:
    """The member specs of ``procedural:n``."""
    return [f"{MEMBER_PREFIX}{k}" for k in range(n)]


def member_csv(k: int) -> str:
    """Path k as CSV text (what its digest is taken over)."""
    return dataset.format_csv(member(k).points)


def member_sha256(k: int) -> str:
    return hashlib.sha256(member_csv(k).encode("utf-8")).hexdigest()

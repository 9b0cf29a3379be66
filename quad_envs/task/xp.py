"""Array namespaces: the task's pure functions run on numpy, on JAX and on Python floats.

The task functions are written on *components*: a 3-vector is a sequence of three numbers,
each a Python float (one CPU env, namespace :data:`scalar`) or an array of batch shape (numpy
or JAX, possibly under ``vmap``). :func:`parts` splits an array's last axis into components and
``xp.stack(components, axis=-1)`` joins them again, so one source serves one env on the CPU at
Python-float speed (no small-array overhead) and a batch in MJX.
"""

from __future__ import annotations

import numpy as np

from quad_envs.task import scalar  # the namespace of Python floats (one CPU env)

__all__ = ["clamped_rows", "clip_each", "namespace", "parts", "scalar"]


def namespace(*arrays):
    """``jax.numpy`` if any argument is a JAX array (or tracer), else ``numpy``.

    JAX is imported only when a JAX array is seen, so the CPU env never initialises it.
    """
    for a in arrays:
        if type(a).__module__.startswith("jax"):
            import jax.numpy as jnp

            return jnp
    return np


def parts(v):
    """Components along the last axis: a list or tuple as it is, an array as ``v[..., i]``."""
    if isinstance(v, (list, tuple)):
        return v
    return tuple(v[..., i] for i in range(v.shape[-1]))


def clip_each(values, lo, hi, *, xp) -> list:
    """``[xp.clip(v, lo, hi) for v in values]``; inline (no call per entry) on Python floats."""
    if xp is scalar:
        return [lo if v < lo else (hi if v > hi else v) for v in values]
    clip = xp.clip
    return [clip(v, lo, hi) for v in values]


def clamped_rows(points, start, count, last, *, xp) -> list:
    """Rows ``start .. start + count - 1`` of ``points`` as components, indices clamped at
    ``last``: for a list of [x, y, z] (one CPU env) a slice padded with the last row."""
    if xp is scalar:
        rows = points[start:start + count]
        if len(rows) < count:
            rows += [points[last]] * (count - len(rows))
        return rows
    minimum = xp.minimum
    return [parts(points[minimum(start + k, last)]) for k in range(count)]

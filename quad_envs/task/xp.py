"""Array namespaces: the task's pure functions run on Python floats, on numpy and on JAX.

Every task function has one form, written on *components*: a 3-vector is a sequence of three
numbers, each a Python float (one CPU env, namespace :data:`scalar`) or an array (numpy, or
JAX under ``vmap``; any batch shape). A 1-D array is already a sequence of its components. For
arrays with the vector on the last axis, :func:`parts` splits them into components and
:func:`as_array` stacks a result back: the adapters the MJX runtime and array callers use at
the task layer's boundary. One source thus serves one env on the CPU at Python-float speed
(no small-array overhead) and a batch in MJX.

A function that needs namespace calls takes ``xp`` as a required keyword argument; one that
needs only arithmetic operators takes none.
"""

from __future__ import annotations

import numpy as np

from quad_envs.task import scalar  # the namespace of Python floats (one CPU env)

__all__ = ["as_array", "clamped_rows", "clip_each", "known_false", "known_true", "namespace", "parts", "scalar"]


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


def as_array(values, *, xp):
    """The inverse of :func:`parts`: n components -> (..., n); n rows of m components (a
    matrix such as :func:`~quad_envs.task.control.quat_to_rotmat`'s) -> (..., n, m)."""
    if isinstance(values[0], (list, tuple)):
        return xp.stack([xp.stack(row, axis=-1) for row in values], axis=-2)
    return xp.stack(values, axis=-1)


def known_true(flag) -> bool:
    """Whether ``flag`` is the Python bool True (one CPU env), so work needed only when it is
    False can be skipped. An array flag (maybe traced under JIT) is never known: the caller
    does the general work, which is also right when the flag is True."""
    return flag is True


def known_false(flag) -> bool:
    """Whether ``flag`` is the Python bool False; see :func:`known_true`."""
    return flag is False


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

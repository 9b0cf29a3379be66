"""Array-namespace dispatch: the task's pure functions run on numpy and on JAX arrays alike."""

from __future__ import annotations

import numpy as np


def namespace(*arrays):
    """``jax.numpy`` if any argument is a JAX array (or tracer), else ``numpy``.

    JAX is imported only when a JAX array is seen, so the CPU env never initialises it.
    """
    for a in arrays:
        if type(a).__module__.startswith("jax"):
            import jax.numpy as jnp

            return jnp
    return np

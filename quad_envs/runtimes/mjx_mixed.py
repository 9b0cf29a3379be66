"""Batches of MJX envs beyond :func:`quad_envs.runtimes.mjx_env.batched`: several env
configurations stepped as one (:func:`mixed_batched`, e.g. both reference modes in one training
batch) and the DR curriculum's level set on a batch (:func:`with_dr_level`)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs.runtimes.mjx_env import BatchState, MjxQuadTrack, batched


def with_dr_level(batch, level):
    """``batch`` (a :class:`BatchState` or :class:`MixedBatch`) with every env's DR curriculum
    level set to ``level``: its next episodes draw from those ranges (jit it with the rollout's
    sharding; a batch without a curriculum is returned as it is)."""
    if isinstance(batch, MixedBatch):
        return MixedBatch(tuple(with_dr_level(p, level) for p in batch.parts))
    if batch.env.dr_level is None:
        return batch
    lv = jnp.broadcast_to(jnp.asarray(level, batch.env.dr_level.dtype), batch.env.dr_level.shape)
    return batch._replace(env=batch.env._replace(dr_level=lv))


class BatchView(NamedTuple):
    """The step outputs of a :class:`MixedBatch`, concatenated over its parts (a term a part's
    reward lacks is 0 there)."""

    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    terms: dict
    metrics: dict
    random_start: jax.Array


class MixedBatch(NamedTuple):
    """Batches of envs with different configurations (e.g. reference modes) stepped as one:
    env i of the whole is env i of the concatenated parts. Reads like a :class:`BatchState`."""

    parts: tuple

    def _cat(self, get):
        return jnp.concatenate([get(p) for p in self.parts])

    @property
    def env(self) -> BatchView:
        names = sorted({k for p in self.parts for k in p.env.terms})
        terms = {k: self._cat(lambda p: p.env.terms.get(k, jnp.zeros_like(p.env.reward))) for k in names}
        metrics = {k: self._cat(lambda p: p.env.metrics[k]) for k in self.parts[0].env.metrics}
        return BatchView(*(self._cat(lambda p: getattr(p.env, f)) for f in ("obs", "reward", "terminated", "truncated")),
                         terms, metrics, self._cat(lambda p: p.env.random_start))

    def __getattr__(self, name):  # terminal_obs, episode_return, final_return, ...
        if name in BatchState._fields and name != "env":  # None where the parts carry none (privileged off)
            return None if getattr(self.parts[0], name) is None else self._cat(lambda p: getattr(p, name))
        raise AttributeError(name)


def mixed_batched(parts: list[tuple[MjxQuadTrack, int]], privileged: bool = False):
    """(reset(key, n), step(batch, actions)) over the envs of several :class:`MjxQuadTrack`
    (``[(env, count), ...]``, the same observation and action sizes), each part as in
    :func:`batched` (``privileged`` too); ``n`` must be the sum of the counts."""
    parts = [(e, n) for e, n in parts if n > 0]
    sizes = {(e.obs_size, e.action_size) for e, _ in parts}
    if len(sizes) != 1:
        raise ValueError(f"the parts of a mixed batch must agree on observation and action sizes, got {sorted(sizes)}")
    fns = [batched(e, privileged=privileged) for e, _ in parts]
    counts = [n for _, n in parts]
    total = sum(counts)
    bounds = np.cumsum([0] + counts)

    def reset(key, n: int) -> MixedBatch:
        if n != total:
            raise ValueError(f"this mixed batch holds {total} envs ({counts}), not {n}")
        keys = jax.random.split(key, len(fns))
        return MixedBatch(tuple(r(k, c) for (r, _), k, c in zip(fns, keys, counts)))

    def step(b: MixedBatch, actions) -> MixedBatch:
        return MixedBatch(tuple(s(p, actions[lo:hi]) for (_, s), p, lo, hi in zip(fns, b.parts, bounds[:-1], bounds[1:])))

    return reset, jax.jit(step)

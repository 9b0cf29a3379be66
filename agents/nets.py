"""The policy-file activations in torch and JAX: one table per framework, keyed by the names of
:data:`quad_envs.benchmark.policy_file.ACTIVATIONS` (the numpy one). torch / JAX are imported only
when a function runs."""

from __future__ import annotations

from quad_envs.benchmark.policy_file import ACTIVATIONS

TORCH_ACTIVATIONS = {"elu": "ELU", "tanh": "Tanh", "relu": "ReLU"}
"""Policy-file activation name -> ``torch.nn`` class name (ELU with its default alpha 1)."""
assert set(TORCH_ACTIVATIONS) == set(ACTIVATIONS), "every policy-file activation needs its torch module"


def torch_activation(name: str):
    """The ``torch.nn`` module class of a policy-file activation name."""
    import torch

    if name not in TORCH_ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; known: {sorted(TORCH_ACTIVATIONS)}")
    return getattr(torch.nn, TORCH_ACTIVATIONS[name])


def activation_name(module) -> str | None:
    """The policy-file name of a torch activation module, or None if it has none (e.g. an ELU
    whose alpha is not 1, which the policy file cannot express)."""
    for name, cls_name in TORCH_ACTIVATIONS.items():
        if type(module).__name__ == cls_name and getattr(module, "alpha", 1.0) == 1.0:
            return name
    return None


JAX_ACTIVATIONS = {"elu": "elu", "tanh": "tanh", "relu": "relu"}
"""Policy-file activation name -> ``jax.nn`` function name (for the JAX learner)."""
assert set(JAX_ACTIVATIONS) == set(ACTIVATIONS), "every policy-file activation needs its JAX function"


def jax_activation(name: str):
    """The ``jax.nn`` function of a policy-file activation name."""
    import jax

    if name not in JAX_ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; known: {sorted(JAX_ACTIVATIONS)}")
    return getattr(jax.nn, JAX_ACTIVATIONS[name])

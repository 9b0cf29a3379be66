"""Policies shipped in the package, as named policies of the benchmark (``quadtrack.policies``).

``quadtrack-bench --policy ppo`` flies the recipe's PPO policy, trained from scratch with
``quadtrack-train`` (its run record is ``pretrained/ppo_recipe.run.json``); ``pretrained`` stays
the behaviour clone of the classical baseline (``pretrained/policy.npz``).
"""

from __future__ import annotations

PPO_FILE = "pretrained/ppo_recipe.npz"


def ppo_policy(env_config=None):
    """The ``ppo`` entry of the named policies: the shipped from-scratch PPO policy."""
    from quad_envs._resources import data_file
    from quad_envs.benchmark.policy_file import load_policy

    return load_policy(data_file("quad_envs.agents", "agents", PPO_FILE))

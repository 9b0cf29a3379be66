"""Policies shipped in the package beside ``pretrained``, as named policies of the benchmark
(``quadtrack.policies``).

``quadtrack-bench --policy pretrained`` flies the recipe's PPO policy, trained from scratch with
``quadtrack-train`` (``pretrained/policy.npz``, run record ``pretrained/run.json``);
``--policy pretrained_timed`` flies the PPO policy trained from scratch on the timed reference
only (``pretrained/timed.npz``, run record ``pretrained/timed.run.json``), for
``--reference-mode timed``;
``--policy bc_clone`` flies the behaviour clone of the classical baseline
(``pretrained/bc_clone.npz``, run record ``pretrained/bc_clone.run.json``).
"""

from __future__ import annotations

PRETRAINED_FILE = "pretrained/policy.npz"
PRETRAINED_TIMED_FILE = "pretrained/timed.npz"
BC_CLONE_FILE = "pretrained/bc_clone.npz"


def _shipped_policy(file: str, what: str):
    """The policy file ``file`` shipped in quad_envs.agents, loaded; a one-line FileNotFoundError
    naming ``what`` when it is not shipped."""
    from quad_envs._resources import data_file
    from quad_envs.benchmark.policy_file import load_policy

    try:
        path = data_file("quad_envs.agents", "agents", file)
    except FileNotFoundError:
        raise FileNotFoundError(f"no {what} is shipped yet (looked for quad_envs.agents/{file}); "
                                "train one with quadtrack-train and pass its .npz with --policy") from None
    return load_policy(path)


def pretrained_policy(env_config=None):
    """The ``pretrained`` entry of the named policies: the recipe's PPO policy."""
    return _shipped_policy(PRETRAINED_FILE, "pretrained policy")


def pretrained_timed_policy(env_config=None):
    """The ``pretrained_timed`` entry of the named policies: PPO on the timed reference."""
    return _shipped_policy(PRETRAINED_TIMED_FILE, "pretrained timed policy")


def bc_clone_policy(env_config=None):
    """The ``bc_clone`` entry of the named policies: the DAgger clone of the classical baseline."""
    return _shipped_policy(BC_CLONE_FILE, "behaviour clone")

"""Warm-starting PPO's actor from a weights-only policy file (``--init-policy``: a trained policy
to fine-tune, or the DAgger clone of ``quadtrack-train imitate``): the checks here serve both
learners, the copy into SB3 is :func:`load_init_policy` (the JAX learner's is
``PPO.warm_start``). The file is read with ``allow_pickle=False``: nothing is unpickled."""

from __future__ import annotations

from quad_envs.agents.options import DEFAULT_INIT_LOG_STD, DEFAULT_INIT_OBS_COUNT, TrainOptions


LAYOUT_FLAGS = ("observe_previous_target", "observe_error_integral", "observe_previous_action", "observe_feed_forward")
"""The observation entries a run and a policy file must agree on (besides the reference mode)."""


def init_policy_problem(path, opts: TrainOptions) -> str | None:
    """Why the policy file at ``path`` cannot start this run's actor, or None if it can."""
    from quad_envs.benchmark.policies import vehicles_differ
    from quad_envs.benchmark.policy_file import load_policy
    from quad_envs.task.config import TaskConfig
    from quad_envs.task.control import ACTION_SIZE
    from quad_envs.task.observation import ObsLayout

    try:
        policy = load_policy(path)
    except (OSError, ValueError) as exc:
        return " ".join(str(exc).split())
    prev = bool(opts.observe_previous_target)
    mode = opts.timed_fraction > 0  # the JAX learner's mixed batch observes the reference mode
    integral = bool(opts.observe_error_integral)
    n_obs = ObsLayout(TaskConfig().n_targets, prev, observe_reference_mode=mode, observe_error_integral=integral,
                      observe_previous_action=bool(opts.observe_previous_action),
                      observe_feed_forward=bool(opts.observe_feed_forward)).size
    env_meta = policy.meta.get("env") or {}
    if policy.obs_size != n_obs:
        fixes = []  # what makes the run's layout the file's, entry by entry
        for key in LAYOUT_FLAGS:  # a file older than an entry was made without it
            made = bool(env_meta.get(key))
            if made != bool(getattr(opts, key)):
                fixes.append(f"--{'' if made else 'no-'}{key.replace('_', '-')}")
        if bool(env_meta.get("observe_reference_mode")) != mode:
            fixes.append("--timed-fraction 0" if mode else "--timed-fraction F")
        hint = f" (it was made for another layout; the run needs {' '.join(fixes)})" if fixes else ""
        return f"it takes observations of size {policy.obs_size}, the run's are {n_obs}{hint}"
    if policy.action_size != ACTION_SIZE:
        return f"it outputs {policy.action_size} actions, the run's action space has {ACTION_SIZE}"
    hidden = [w.shape[0] for w in policy.weights[:-1]]
    if hidden != list(opts.net_arch):
        return f"its hidden layers are {hidden}, the run's --net-arch is {list(opts.net_arch)}"
    if policy.activation != opts.activation:
        return f"its activation is {policy.activation}, the run's --activation is {opts.activation}"
    if env_meta.get("action_mode") not in (None, opts.action_mode):
        return f"it was made for action mode {env_meta['action_mode']!r}, the run's is {opts.action_mode!r}"
    differ = vehicles_differ(policy, opts.vehicle)
    if differ:
        return f"it was made for vehicle {differ[0]!r}, the run's --vehicle is {opts.vehicle!r}"
    for key in LAYOUT_FLAGS:
        if env_meta.get(key) is not None and bool(env_meta[key]) != bool(getattr(opts, key)):
            return f"it was made with {key}={env_meta[key]}, the run has {bool(getattr(opts, key))}"
    if (policy.obs_mean is not None) != bool(opts.norm_obs):
        return ("it has observation statistics but the run has --no-norm-obs" if policy.obs_mean is not None
                else "it has no observation statistics but the run normalises observations (--norm-obs)")
    if policy.obs_mean is not None and policy.obs_clip != opts.clip_obs:
        return f"its observation clip is {policy.obs_clip}, the run's --clip-obs is {opts.clip_obs}"
    return None


def load_init_policy(model, vecnorm, policy, log_std: float | None = DEFAULT_INIT_LOG_STD,
                     obs_count: float = DEFAULT_INIT_OBS_COUNT) -> None:
    """Copy an :class:`MLPPolicy`'s layers into SB3 PPO's actor (policy_net's Linear layers,
    then action_net), its observation statistics into ``vecnorm.obs_rms`` (credited with
    ``obs_count`` samples, so they drift by about steps / (obs_count + steps)) and fill the
    actor's log std with ``log_std``.
    The architecture must match (see :func:`init_policy_problem`); raises ValueError if not."""
    import numpy as np
    import torch

    sb3 = model.policy
    linears = [m for m in sb3.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [sb3.action_net]
    shapes = [tuple(m.weight.shape) for m in linears]
    if shapes != [w.shape for w in policy.weights]:
        raise ValueError(f"policy layers {[w.shape for w in policy.weights]} do not fit the actor's {shapes}")
    with torch.no_grad():
        for m, w, b in zip(linears, policy.weights, policy.biases):
            m.weight.copy_(torch.as_tensor(w, dtype=m.weight.dtype))
            m.bias.copy_(torch.as_tensor(b, dtype=m.bias.dtype))
        if log_std is not None:
            sb3.log_std.fill_(float(log_std))
    if policy.obs_mean is not None:
        if vecnorm is None or not getattr(vecnorm, "norm_obs", False):
            raise ValueError("the policy has observation statistics but the run does not normalise observations")
        vecnorm.obs_rms.mean = np.array(policy.obs_mean, dtype=np.float64)
        vecnorm.obs_rms.var = np.array(policy.obs_var, dtype=np.float64)
        vecnorm.obs_rms.count = float(obs_count)
        vecnorm.epsilon = policy.obs_epsilon
    elif vecnorm is not None and getattr(vecnorm, "norm_obs", False):
        raise ValueError("the policy has no observation statistics but the run normalises observations")

"""Behaviour cloning of the classical controller (DAgger), a warm start for PPO.

:class:`quad_envs.agents.baseline.BaselineController` already beats the reference's Table II; PPO
from scratch learns slowly. This module clones the controller into the MLP that PPO trains
(128-256-128 ELU, observation normalisation as SB3's ``VecNormalize``), so that
``quadtrack-train --init-policy bc.npz`` starts from a policy that already flies::

    from quad_envs.agents.imitation import behaviour_clone
    policy = behaviour_clone("train", rounds=3, seed=0)     # a quad_envs.benchmark.policy_file.MLPPolicy
    policy.save("bc.npz")

or ``quadtrack-train imitate --out bc.npz`` (agents/train.py). The steps:

1. :func:`collect_dagger` flies the CPU env. At every step it records the observation and the
   expert's action there; it *executes* the expert's action with probability ``beta``, else
   the learner's (DAgger), plus temporally correlated Gaussian noise so that the data also
   covers states a little off the expert's path. The expert reads the same observation
   through the env's :class:`~quad_envs.task.observation.ObsLayout` (it ignores the previous
   target that ``observe_previous_target`` adds, which it reconstructs from memory) and is
   reset at every episode start.
2. :func:`fit_mlp` regresses the (clipped) expert actions on the observations, normalised
   with the data's mean and variance (stored as the policy's ``obs_mean`` / ``obs_var``,
   clip 10, epsilon 1e-8: the convention of ``VecNormalize``), by mean squared error with a
   linear output layer (SB3's action mean).
3. :func:`behaviour_clone` alternates: collect (expert + noise), fit, collect with the learner
   in the loop, refit on everything gathered so far.

torch is imported inside the functions that need it; ``import quad_envs`` stays free of it.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

from quad_envs.agents.options import TrainOptions
from quad_envs.benchmark.policy_file import OBS_CLIP, OBS_EPSILON, MLPPolicy

DEFAULT_HIDDEN = TrainOptions.net_arch
"""PPO's policy MLP (report Table I; agents/train.py's ``--net-arch``)."""
NOISE_SCALE = np.array([1.0, 1.0, 0.5, 0.5])
"""Relative action noise per entry (roll rate, pitch rate, yaw rate, thrust): yaw does not
matter to the task and thrust noise moves the drone most."""


def _beta_for(schedule, episode: int, n_episodes: int) -> float:
    """``schedule``: a number, a sequence per episode (last entry repeated), or a callable
    ``(episode, n_episodes) -> beta``."""
    if callable(schedule):
        beta = schedule(episode, n_episodes)
    elif isinstance(schedule, (int, float)):
        beta = schedule
    else:
        seq = list(schedule)
        if not seq:
            raise ValueError("beta_schedule is empty")
        beta = seq[min(episode, len(seq) - 1)]
    beta = float(beta)
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta}")
    return beta


class DaggerActor:
    """The policy flown while collecting: at each call it records the observation and the
    expert's (clean) action there, then returns the expert's action with probability ``beta``,
    else the learner's, plus AR(1) exploration noise, clipped to [-1, 1]. ``reset()`` starts an
    episode: it draws the episode's noise std from [0, action_noise] and resets both policies."""

    def __init__(self, expert, learner, rng, action_noise: float, noise_correlation: float):
        self.expert, self.learner, self.rng = expert, learner, rng
        self.action_noise, self.noise_correlation = float(action_noise), float(noise_correlation)
        self.innovation = math.sqrt(1.0 - noise_correlation**2)
        self.beta = 1.0
        self.observations: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self.expert_steps = 0
        self._sigma = None
        self._noise = np.zeros(4)

    def reset(self) -> None:
        rng = self.rng
        self._sigma = rng.uniform(0.0, self.action_noise) * NOISE_SCALE if self.action_noise > 0 else None
        self._noise = np.zeros(4)
        for policy in (self.expert, self.learner):
            if hasattr(policy, "reset"):
                policy.reset()

    def __call__(self, obs) -> np.ndarray:
        a_exp = np.asarray(self.expert(obs), dtype=np.float32)
        self.observations.append(obs)
        self.labels.append(a_exp)
        if self.learner is None or self.beta >= 1.0 or self.rng.random() < self.beta:
            a = a_exp.astype(np.float64)
            self.expert_steps += 1
        else:
            a = np.asarray(self.learner(obs), dtype=np.float64)
        if self._sigma is not None:
            self._noise = (self.noise_correlation * self._noise
                           + self.innovation * self.rng.normal(0.0, 1.0, 4) * self._sigma)
            a = a + self._noise
        return np.clip(a, -1.0, 1.0)


def collect_dagger(
    trajectories="train",
    episodes_per_trajectory: int = 1,
    beta_schedule=1.0,
    action_noise: float = 0.1,
    reset_noise: float = 0.05,
    seed: int = 0,
    observe_previous_target: bool = True,
    observe_error_integral: bool = False,
    observe_previous_action: bool = False,
    max_steps: int | None = None,
    learner: Callable | None = None,
    noise_correlation: float = 0.9,
    expert=None,
    stats: dict | None = None,
    vehicle: str = "crazyflie",
) -> tuple[np.ndarray, np.ndarray]:
    """Fly every trajectory ``episodes_per_trajectory`` times; return (obs (N, n), actions (N, 4)).

    Args:
        trajectories: what :func:`quad_envs.runtimes.cpu_env.resolve_trajectories` accepts ("train", ...).
        beta_schedule: probability of executing the expert's action at a step (the rest: the
            learner's). A number, a sequence per episode (last entry repeated) or a callable
            ``(episode, n_episodes) -> beta``; without a ``learner`` the expert always acts.
        action_noise: std of the exploration noise added to the executed action (labels are
            always the clean expert action). Each episode draws its own std uniformly from
            ``[0, action_noise]`` so that clean and perturbed flights are both in the data; the
            noise is AR(1) with coefficient ``noise_correlation`` per step (0: white), scaled
            per entry by :data:`NOISE_SCALE`.
        reset_noise: the env's start-state perturbation (m; see QuadTrackEnv).
        observe_previous_target: the learner's observation (22 numbers with 3 targets) or
            the reference's 19; the expert always gets the reference's.
        observe_error_integral, observe_previous_action: the further entries of the env's
            observation (``quadtrack-train``'s options of the same names; the recipe has both):
            the learner sees them, the expert reads past them.
        max_steps: episode step limit (None: the env's, 1600).
        learner: a callable on the full observation (e.g. an :class:`MLPPolicy`).
        expert: the controller (default ``BaselineController.from_env_config(env.config)``).
        stats: if a dict, receives counts (episodes, completed, crashed, steps, seconds).
        vehicle: the vehicle flown (a built-in name or an MJCF path); the expert is tuned for it.

    Episode ``k`` of trajectory ``i`` resets with seed ``seed + 1000 i + k``: deterministic.
    """
    from quad_envs.agents.baseline import BaselineController
    from quad_envs.benchmark.evaluate import episode_steps, start_episode
    from quad_envs.dataset import resolve_trajectories
    from quad_envs.runtimes.cpu_env import QuadTrackEnv
    episodes_per_trajectory = int(episodes_per_trajectory)
    if episodes_per_trajectory < 1:
        raise ValueError(f"episodes_per_trajectory must be >= 1, got {episodes_per_trajectory}")
    if not 0.0 <= noise_correlation < 1.0:
        raise ValueError(f"noise_correlation must be in [0, 1), got {noise_correlation}")
    specs = resolve_trajectories(trajectories)
    env = QuadTrackEnv(trajectories=specs, reset_noise=reset_noise, max_steps=max_steps,
                       observe_previous_target=observe_previous_target, observe_error_integral=observe_error_integral,
                       observe_previous_action=observe_previous_action, vehicle=vehicle)
    if expert is None:
        expert = BaselineController.from_env_config(env.config)
    actor = DaggerActor(expert, learner, np.random.default_rng(seed), action_noise, noise_correlation)
    n_episodes = len(specs) * episodes_per_trajectory
    counts = {"episodes": 0, "completed": 0, "crashed": 0, "steps": 0, "expert_steps": 0}
    t0 = time.perf_counter()
    try:
        episode = 0
        for i, spec in enumerate(specs):
            for k in range(episodes_per_trajectory):
                actor.beta = _beta_for(beta_schedule, episode, n_episodes) if learner is not None else 1.0
                obs = start_episode(env, actor, spec, seed + 1000 * i + k)
                for step in episode_steps(env, actor, obs, spec):
                    pass
                counts["completed"] += step.completed
                counts["crashed"] += step.terminated and not step.completed
                counts["episodes"] += 1
                episode += 1
    finally:
        env.close()
    obs_buf, act_buf = actor.observations, actor.labels
    counts["expert_steps"] = actor.expert_steps
    counts["steps"] = len(obs_buf)
    counts["seconds"] = round(time.perf_counter() - t0, 2)
    if stats is not None:
        stats.update(counts)
    return np.asarray(obs_buf, dtype=np.float32), np.asarray(act_buf, dtype=np.float32)


def fit_mlp(
    obs,
    actions,
    hidden: Sequence[int] = DEFAULT_HIDDEN,
    activation: str = "elu",
    epochs: int = 30,
    lr: float = 1e-3,
    seed: int = 0,
    batch_size: int = 1024,
    weight_decay: float = 0.0,
    standardize_targets: bool = True,
    init: MLPPolicy | None = None,
    val_fraction: float = 0.0,
    torch_threads: int | None = 1,
    meta: dict | None = None,
    history: list | None = None,
) -> MLPPolicy:
    """Regress ``actions`` (clipped to [-1, 1]) on ``obs`` with an MLP; return an MLPPolicy.

    Inputs are normalised with the data's mean and variance (stored in the policy, clip 10,
    epsilon 1e-8); the output layer is linear, as SB3's action mean; the MLPPolicy clips its
    output to [-1, 1]. Adam with a cosine learning-rate decay to lr / 30 over ``epochs``.
    ``init`` continues from that policy's weights and keeps its normalisation (its
    architecture must match) instead of a fresh initialisation.
    ``standardize_targets`` weights each action entry's squared error by 1 / its variance in
    the data (floored at 1e-4): the collective thrust varies ~30 times less than the roll and
    pitch rates but matters as much, and would be fitted poorly by a plain MSE.
    ``val_fraction`` holds out that share of the samples; each epoch appends
    ``{"epoch", "train_loss", "val_loss", "val_mse"}`` to ``history`` when given (losses
    weighted, MSE plain).
    """
    import torch

    obs = np.asarray(obs, dtype=np.float64)
    actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    if obs.ndim != 2 or actions.ndim != 2 or len(obs) != len(actions) or len(obs) < 2:
        raise ValueError(f"fit_mlp needs obs (N, n) and actions (N, m) with N >= 2, got {obs.shape} and {actions.shape}")
    if not (np.isfinite(obs).all() and np.isfinite(actions).all()):
        raise ValueError("fit_mlp: non-finite observations or actions")
    if torch_threads:
        torch.set_num_threads(int(torch_threads))
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if init is not None and init.obs_mean is not None:  # keep the inputs the weights were fitted on
        mean, var = init.obs_mean, init.obs_var
    else:
        mean, var = obs.mean(axis=0), obs.var(axis=0)
    x_all = np.clip((obs - mean) / np.sqrt(var + OBS_EPSILON), -OBS_CLIP, OBS_CLIP)
    order = rng.permutation(len(obs))
    n_val = int(round(val_fraction * len(obs))) if val_fraction > 0 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]

    from quad_envs.agents.nets import torch_activation

    act = torch_activation(activation)
    sizes = [obs.shape[1], *[int(h) for h in hidden], actions.shape[1]]
    layers: list = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(act())
    net = torch.nn.Sequential(*layers)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    if init is not None:
        if [w.shape for w in init.weights] != [tuple(m.weight.shape) for m in linears] or init.activation != activation:
            raise ValueError("fit_mlp: init's architecture differs from the one asked for")
        with torch.no_grad():
            for m, w, b in zip(linears, init.weights, init.biases):
                m.weight.copy_(torch.as_tensor(w, dtype=torch.float32))
                m.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
    else:  # a small last layer, like SB3's action_net (orthogonal, gain 0.01): start near 0
        with torch.no_grad():
            linears[-1].weight.mul_(0.1)
            linears[-1].bias.zero_()

    x = torch.as_tensor(x_all, dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    x_tr, y_tr = x[train_idx], y[train_idx]
    if standardize_targets:
        w_loss = torch.as_tensor(1.0 / np.maximum(actions.var(axis=0), 1e-4), dtype=torch.float32)
    else:
        w_loss = torch.ones(actions.shape[1])
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    n_batches = max(1, math.ceil(len(train_idx) / batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs * n_batches), eta_min=lr / 30)
    gen = torch.Generator().manual_seed(seed)
    for epoch in range(int(epochs)):
        perm = torch.randperm(len(train_idx), generator=gen)
        total = 0.0
        for j in range(n_batches):
            idx = perm[j * batch_size : (j + 1) * batch_size]
            loss = torch.mean((net(x_tr[idx]) - y_tr[idx]) ** 2 * w_loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        if history is not None:
            entry = {"epoch": epoch + 1, "train_loss": total / len(train_idx)}
            if n_val:
                with torch.no_grad():
                    err = (net(x[val_idx]) - y[val_idx]) ** 2
                    entry["val_loss"] = float(torch.mean(err * w_loss))
                    entry["val_mse"] = float(torch.mean(err))
            history.append(entry)
    weights = [m.weight.detach().numpy().copy() for m in linears]
    biases = [m.bias.detach().numpy().copy() for m in linears]
    return MLPPolicy(weights, biases, activation, mean, var, obs_clip=OBS_CLIP, obs_epsilon=OBS_EPSILON,
                     meta=meta)


def action_mse(policy: Callable, obs, actions) -> float:
    """Mean squared difference between ``policy(obs)`` and (clipped) ``actions``."""
    pred = np.asarray(policy(np.asarray(obs, dtype=np.float64)), dtype=np.float64)
    return float(np.mean((pred - np.clip(np.asarray(actions, dtype=np.float64), -1, 1)) ** 2))


DEFAULT_BETAS = (1.0, 0.7, 0.5, 0.3, 0.2, 0.1)
"""beta per round: round 0 is the expert (plus noise) alone (there is no learner yet), later
rounds let the learner fly more and more of the steps."""


def behaviour_clone(
    trajectories="train",
    rounds: int = 6,
    episodes_per_trajectory: int = 2,
    dagger_episodes_per_trajectory: int = 1,
    betas: Sequence[float] = DEFAULT_BETAS,
    action_noise: float = 0.1,
    reset_noise: float = 0.05,
    noise_correlation: float = 0.9,
    seed: int = 0,
    observe_previous_target: bool = True,
    observe_error_integral: bool = False,
    observe_previous_action: bool = False,
    max_steps: int | None = 2400,
    hidden: Sequence[int] = DEFAULT_HIDDEN,
    activation: str = "elu",
    epochs: int = 60,
    refit_epochs: int | None = 40,
    lr: float = 2e-3,
    batch_size: int = 1024,
    torch_threads: int | None = 1,
    vehicle: str = "crazyflie",
    log: Callable[[str], None] | None = print,
) -> MLPPolicy:
    """DAgger on ``trajectories``: ``rounds`` collect-fit rounds; return the last fit.

    The defaults take about 4-6 minutes on the 30 train trajectories on 2 (shared) CPU cores:
    ~190k samples, about a third of the time in the env and the controller, the rest fitting.

    Round 0 flies the expert with noise (``episodes_per_trajectory`` episodes per trajectory)
    and fits from scratch for ``epochs``; round r >= 1 flies ``dagger_episodes_per_trajectory``
    episodes with beta ``betas[r]`` (the last entry repeated) and the current learner, then
    refits on the aggregate, continuing from the previous weights for ``refit_epochs``
    (``None``: ``epochs``). Episodes are capped at ``max_steps`` (2400: a noisy flight that
    misses waypoints still reaches the end of long trajectories). The policy's meta records
    the env it expects and the data.
    """
    rounds = int(rounds)
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    say = log or (lambda _msg: None)
    t0 = time.perf_counter()
    data_obs: list[np.ndarray] = []
    data_act: list[np.ndarray] = []
    policy: MLPPolicy | None = None
    round_info: list[dict] = []
    for r in range(rounds):
        beta = float(betas[min(r, len(betas) - 1)]) if r else 1.0
        stats: dict = {}
        obs, act = collect_dagger(
            trajectories,
            episodes_per_trajectory=episodes_per_trajectory if r == 0 else dagger_episodes_per_trajectory,
            beta_schedule=beta,
            action_noise=action_noise,
            reset_noise=reset_noise,
            seed=seed + 100_000 * r,
            observe_previous_target=observe_previous_target,
            observe_error_integral=observe_error_integral,
            observe_previous_action=observe_previous_action,
            max_steps=max_steps,
            learner=policy if r else None,
            noise_correlation=noise_correlation,
            stats=stats,
            vehicle=vehicle,
        )
        data_obs.append(obs)
        data_act.append(act)
        if policy is not None:
            stats["learner_mse_on_new_data"] = round(action_mse(policy, obs, act), 6)
        t_fit = time.perf_counter()
        policy = fit_mlp(
            np.concatenate(data_obs), np.concatenate(data_act), hidden=hidden, activation=activation,
            epochs=epochs if r == 0 or refit_epochs is None else refit_epochs, lr=lr, seed=seed + r,
            batch_size=batch_size, init=policy, torch_threads=torch_threads,
        )
        stats.update(beta=beta, fit_seconds=round(time.perf_counter() - t_fit, 2),
                     samples_total=int(sum(len(o) for o in data_obs)))
        stats["train_mse"] = round(action_mse(policy, obs, act), 6)
        round_info.append(stats)
        say(f"[imitation] round {r + 1}/{rounds}: beta {beta:.2f}, {stats['episodes']} episodes "
            f"({stats['completed']} completed, {stats['crashed']} crashed), {stats['steps']:,} steps in "
            f"{stats['seconds']:.0f} s; fit on {stats['samples_total']:,} samples in {stats['fit_seconds']:.0f} s"
            + (f"; learner MSE on the new data before refit {stats['learner_mse_on_new_data']:.4f}"
               if "learner_mse_on_new_data" in stats else ""))
    from quad_envs.dataset import resolve_trajectories
    from quad_envs.task.config import TaskConfig
    from quad_envs.task.model import vehicle_record

    policy.meta = {
        "env": {
            "observe_previous_target": bool(observe_previous_target),
            "observe_error_integral": bool(observe_error_integral),
            "observe_previous_action": bool(observe_previous_action),
            "n_targets": TaskConfig().n_targets,
            "action_mode": "ctbr",  # collect_dagger's env: the default action mode
            "trajectories": resolve_trajectories(trajectories),
            "reset_noise": reset_noise,
            "vehicle": vehicle,
            "vehicle_sha256": vehicle_record(vehicle)["sha256"],
        },
        "source": {
            "kind": "dagger",
            "expert": "quad_envs.agents.baseline.BaselineController",
            "samples": int(sum(len(o) for o in data_obs)),
            "rounds": rounds,
            "betas": [r["beta"] for r in round_info],
            "episodes_per_trajectory": episodes_per_trajectory,
            "dagger_episodes_per_trajectory": dagger_episodes_per_trajectory,
            "action_noise": action_noise,
            "noise_correlation": noise_correlation,
            "epochs": epochs,
            "refit_epochs": refit_epochs,
            "lr": lr,
            "seed": seed,
            "wall_s": round(time.perf_counter() - t0, 1),
            "round_stats": round_info,
        },
    }
    return policy


__all__ = ["DEFAULT_HIDDEN", "action_mse", "behaviour_clone", "collect_dagger", "fit_mlp"]

"""The benchmark's evaluation loop on the CPU env."""

from __future__ import annotations
import math
import os
from typing import Any, Iterator, Mapping, NamedTuple
import numpy as np
from quad_envs import dataset
from quad_envs.benchmark.results import EpisodeResult, TrajectoryResult, polyline_distance
from quad_envs.benchmark.policies import check_policy_action, load_policy_spec, policy_env_kwargs, vehicle_mismatch
from quad_envs.benchmark.procedural_set import member as procedural_member, member_index, member_specs, parse_set_spec
from quad_envs.benchmark.provenance import config_dict
from quad_envs.dataset.procedural import PROCEDURAL
from quad_envs.runtimes.pools import check_flyable, flyable_pool
from quad_envs.task.config import make_config

CONFIG_BUILT_POLICIES = ("baseline", "baseline_timed")
"""Named policies built from the env's config (the classical controllers: vehicle, layout, mode)."""


def _resolve_specs(trajectories, task) -> list[str]:
    """Entries to fly; a tag leaves out (with a warning) what the task cannot fly, see
    :func:`quad_envs.runtimes.pools.flyable_pool`; ``"procedural:N"`` gives the N member specs of
    the procedural test set (:mod:`quad_envs.benchmark.procedural_set`)."""

    def resolve_trajectories(item):
        return expand_procedural(item) or flyable_pool(item, task)[0]

    if isinstance(trajectories, (dataset.Trajectory, os.PathLike)):
        trajectories = [trajectories]
    if isinstance(trajectories, str) or trajectories is None:
        return resolve_trajectories(trajectories)
    specs: list = []
    for item in trajectories:
        if isinstance(item, os.PathLike):
            specs.append(dataset.path_spec(item))
        elif isinstance(item, dataset.Trajectory):
            raise TypeError("pass trajectories by dataset name or CSV path, not Trajectory objects")
        else:
            specs.extend(resolve_trajectories(item))
    if not specs:
        raise ValueError("no trajectories selected")
    return specs


def expand_procedural(item) -> list[str] | None:
    """The member specs of ``"procedural:N"`` (or of one member ``"procedural#k"``); None for
    another spec. The bare ``"procedural"`` (a new path at every reset) is refused: a benchmark
    flies a fixed set."""
    if item == PROCEDURAL:
        raise ValueError("'procedural' draws a new random path at every reset (a training option); "
                         "the benchmark flies the fixed procedural test set: procedural:N, e.g. procedural:100")
    if member_index(item) is not None:
        return [item]
    n = parse_set_spec(item)
    return None if n is None else member_specs(n)


def load_spec(spec) -> dataset.Trajectory:
    """The trajectory of a resolved spec: a procedural test-set member, a dataset name or a CSV."""
    k = member_index(spec)
    return procedural_member(k) if k is not None else dataset.load(spec)


def _make_env(spec: str, reset_noise: float, env_kwargs: Mapping[str, Any]):
    """``QuadTrackEnv(trajectory=spec, ...)`` for a dataset name. A CSV path goes in as a pool of
    one and is selected at reset (``trajectory=<path>`` is refused by the env, which re-loads the
    trajectory by its name, the file stem); reset options choose it without drawing from the
    env's random stream, so both give identical episodes."""
    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    if spec in dataset.names():
        return QuadTrackEnv(trajectory=spec, reset_noise=reset_noise, **env_kwargs)
    if member_index(spec) is not None:  # a procedural test path: flown as the Trajectory itself
        return QuadTrackEnv(trajectory=load_spec(spec), reset_noise=reset_noise, **env_kwargs)
    return QuadTrackEnv(trajectories=[spec], reset_noise=reset_noise, **env_kwargs)


class EpisodeStep(NamedTuple):
    """One step of :func:`episode_steps`: the action taken and what ``env.step`` returned."""

    action: np.ndarray
    obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict

    @property
    def completed(self) -> bool:
        return bool(self.info.get("completed", False))

    @property
    def ended(self) -> bool:
        return self.completed or bool(self.terminated) or bool(self.truncated)


def start_episode(env, policy, spec, seed: int, domain_params=None):
    """Reset ``policy`` (when it has ``reset()``) and ``env`` on trajectory ``spec`` (with this DR draw
    when ``domain_params`` is given, the env's reset option); the first observation."""
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    options = {"trajectory": spec} if domain_params is None else {"trajectory": spec, "domain_params": domain_params}
    obs, _ = env.reset(seed=seed, options=options)
    return obs


def episode_steps(env, policy, obs, name: str = "the trajectory", validate: bool = False) -> Iterator[EpisodeStep]:
    """The episode loop shared by the benchmark and the agents (imitation): act on ``obs``,
    step, yield, until completion (the last waypoint reached; the drone is not flown on),
    termination (a crash) or truncation (the step limit). ``validate`` refuses a non-finite
    first action; every action must have shape (4,)."""
    steps = 0
    while True:
        action = check_policy_action(policy(obs.copy()), name)
        if validate and steps == 0 and not np.isfinite(action).all():
            raise ValueError(f"policy returned a non-finite action {action.tolist()} on {name}")
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        step = EpisodeStep(action, obs, reward, bool(terminated), bool(truncated), info)
        yield step
        if step.ended:
            return


def _run_episode(env, policy, spec: str, seed: int, name: str, validate: bool) -> EpisodeResult:
    obs = start_episode(env, policy, spec, seed)
    points = np.asarray(env.trajectory.points)
    errors, speeds, positions = [], [], [np.array(env.state().pos, dtype=np.float64)]
    nonfinite = 0
    steps = 0
    for step in episode_steps(env, policy, obs, name, validate):
        steps += 1
        info = step.info
        nonfinite += bool(info.get("nonfinite_action", False))
        errors.append(100.0 * info["tracking_error"])
        speeds.append(info["speed"])
        positions.append(np.array(env.state().pos, dtype=np.float64))
    completed = step.completed
    crashed = step.terminated and not completed
    truncated = step.truncated and not (completed or step.terminated)
    pos = np.asarray(positions)
    if not np.isfinite(pos).all():  # a non-finite state ends the episode; keep the traces usable
        pos = np.where(np.isfinite(pos), pos, np.nan)
    dist = 100.0 * polyline_distance(np.nan_to_num(pos[1:], nan=0.0), points)
    dist = np.where(np.isfinite(pos[1:]).all(axis=1), dist, np.inf)
    return EpisodeResult(
        seed=int(seed), steps=steps, completed=completed, crashed=crashed, truncated=truncated,
        tracking_error_cm=np.asarray(errors, dtype=np.float64), polyline_distance_cm=dist,
        speed=np.asarray(speeds, dtype=np.float64), positions=pos, nonfinite_actions=int(nonfinite),
    )


def evaluate(policy, trajectories="common", episodes: int = 1, seed: int = 0, reset_noise: float = 0.0,
             env_kwargs: Mapping[str, Any] | None = None, trust_checkpoint: bool = False,
             allow_vehicle_mismatch: bool = False) -> list[TrajectoryResult]:
    """Fly ``policy`` on each trajectory for ``episodes`` episodes on the CPU env.

    Args:
        policy: a callable obs (19,) -> action (4,), a path to a ``.npz`` policy file,
            ``"baseline"``, ``"baseline_timed"`` (both built from each env's config:
            :data:`CONFIG_BUILT_POLICIES`), another named policy or ``"pretrained"`` (a ``.zip`` SB3 checkpoint needs
            ``trust_checkpoint=True``). A policy with a ``reset()`` method has it called at
            the start of every episode. A policy file (or a loaded policy with a ``meta``
            dict) whose ``meta["env"]`` records ``action_mode``, ``n_targets`` or
            ``observe_previous_target`` is flown on envs built with those settings (see
            :func:`policy_env_kwargs`); ``env_kwargs`` given here win over them.
        trajectories: what :func:`quad_envs.runtimes.cpu_env.resolve_trajectories` accepts: a tag
            ("common", "all", ...), a dataset name, a CSV path, ``"procedural:N"`` (the first N
            paths of the procedural test set), or a list of those.
        episodes: episodes per trajectory; episode k uses ``seed + k``.
        reset_noise: start-state perturbation (see :class:`quad_envs.task.config.TaskConfig`).
        env_kwargs: more keywords for :class:`quad_envs.runtimes.cpu_env.QuadTrackEnv` (e.g. ``max_steps``,
            ``config``); not ``trajectory``, ``trajectories`` or ``reset_noise``.
        trust_checkpoint: allow a ``.zip`` SB3 checkpoint (unpickled: only for trusted files).
        allow_vehicle_mismatch: fly a policy file on another vehicle than the one its ``meta``
            records (``env_kwargs["vehicle"]``, default crazyflie); refused with a ValueError
            otherwise (see :func:`quad_envs.benchmark.policies.vehicle_mismatch`).

    Returns one :class:`TrajectoryResult` per trajectory, in order; ``.to_row()`` gives its
    JSON row, :func:`to_json` / :func:`to_markdown` / :func:`plot_results` the reports.

    An episode ends at the first of: completion (the last waypoint reached; the drone is not
    flown on, so hovering at the end does not bias the error), termination (a crash) or
    truncation (the step limit). Deterministic given the seed for a deterministic policy.

    Raises ValueError if the policy's first action is not a finite array of shape (4,).
    """
    episodes = int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    reset_noise = float(reset_noise)
    if not (math.isfinite(reset_noise) and reset_noise >= 0.0):
        raise ValueError(f"reset_noise must be a finite number >= 0, got {reset_noise}")
    env_kwargs = dict(env_kwargs or {})
    clash = {"trajectory", "trajectories", "reset_noise"} & set(env_kwargs)
    if clash:
        raise ValueError(f"env_kwargs may not set {sorted(clash)}: use evaluate()'s own arguments")
    task = make_config(env_kwargs.get("config")).task
    specs = _resolve_specs(trajectories, task)
    # Fail early on a bad name or file, or one the task's rules make unflyable.
    loaded = [check_flyable(load_spec(s), task) for s in specs]

    act = None
    if not (isinstance(policy, str) and policy in CONFIG_BUILT_POLICIES):
        act, _ = load_policy_spec(policy, None, trust_checkpoint)
        env_kwargs = {**policy_env_kwargs(act), **env_kwargs}
        problem = vehicle_mismatch(act, make_config(env_kwargs.get("config"), vehicle=env_kwargs.get("vehicle")).vehicle)
        if problem and not allow_vehicle_mismatch:
            raise ValueError(problem)
    results: list[TrajectoryResult] = []
    used: dict[str, int] = {}
    for spec, traj in zip(specs, loaded):
        env = _make_env(spec, reset_noise, env_kwargs)
        try:
            if act is None:
                act, _ = load_policy_spec(policy, env.config, trust_checkpoint)
            name = traj.name
            used[name] = used.get(name, 0) + 1
            if used[name] > 1:  # two CSVs with the same stem, or a name given twice
                name = f"{name}_{used[name]}"
            flown = traj if member_index(spec) is not None else spec  # reset options take either
            eps = tuple(_run_episode(env, act, flown, seed + k, name, validate=True) for k in range(episodes))
            complexity = {m: dataset.complexity(traj.points, m) for m in dataset.COMPLEXITY_METHODS}
            options = config_dict({"reset_noise": reset_noise, **env_kwargs})
            results.append(TrajectoryResult(name=name, spec=str(spec), points=np.array(traj.points), tags=traj.tags,
                                            ctrl_dt=env.ctrl_dt, episodes=eps, complexity=complexity,
                                            env_options=options, env_config=config_dict(env.config),
                                            vehicle=env.vehicle))
        finally:
            env.close()
    return results

"""The QuadTrack benchmark: evaluate any policy on a set of trajectories, compare with the
reference report's Table II, write JSON / markdown / pictures. CLI: ``quadtrack-bench``.

Python::

    from quad_envs.benchmark import evaluate, to_markdown, write_json
    results = evaluate("baseline", "common", episodes=3, seed=0)   # or a callable, or a .npz path
    print(to_markdown(results))
    write_json(results, "out/bench.json")

Command line::

    quadtrack-bench --policy policy.npz --trajectories common --episodes 3 \\
        --json out/bench.json --markdown out/bench.md --plots out/plots

A policy is any callable ``obs (19,) -> action (4,)`` in the env's CTBR action space, a path to
a weights-only policy file (``.npz``, :mod:`quad_envs.benchmark.policy_file`), ``"baseline"`` (the classical
controller of :mod:`quad_envs.agents.baseline`) or ``"pretrained"``. A policy file is flown on envs
built with the settings its meta records (``action_mode``, ``n_targets``,
``observe_previous_target``: e.g. 22-number observations for a policy trained with
``--observe-previous-target``). A Stable-Baselines3 ``.zip``
checkpoint is unpickled when loaded, so it is accepted only with ``trust_checkpoint=True``
(``--trust-checkpoint``). See docs/benchmark.md for the metric definitions.
"""

from __future__ import annotations

from quad_envs.benchmark.results import PROG, TABLE_II, ROW_FIELDS, SPECIAL_POLICIES, UntrustedCheckpointError, EpisodeResult, TrajectoryResult, polyline_distance, spearman, summarize
from quad_envs.benchmark.policies import SB3Policy, load_policy_spec, POLICY_ENV_KEYS, policy_env_kwargs
from quad_envs.benchmark.evaluate import evaluate
from quad_envs.benchmark.report import to_rows, to_json, write_json, to_markdown, write_markdown
from quad_envs.benchmark.plots import plot_results
from quad_envs.benchmark.cli import build_parser, main

__all__ = ['PROG', 'TABLE_II', 'ROW_FIELDS', 'SPECIAL_POLICIES', 'UntrustedCheckpointError', 'EpisodeResult', 'TrajectoryResult', 'polyline_distance', 'spearman', 'summarize', 'SB3Policy', 'load_policy_spec', 'POLICY_ENV_KEYS', 'policy_env_kwargs', 'evaluate', 'to_rows', 'to_json', 'write_json', 'to_markdown', 'write_markdown', 'plot_results', 'build_parser', 'main']

"""``quadtrack-bench``: the benchmark's command line."""

from __future__ import annotations
import argparse
import sys
import warnings
from typing import Sequence
from quad_envs import dataset
from quad_envs._cli import OneLineParser, comma_items
from quad_envs.benchmark.results import PROG
from quad_envs.benchmark.policies import load_policy_spec, policy_env_kwargs, policy_vehicle
from quad_envs.benchmark.evaluate import evaluate, expand_procedural
from quad_envs.benchmark.report import to_markdown, write_json, write_markdown
from quad_envs.benchmark.plots import plot_results
from quad_envs._files import atomic_write_text, check_output_path
from quad_envs._files import write_json as write_json_file
from quad_envs.benchmark.variants import (agility_markdown, agility_rows, agility_summary, parse_speeds, plot_agility,
                                         robustness_markdown)
from quad_envs.benchmark.provenance import benchmark_meta
from quad_envs.benchmark.leaderboard import main as tables_main

def _int_at_least(lo: int):
    """An argparse type: an integer >= lo, refused at parse time with a one-line message."""

    def parse(text: str) -> int:
        value = int(text)  # a ValueError reads "invalid int value: '...'"
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    parse.__name__ = "int"
    return parse


DEFAULT_SPEEDS = "1,2,3,4,5,6"
"""``--speeds`` of the timed mode when not given (m/s)."""


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(  # errors in one line, no usage block
        prog=PROG,
        description="Evaluate a policy on QuadTrack trajectories (CPU MuJoCo env) and compare with the "
                    "reference report's Table II. Prints a markdown table.",
        epilog="Compare result files: quadtrack-bench compare A.json B.json [--allow-mixed-versions]. "
               "Regenerate docs/leaderboard.md: quadtrack-bench leaderboard [--check]. "
               "Metrics and formats: docs/benchmark.md.",
    )
    p.add_argument("--policy", default="baseline",
                   help="PATH to a weights-only .npz policy file, 'baseline' (classical controller), "
                        "'baseline_timed' (the same, with a feed-forward tracking controller in the timed mode), "
                        "'pretrained' (the shipped PPO policy, trained from scratch), 'pretrained_timed' (the shipped PPO "
                        "policy for --reference-mode timed), 'bc_clone' (the behaviour clone of the "
                        "baseline) or "
                        "another installed named policy (default: baseline); a .zip SB3 checkpoint needs "
                        "--trust-checkpoint")
    p.add_argument("--trajectories", default="common",
                   help="comma-separated dataset names, or one tag (common, all, held_out, a family ...), "
                        "'procedural:N' (the first N paths of the procedural test set, e.g. procedural:100), or "
                        "'none' to fly only --trajectory-file entries (default: common)")
    p.add_argument("--trajectory-file", action="append", default=[], metavar="CSV",
                   help="your own trajectory CSV (header x,y,z); repeatable, added to the set")
    p.add_argument("--episodes", type=_int_at_least(1), default=1, help="episodes per trajectory (default 1)")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of episode 1; episode k uses seed + k - 1 (default 0)")
    p.add_argument("--reset-noise", type=float, default=0.0,
                   help="start-state perturbation, m (and m/s, rad/s, rad) uniform (default 0)")
    p.add_argument("--max-steps", type=_int_at_least(1), default=None, help="episode step limit (default: the env's, 1600)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON here")
    p.add_argument("--markdown", metavar="OUT", help="write the markdown table here")
    p.add_argument("--plots", metavar="DIR", help="write PNG pictures into this folder")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="allow loading a Stable-Baselines3 .zip checkpoint (it is unpickled: only for files you trust)")
    p.add_argument("--domain-randomization", choices=("train", "eval"), default=None,
                   help="fly each episode under a domain-randomisation draw; with --episodes K the table gives "
                        "mean and worst-case error and completion over K draws per trajectory")
    p.add_argument("--reference-mode", choices=("waypoints", "timed"), default="waypoints",
                   help="'timed': the target moves along the path at the commanded speed (default: waypoints)")
    p.add_argument("--speeds", default=None,
                   help="timed mode: comma-separated commanded speeds, m/s; gives an agility table and, with "
                        "--plots, agility.png (default 1,2,3,4,5,6)")
    p.add_argument("--vehicle", default="crazyflie", metavar="NAME|MJCF",
                   help="the quadrotor flown: crazyflie, hummingbird, racer, or the path of your own MJCF in the "
                        "convention of docs/env.md (default: crazyflie)")
    p.add_argument("--allow-vehicle-mismatch", action="store_true",
                   help="fly a policy file on another vehicle than the one it was trained on (refused otherwise); "
                        "the result JSON records both")
    p.add_argument("--quiet", action="store_true", help="do not print the table")
    return p


def _trajectory_selection(text: str, files: Sequence[str]) -> list[str]:
    """Entries to fly. A named trajectory the env cannot fly is refused; one that only came
    with a tag is left out, with a note on stderr."""
    from quad_envs.runtimes.pools import flyable_pool
    from quad_envs.task.config import TaskConfig

    text = (text or "").strip()
    specs: list[str] = []
    if text.lower() != "none":
        try:
            items = comma_items(text)
        except ValueError:
            raise ValueError(f"--trajectories {text!r} has an empty entry (comma-separated names, or one tag)") from None
        for item in items:
            procedural = expand_procedural(item)
            if procedural is not None:
                specs.extend(procedural)
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                entries, skipped = flyable_pool(item, TaskConfig())
            specs.extend(entries)
            for name, reason in skipped.items():
                print(f"{PROG}: note: left out {name}: {reason}", file=sys.stderr)
    for f in files:
        dataset.read_csv(f)  # FileNotFoundError / ValueError with the line at fault
        specs.append(dataset.path_spec(f))  # a file, whatever its name
    if not specs:
        raise ValueError("no trajectories selected (--trajectories none and no --trajectory-file)")
    return specs


SUBCOMMANDS = ("compare", "leaderboard")
"""``quadtrack-bench compare A.json B.json`` and ``quadtrack-bench leaderboard``: see
:mod:`quad_envs.benchmark.leaderboard`. Without one of these words, the command evaluates."""


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        return tables_main(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a bad option (one line already printed)
        return int(exc.code or 0)
    try:
        for flag, value, folder in (("--json", args.json, False), ("--markdown", args.markdown, False),
                                    ("--plots", args.plots, True)):
            if value:  # before the evaluation: a bad output path fails at once
                check_output_path(value, flag, folder=folder)
        if args.speeds is not None:
            if args.reference_mode != "timed":
                raise ValueError("--speeds applies to --reference-mode timed only")
            parse_speeds(args.speeds)  # before the evaluation
        specs = _trajectory_selection(args.trajectories, args.trajectory_file)
        # Resolve the policy before flying, so a bad file fails at once.
        from quad_envs.task.config import make_config

        env_kwargs = {} if args.max_steps is None else {"max_steps": args.max_steps}
        if args.domain_randomization:
            env_kwargs["domain_randomization"] = args.domain_randomization
        if args.vehicle != "crazyflie":
            from quad_envs.task.model import load_model

            load_model(vehicle=args.vehicle)  # a bad name or file fails here, in one line
            env_kwargs["vehicle"] = args.vehicle
        # A named policy is built for the reference mode it flies (baseline_timed picks its controller by it).
        policy_config = make_config(**env_kwargs, reference_mode=args.reference_mode)
        policy, description = load_policy_spec(args.policy, policy_config, args.trust_checkpoint)
        vehicles = {} if policy_vehicle(policy) is None else {"policy_vehicle": policy_vehicle(policy)}
        if args.vehicle != "crazyflie":
            description = f"{description} on {args.vehicle}"
        if args.reference_mode == "timed":
            return _agility(args, policy, description, specs, env_kwargs, vehicles)
        results = evaluate(policy, specs, episodes=args.episodes, seed=args.seed, reset_noise=args.reset_noise,
                           env_kwargs=env_kwargs, allow_vehicle_mismatch=args.allow_vehicle_mismatch)
        meta = {"policy": description, "trajectories": args.trajectories, "trajectory_files": list(args.trajectory_file),
                "episodes": args.episodes, "seed": args.seed, "reset_noise": args.reset_noise,
                "max_steps": args.max_steps, "env_kwargs": {**policy_env_kwargs(policy), **env_kwargs}, **vehicles}
        table = to_markdown(results, title=f"QuadTrack benchmark: {description}")
        if args.domain_randomization:
            table += "\n" + robustness_markdown(
                results, f"Robustness: {description}, domain randomisation {args.domain_randomization!r}, "
                         f"{args.episodes} draws per trajectory")
        if args.json:
            write_json(results, args.json, meta)
        if args.markdown:
            write_markdown(results, args.markdown, title=f"QuadTrack benchmark: {description}")
        if args.plots:
            plot_results(results, args.plots)
    except (ValueError, FileNotFoundError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    if not args.quiet:
        sys.stdout.write(table)
    return 0


def _agility(args, policy, description, specs, env_kwargs, vehicles) -> int:
    from quad_envs.task.config import make_config

    speeds = parse_speeds(args.speeds or DEFAULT_SPEEDS)
    by_speed = {}
    for speed in speeds:
        kw = dict(env_kwargs, reference_mode="timed", reference_speed=speed)
        by_speed[speed] = evaluate(policy, specs, episodes=args.episodes, seed=args.seed,
                                   reset_noise=args.reset_noise, env_kwargs=kw,
                                   allow_vehicle_mismatch=args.allow_vehicle_mismatch)
    rows = agility_rows(by_speed)
    table = agility_markdown(rows, f"Agility: {description}, timed reference")
    if args.json:
        meta = {"policy": description, "episodes": args.episodes, "seed": args.seed, "reset_noise": args.reset_noise,
                **benchmark_meta([r for rs in by_speed.values() for r in rs]), **vehicles}
        write_json_file(args.json, {"meta": meta, "policy": description, "reference_mode": "timed", "speeds": speeds,
                                    "reference_accel": make_config(**env_kwargs).task.reference_accel,
                                    "env_kwargs": env_kwargs, "results_by_speed": rows,
                                    "summary": agility_summary(rows)})
    if args.markdown:
        atomic_write_text(args.markdown, table)
    if args.plots:
        plot_agility(rows, args.plots)
    if not args.quiet:
        sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

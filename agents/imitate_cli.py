"""``quadtrack-train imitate``: behaviour-clone the classical controller (DAgger) into PPO's MLP
and save a weights-only policy file (quad_envs.agents.imitation.behaviour_clone)."""

from __future__ import annotations

import argparse
import inspect
import time
from pathlib import Path
from typing import Any, Sequence

from quad_envs._cli import OneLineParser, comma_items
from quad_envs.agents.option_types import (layer_sizes, nonneg_float, nonneg_int, positive_float, positive_int,
                                           trajectory_spec, vehicle_spec)
from quad_envs.agents.options import PROG
from quad_envs.benchmark.policy_file import ACTIVATIONS


def _imitation_defaults() -> dict[str, Any]:
    """behaviour_clone's keyword defaults: the single source of the imitate options' defaults."""
    from quad_envs.agents.imitation import behaviour_clone

    return {k: v.default for k, v in inspect.signature(behaviour_clone).parameters.items()
            if v.default is not inspect.Parameter.empty}


def build_imitate_parser() -> argparse.ArgumentParser:
    d = _imitation_defaults()
    p = OneLineParser(
        prog=f"{PROG} imitate",
        description="Behaviour-clone the classical controller (quad_envs.agents.baseline) into PPO's MLP with "
        "DAgger (quad_envs.agents.imitation.behaviour_clone) and save a weights-only policy file, the warm start "
        f"for `{PROG} --init-policy`. Defaults take about 4-6 minutes on the train split on 2 CPU cores.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="PATH.npz", help="policy file to write (.npz)")
    p.add_argument("--trajectories", default="train", metavar="SPEC",
                   help="trajectories flown: a name, a tag or comma-separated names (default: train)")
    p.add_argument("--rounds", type=positive_int, default=d["rounds"],
                   help=f"collect-fit rounds: the first flies the expert with noise, later ones mix in the "
                   f"learner (default: {d['rounds']})")
    p.add_argument("--episodes", type=positive_int, default=d["episodes_per_trajectory"], metavar="E",
                   help=f"episodes per trajectory in the first round (default: {d['episodes_per_trajectory']})")
    p.add_argument("--dagger-episodes", type=positive_int, default=d["dagger_episodes_per_trajectory"],
                   metavar="E", help="episodes per trajectory in each later round "
                   f"(default: {d['dagger_episodes_per_trajectory']})")
    betas = ",".join(f"{b:g}" for b in d["betas"])
    p.add_argument("--betas", default=betas, metavar="B,B,...",
                   help="per round, the probability that the expert, not the learner, acts at a step; round 1 "
                   f"has no learner yet, the last value repeats (default: {betas})")
    p.add_argument("--action-noise", type=nonneg_float, default=d["action_noise"], metavar="S",
                   help="largest std of the correlated exploration noise on executed actions; each episode "
                   f"draws its std from [0, S] (default: {d['action_noise']})")
    p.add_argument("--reset-noise", type=nonneg_float, default=d["reset_noise"], metavar="M",
                   help=f"start-state perturbation of the env (default: {d['reset_noise']})")
    p.add_argument("--epochs", type=positive_int, default=d["epochs"],
                   help=f"epochs of the first fit (default: {d['epochs']})")
    p.add_argument("--refit-epochs", type=positive_int, default=d["refit_epochs"],
                   help=f"epochs of each later refit on the aggregate (default: {d['refit_epochs']})")
    p.add_argument("--lr", type=positive_float, default=d["lr"],
                   help=f"Adam learning rate of the fits (default: {d['lr']})")
    p.add_argument("--observe-previous-target", action=argparse.BooleanOptionalAction,
                   default=d["observe_previous_target"],
                   help="the learner also observes the previous target; train with --observe-previous-target "
                   f"then (default: {'on' if d['observe_previous_target'] else 'off'})")
    for name, what in (("error_integral", "the low-pass integral of the tracking error"),
                       ("previous_action", "its previous action")):
        p.add_argument(f"--observe-{name.replace('_', '-')}", action=argparse.BooleanOptionalAction,
                       default=d[f"observe_{name}"],
                       help=f"the learner also observes {what}, as quadtrack-train's option of the same name (the "
                       f"recipe has it on; a clone warm-starts the recipe only with it on) "
                       f"(default: {'on' if d[f'observe_{name}'] else 'off'})")
    arch = ",".join(str(h) for h in d["hidden"])
    p.add_argument("--net-arch", type=layer_sizes, default=tuple(d["hidden"]), metavar="W,W,...",
                   help=f"hidden widths, as PPO's --net-arch (default: {arch})")
    p.add_argument("--activation", choices=tuple(ACTIVATIONS), default=d["activation"],
                   help=f"hidden activation (default: {d['activation']})")
    p.add_argument("--vehicle", type=vehicle_spec, default="crazyflie", metavar="NAME|PATH.xml",
                   help="the vehicle the classical controller flies and the clone is for: a built-in name or "
                   "an MJCF file; train with the same --vehicle then (default: crazyflie)")
    p.add_argument("--seed", type=nonneg_int, default=d["seed"], help=f"seed of the episodes and the fits (default: {d['seed']})")
    p.add_argument("--torch-threads", type=positive_int, default=d["torch_threads"], metavar="N",
                   help=f"torch CPU threads for the fits (default: {d['torch_threads']})")
    return p


def run_imitate(argv: Sequence[str]) -> int:
    parser = build_imitate_parser()
    args = parser.parse_args(argv)
    if args.out.suffix != ".npz":
        parser.error(f"--out must end in .npz, got {args.out}")
    from quad_envs.dataset import resolve_trajectories

    try:
        names = resolve_trajectories(trajectory_spec(args.trajectories))
    except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
        parser.error(f"--trajectories {args.trajectories!r}: {exc}".splitlines()[0])
    try:
        betas = [float(b) for b in comma_items(args.betas)]
    except ValueError:
        betas = []
    if not betas or not all(0.0 <= b <= 1.0 for b in betas):
        parser.error(f"--betas: expected comma-separated numbers in [0, 1], got {args.betas!r}")
    from quad_envs.agents.imitation import behaviour_clone

    t0 = time.perf_counter()
    policy = behaviour_clone(
        names, rounds=args.rounds, episodes_per_trajectory=args.episodes,
        dagger_episodes_per_trajectory=args.dagger_episodes, betas=betas, action_noise=args.action_noise,
        reset_noise=args.reset_noise, seed=args.seed, observe_previous_target=args.observe_previous_target,
        observe_error_integral=args.observe_error_integral, observe_previous_action=args.observe_previous_action,
        hidden=args.net_arch, activation=args.activation, epochs=args.epochs, refit_epochs=args.refit_epochs,
        lr=args.lr, torch_threads=args.torch_threads, vehicle=args.vehicle, log=lambda msg: print(msg, flush=True),
    )
    policy.meta["source"]["command"] = [PROG, "imitate", *argv]
    path = policy.save(args.out)
    print(f"[{PROG}] wrote {path} ({policy.meta['source']['samples']:,} samples, "
          f"{time.perf_counter() - t0:.0f} s); evaluate with: quadtrack-bench --policy {path}", flush=True)
    return 0

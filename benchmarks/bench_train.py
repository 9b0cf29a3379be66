"""End-to-end PPO training throughput: a short fixed-step run of quadtrack-train on one backend,
reporting env steps per second and where the time goes (env.step, policy inference during
rollouts, PPO updates, setup including JIT compilation). Prints a table and JSON.

    python benchmarks/bench_train.py --backend mjx --num-envs 1000 --steps 320000 --json train_mjx.json
    python benchmarks/bench_train.py --backend cpu --steps 20000
    python benchmarks/bench_train.py --backend mjx -- --device cpu --n-steps 32   # extra train options

The run goes to a temporary folder (or --keep DIR). Steady-state steps/s excludes setup, the
first env step (MJX compiles there) and checkpoint writing; compare numbers only from the
same machine.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _train_module():
    try:
        from quad_envs.agents import train

        return train
    except ImportError:  # a source checkout: agents/ is not a package of quad_envs there
        if str(REPO) not in sys.path:
            sys.path.insert(0, str(REPO))
        spec = importlib.util.spec_from_file_location("quadtrack_agents_train", REPO / "agents" / "train.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        return module


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--learner", choices=("sb3", "jax"), default="sb3", help="PPO learner (default: sb3)")
    p.add_argument("--backend", choices=("mjx", "cpu", "auto"), default="auto", help="env backend (default: auto)")
    p.add_argument("--num-envs", type=int, default=None, help="parallel envs (default: the trainer's default)")
    p.add_argument("--steps", type=int, default=None,
                   help="env steps to train (default: 20 rollouts)")
    p.add_argument("--trajectories", default="train", help="trajectory spec (default: train)")
    p.add_argument("--json", type=Path, default=None, help="write the result here as JSON")
    p.add_argument("--keep", type=Path, default=None, help="run folder to keep (default: a temporary one)")
    p.add_argument("extra", nargs="*", help="further quadtrack-train options, after --")
    args = p.parse_args(argv)

    train = _train_module()
    with tempfile.TemporaryDirectory(prefix="quadtrack-bench-") as tmp:
        out = args.keep or Path(tmp) / "run"
        targs = ["--learner", args.learner, "--backend", args.backend, "--trajectories", args.trajectories, "--out", str(out),
                 "--no-progress-bar", "--no-tensorboard", "--checkpoint-every", str(10**12)]
        if args.num_envs:
            targs += ["--num-envs", str(args.num_envs)]
        if args.steps is None:  # 20 rollouts of the resolved geometry
            parser = train.build_train_parser()
            opts = train.resolve_options(parser.parse_args(targs + list(args.extra)), parser).options
            args.steps = 20 * opts.num_envs * opts.n_steps
        targs += ["--total-steps", str(args.steps)] + list(args.extra)
        train.main(targs)
        run = json.loads((out / "run.json").read_text())

    split = run["time_split"]
    opts = run["options"]
    result = {
        "learner": args.learner,
        "backend": opts["backend"],
        "num_envs": opts["num_envs"],
        "n_steps": opts["n_steps"],
        "batch_size": opts["num_envs"] * opts["n_steps"] // opts["mini_batches"],
        "steps": split["steps"],
        "steps_per_s": split["steps_per_s"],
        "steady_steps_per_s": split["steady_steps_per_s"],
        "env_steps_per_s_inside_step": split.get("env_steps_per_s_inside_step"),
        "time_split_s": {k: split[k] for k in ("setup_s", "first_env_step_s", "env_step_s", "policy_inference_s",
                                               "learner_update_s", "checkpoint_s", "wall_s")},
        "hardware": run["hardware"],
        "versions": run["versions"],
    }
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""End-to-end PPO training throughput of the SB3 and the JAX learner, on the same env batch,
network and PPO settings (one ``--preset``, the reference's Table I by default: 128-256-128 ELU,
n_steps 16, 8 epochs x 8 mini-batches), in one invocation, with where the time goes for each
and the ratio printed. Each run goes through ``quadtrack-train --learner X --preset P``, and its
run.json must name learner X, or the benchmark fails.

    python benchmarks/bench_train.py --learner sb3 jax --num-envs 1024 --json train.json
    python benchmarks/bench_train.py --learner jax --physics mjx rigid_body --num-envs 4096
    python benchmarks/bench_train.py --learner sb3 --backend cpu --steps 20000
    python benchmarks/bench_train.py --learner sb3 jax -- --mini-batches 4   # more options for both

Steady-state steps/s excludes setup and the first iteration (JIT compilation) and checkpoint
writing; compare numbers only from the same machine and run (the JSON records the CPU model).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


from quad_envs.runtimes.mjx_env import MJX_IMPLS  # noqa: E402


SB3_SPLIT = ("setup_s", "first_env_step_s", "env_step_s", "policy_inference_s", "learner_update_s", "checkpoint_s",
             "wall_s")
JAX_SPLIT = ("setup_s", "compile_s", "rollout_s", "update_s", "checkpoint_s", "log_s", "wall_s")


class WrongLearner(RuntimeError):
    """The run a benchmark reports was not made by the learner it names."""


def run_learner(args, learner: str, physics: str, steps: int, out: Path) -> dict:
    """One ``quadtrack-train`` run of ``learner`` with the benchmark's settings; its run.json must
    name that learner (so a preset's default can never swap the learner being measured)."""
    from quad_envs.agents import train

    targs = ["--learner", learner, "--preset", args.preset, "--trajectories", args.trajectories, "--out", str(out),
             "--no-progress-bar", "--no-tensorboard", "--checkpoint-every", str(10**12),
             "--num-envs", str(args.num_envs), "--total-steps", str(steps), "--n-steps", str(args.n_steps),
             "--time-budget", str(10**9), "--mjx-impl", args.mjx_impl]
    if learner == "sb3":
        targs += ["--backend", args.backend]
    else:
        targs += ["--physics", physics, "--log-every", str(10**6)]
        if args.devices:
            targs += ["--devices", str(args.devices)]
    rc = train.main(targs + list(args.extra))
    run = json.loads((out / "run.json").read_text())
    named = {run.get("learner"), (run.get("options") or {}).get("learner")} - {None}
    if rc != 0 or named != {learner}:
        raise WrongLearner(f"asked for --learner {learner}, but {out / 'run.json'} names "
                           f"{', '.join(map(repr, sorted(named))) or 'no learner'} (exit {rc}): the benchmark would "
                           "report another learner's speed")
    split = run["time_split"]
    opts = run["options"]
    kind = ("mjx" if opts.get("backend") == "mjx" else "cpu") if learner == "sb3" else physics
    return {"learner": learner, "physics": kind, "mjx_impl": opts.get("mjx_impl", "jax"), "preset": args.preset,
            "num_envs": opts["num_envs"], "n_steps": opts["n_steps"], "mini_batches": opts.get("mini_batches"),
            "n_epochs": opts.get("n_epochs"), "net_arch": opts.get("net_arch"), "steps": split["steps"],
            "steps_per_s": split["steps_per_s"], "steady_steps_per_s": split["steady_steps_per_s"],
            "time_split_s": {k: split[k] for k in (SB3_SPLIT if learner == "sb3" else JAX_SPLIT) if k in split},
            "hardware": run.get("hardware"), "versions": run.get("versions"), "command": run.get("command")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--learner", nargs="+", choices=("sb3", "jax"), default=["sb3", "jax"])
    p.add_argument("--physics", nargs="+", choices=("mjx", "rigid_body"), default=["mjx"],
                   help="the JAX learner's env physics (SB3 runs on the mjx batch)")
    p.add_argument("--backend", choices=("mjx", "cpu", "auto"), default="mjx", help="SB3's env backend (default: mjx)")
    p.add_argument("--num-envs", type=int, default=1000, help="parallel envs (default: 1000)")
    p.add_argument("--steps", type=int, default=None, help="env steps per learner (default: 20 rollouts)")
    p.add_argument("--n-steps", type=int, default=16, help="rollout length per env (default: 16, Table I)")
    p.add_argument("--preset", choices=("reference", "reference_script", "recipe"), default="reference",
                   help="quadtrack-train preset for both learners (default: reference, Table I)")
    p.add_argument("--mjx-impl", choices=MJX_IMPLS, default="jax", help="MJX implementation (default: jax)")
    p.add_argument("--devices", type=int, default=None, help="JAX devices for the JAX learner (default: all)")
    p.add_argument("--trajectories", default="train", help="trajectory spec (default: train)")
    p.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    p.add_argument("extra", nargs="*", help="further quadtrack-train options for both learners, after --")
    args = p.parse_args(argv)
    if args.num_envs < 1 or args.n_steps < 1 or (args.steps is not None and args.steps < 1):
        p.error("--num-envs, --n-steps and --steps must be positive")
    steps = args.steps or 20 * args.num_envs * args.n_steps
    results = []
    with tempfile.TemporaryDirectory(prefix="quadtrack-bench-train-") as tmp:
        for learner in args.learner:
            for physics in (["mjx"] if learner == "sb3" else args.physics):
                results.append(run_learner(args, learner, physics, steps, Path(tmp) / f"{learner}_{physics}"))
                r = results[-1]
                print(f"{r['learner']:>4} {r['physics']:>10} N={r['num_envs']:>6}: {r['steady_steps_per_s']:>12,.0f} steps/s "
                      f"steady ({r['steps_per_s']:,.0f} with setup); " + ", ".join(f"{k} {v:.1f}" for k, v in r["time_split_s"].items()),
                      flush=True)
    sb3 = next((r for r in results if r["learner"] == "sb3"), None)
    from quad_envs.benchmark.provenance import hardware as host_hardware

    out = {"host": host_hardware(), "runs": results}
    for r in results:
        if sb3 is not None and r["learner"] == "jax":
            r["ratio_to_sb3"] = r["steady_steps_per_s"] / sb3["steady_steps_per_s"]
            print(f"jax ({r['physics']}) / sb3 steady steps/s: {r['ratio_to_sb3']:.2f}x")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

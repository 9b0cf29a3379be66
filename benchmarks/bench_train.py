"""End-to-end PPO training throughput of the SB3 and the JAX learner, on the same env batch,
network and PPO settings (the reference's: 128-256-128 ELU, n_steps 16, 8 epochs x 8
mini-batches), in one invocation, with where the time goes for each and the ratio printed.

    python benchmarks/bench_train.py --learner sb3 jax --num-envs 1024 --json train.json
    python benchmarks/bench_train.py --learner jax --physics mjx rigid_body --num-envs 4096
    python benchmarks/bench_train.py --learner sb3 --backend cpu --steps 20000

Steady-state steps/s excludes setup and the first iteration (JIT compilation) and checkpoint
writing; compare numbers only from the same machine and run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def run_sb3(args, steps: int, out: Path) -> dict:
    from quad_envs.agents import train

    targs = ["--backend", args.backend, "--trajectories", args.trajectories, "--out", str(out), "--no-progress-bar",
             "--no-tensorboard", "--checkpoint-every", str(10**12), "--num-envs", str(args.num_envs),
             "--total-steps", str(steps), *args.extra]
    train.main(targs)
    run = json.loads((out / "run.json").read_text())
    split = run["time_split"]
    keys = ("setup_s", "first_env_step_s", "env_step_s", "policy_inference_s", "learner_update_s", "checkpoint_s", "wall_s")
    return {"learner": "sb3", "physics": "mjx" if run["options"].get("backend") == "mjx" else "cpu",
            "num_envs": run["options"]["num_envs"], "n_steps": run["options"]["n_steps"], "steps": split["steps"],
            "steps_per_s": split["steps_per_s"], "steady_steps_per_s": split["steady_steps_per_s"],
            "time_split_s": {k: split[k] for k in keys if k in split}, "hardware": run.get("hardware"),
            "versions": run.get("versions")}


def run_jax(args, physics: str, steps: int, out: Path) -> dict:
    from quad_envs.agents import jax_learner

    opts = dict(num_envs=args.num_envs, n_steps=16, trajectories=args.trajectories, physics=physics,
                total_steps=steps, checkpoint_every=10**12, tensorboard=False, progress_bar=False, log_every=10**6,
                devices=args.devices)
    run = jax_learner.train(opts, out)
    split = run["time_split"]
    return {"learner": "jax", "physics": physics, "num_envs": args.num_envs, "n_steps": 16, "steps": split["steps"],
            "steps_per_s": split["steps_per_s"], "steady_steps_per_s": split["steady_steps_per_s"],
            "time_split_s": {k: split[k] for k in ("setup_s", "compile_s", "rollout_s", "update_s", "checkpoint_s",
                                                    "log_s", "wall_s")},
            "hardware": run["hardware"], "versions": run["versions"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--learner", nargs="+", choices=("sb3", "jax"), default=["sb3", "jax"])
    p.add_argument("--physics", nargs="+", choices=("mjx", "rigid_body"), default=["mjx"],
                   help="the JAX learner's env physics (SB3 runs on the mjx batch)")
    p.add_argument("--backend", choices=("mjx", "cpu", "auto"), default="mjx", help="SB3's env backend (default: mjx)")
    p.add_argument("--num-envs", type=int, default=1000, help="parallel envs (default: 1000)")
    p.add_argument("--steps", type=int, default=None, help="env steps per learner (default: 20 rollouts)")
    p.add_argument("--devices", type=int, default=None, help="JAX devices for the JAX learner (default: all)")
    p.add_argument("--trajectories", default="train", help="trajectory spec (default: train)")
    p.add_argument("--json", type=Path, default=None, help="write the results here as JSON")
    p.add_argument("extra", nargs="*", help="further quadtrack-train options for SB3, after --")
    args = p.parse_args(argv)
    if args.num_envs < 1 or (args.steps is not None and args.steps < 1):
        p.error("--num-envs and --steps must be positive")
    steps = args.steps or 20 * args.num_envs * 16
    results = []
    with tempfile.TemporaryDirectory(prefix="quadtrack-bench-train-") as tmp:
        for learner in args.learner:
            if learner == "sb3":
                results.append(run_sb3(args, steps, Path(tmp) / "sb3"))
            else:
                for physics in args.physics:
                    results.append(run_jax(args, physics, steps, Path(tmp) / f"jax_{physics}"))
            r = results[-1]
            print(f"{r['learner']:>4} {r['physics']:>10} N={r['num_envs']:>6}: {r['steady_steps_per_s']:>12,.0f} steps/s "
                  f"steady ({r['steps_per_s']:,.0f} with setup); " + ", ".join(f"{k} {v:.1f}" for k, v in r["time_split_s"].items()),
                  flush=True)
    sb3 = next((r for r in results if r["learner"] == "sb3"), None)
    out = {"runs": results}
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

"""CPU env steps per second beside raw mj_step of the same model, in the same process.

    python benchmarks/bench_cpu_env.py --steps 20000 --json cpu_env.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import numpy as np

from quad_envs.task.control import CTBRController
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.model import load_model


def raw_mj_step_rate(steps: int) -> float:
    model = load_model()
    data = mujoco.MjData(model)
    data.ctrl[:] = 0.0687
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0)


def env_rate(steps: int, trajectory: str, action_mode: str) -> tuple[float, int]:
    """(env steps per second, physics substeps per env step)."""
    env = QuadTrackEnv(trajectory=trajectory, action_mode=action_mode)
    rng = np.random.default_rng(0)
    hover = CTBRController(env.vehicle, env.config.controller).hover_action()
    actions = (hover + 0.05 * rng.standard_normal((steps, 4))).astype(np.float32)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0), env.config.timing.n_substeps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--trajectory", default="circle")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.steps < 1:
        p.error("--steps must be positive")
    raw = raw_mj_step_rate(args.steps * 2)
    result = {"host": platform.node(), "cpu": platform.processor(), "mujoco": mujoco.__version__,
              "raw_mj_step_per_s": raw, "env": {}}
    print(f"raw mj_step: {raw:,.0f} steps/s")
    for mode in ("ctbr", "rotor_thrust", "body_torque"):
        rate, n_sub = env_rate(args.steps, args.trajectory, mode)
        result["env"][mode] = rate
        print(f"env ({mode:>12}): {rate:,.0f} env steps/s  = {rate * n_sub / raw:.3f} of raw mj_step "
              f"at {n_sub} substeps per env step")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

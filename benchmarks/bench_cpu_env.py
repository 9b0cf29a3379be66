"""CPU env steps per second beside raw mj_step of the same model, in the same process.

    python benchmarks/bench_cpu_env.py --steps 20000 --json benchmarks/results/cpu/cpu_env.json

The env is built by ``gymnasium.make("QuadTrack-v0", ...)`` with the wrappers ``make`` adds
by default (OrderEnforcing, PassiveEnvChecker), stepped with noisy hover actions and reset
when an episode ends. Each rate is the best of ``--repeats`` runs, as wall-clock steps per
second and as steps per second of this process's CPU time (``time.process_time``), which a
machine shared with other jobs inflates less. ``--target`` (20,000 env steps/s, the goal of
issue 11) is checked for the ctbr and rotor_thrust modes on the CPU-time rate; ``--check``
makes a miss exit 1.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import gymnasium as gym
import mujoco
import numpy as np

import quad_envs  # noqa: F401  (registers QuadTrack-v0)
from quad_envs._files import write_json
from quad_envs.task.control import CTBRController
from quad_envs.task.model import load_model

MODES = ("ctbr", "rotor_thrust", "body_torque")
TARGET_MODES = ("ctbr", "rotor_thrust")


def _timed(run, repeats: int) -> tuple[float, float]:
    """(best wall seconds, best CPU seconds) of ``repeats`` calls of ``run``."""
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        run()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def cpu_model() -> str:
    """The CPU's model name (platform.processor() is often empty on Linux)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def raw_mj_step_rate(steps: int, repeats: int) -> tuple[float, float]:
    model = load_model()
    data = mujoco.MjData(model)
    data.qpos[2] = 1.0
    data.ctrl[:] = 0.0687

    def run():
        for _ in range(steps):
            mujoco.mj_step(model, data)

    wall, cpu = _timed(run, repeats)
    return steps / wall, steps / cpu


def env_rate(steps: int, trajectory: str, action_mode: str, repeats: int) -> tuple[float, float, int]:
    """(env steps/s wall, env steps/s CPU, physics substeps per env step) through gymnasium.make."""
    env = gym.make("QuadTrack-v0", trajectory=trajectory, action_mode=action_mode)
    base = env.unwrapped
    if action_mode == "ctbr":
        center = CTBRController(base.vehicle, base.config.controller).hover_action()
    elif action_mode == "rotor_thrust":
        center = np.full(4, base.vehicle.hover_thrust / (4 * base.vehicle.f_max) * 2 - 1)
    else:
        center = np.array([0.0, 0.0, 0.0, base.vehicle.hover_thrust / base.config.controller.body_thrust_limit * 2 - 1])
    rng = np.random.default_rng(0)
    actions = list((center + 0.05 * rng.standard_normal((steps, 4))).astype(np.float32))
    env.reset(seed=0)
    env.step(actions[0])  # the passive checker's one-time first-step check is not timed

    def run():
        step, reset = env.step, env.reset
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                reset()

    wall, cpu = _timed(run, repeats)
    env.close()
    return steps / wall, steps / cpu, base.config.timing.n_substeps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=20000, help="env steps per timed run")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per rate; the best is reported")
    p.add_argument("--trajectory", default="circle")
    p.add_argument("--target", type=float, default=20000.0, help="env steps/s goal for ctbr and rotor_thrust")
    p.add_argument("--check", action="store_true", help="exit 1 if a target mode misses --target")
    p.add_argument("--json", default=None, help="write the results to this JSON file")
    args = p.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        p.error("--steps and --repeats must be positive")

    raw_wall, raw_cpu = raw_mj_step_rate(args.steps * 2, args.repeats)
    result = {
        "host": platform.node(), "cpu": cpu_model(), "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "mujoco": mujoco.__version__, "gymnasium": gym.__version__, "steps": args.steps,
        "repeats": args.repeats, "trajectory": args.trajectory, "target_steps_per_s": args.target,
        "raw_mj_step_per_s": {"wall": raw_wall, "cpu": raw_cpu}, "env": {},
    }
    print(f"{'':18} {'steps/s (wall)':>15} {'steps/s (CPU)':>14} {'x raw mj_step':>14} {'target':>7}")
    print(f"{'raw mj_step':18} {raw_wall:15,.0f} {raw_cpu:14,.0f} {'1':>14} {'':>7}")
    missed = []
    for mode in MODES:
        wall, cpu, n_sub = env_rate(args.steps, args.trajectory, mode, args.repeats)
        # Fraction of raw physics speed: env steps/s x substeps per step / raw mj_step/s.
        frac = cpu * n_sub / raw_cpu
        ok = cpu >= args.target if mode in TARGET_MODES else None
        if ok is False:
            missed.append(mode)
        result["env"][mode] = {"wall": wall, "cpu": cpu, "substeps": n_sub, "fraction_of_raw_mj_step": frac,
                               "meets_target": ok}
        mark = "" if ok is None else ("yes" if ok else "NO")
        print(f"{'env ' + mode:18} {wall:15,.0f} {cpu:14,.0f} {frac:14.3f} {mark:>7}")
    print(f"(x raw mj_step = env steps/s x {n_sub} substeps / raw mj_step/s, on CPU time; "
          f"target {args.target:,.0f} env steps/s for {', '.join(TARGET_MODES)})")
    # Other jobs on the machine inflate the wall-clock rates; the load average says how busy it was.
    result["load_average_1min"] = os.getloadavg()[0]
    print(f"1-min load average at the end: {result['load_average_1min']:.2f} on {os.cpu_count()} cores ({cpu_model()})")
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    if args.check and missed:
        print(f"below target: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

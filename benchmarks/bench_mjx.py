"""Throughput of the MJX batch (substeps, CTBR, reward, auto-reset) against a hand-written
JAX rigid-body step of the same dynamics, and of the SB3 adapter. Prints a table, writes JSON.

    python benchmarks/bench_mjx.py --num-envs 1024 4096 16384 65536 262144 --json mjx.json
    python benchmarks/bench_mjx.py --variants --physics mjx --adapter-envs   # plain vs procedural+DR
    python benchmarks/bench_mjx.py --physics mjx --mjx-impl jax warp --mjx-jacobian sparse dense

Every run record has a "variant": "plain" (the dataset, no randomisation), "procedural+dr"
(``--trajectories`` mixed with procedural paths drawn in the jitted reset, domain
randomisation "train") or "timed" (the timed reference at 1-4 m/s); ``--variants`` measures
all three in one run and prints the ratios.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from quad_envs.benchmark.provenance import hardware as host_hardware

from quad_envs.task.control import CTBRController
from quad_envs.runtimes.mjx_env import MJX_IMPLS, MJX_JACOBIANS, MjxQuadTrack, batched, warp_problem


def rollout_fn(env: MjxQuadTrack, steps: int):
    reset, step = batched(env)
    hover = jnp.asarray(CTBRController(env.vehicle, env.config.controller).hover_action(), jnp.float32)

    def run(b, key):
        def body(carry, k):
            b, acc = carry
            a = hover + 0.1 * jax.random.normal(k, (b.env.obs.shape[0], 4))
            b = step(b, a)
            return (b, acc + b.env.reward.sum()), None

        (b, acc), _ = jax.lax.scan(body, (b, 0.0), jax.random.split(key, steps))
        return b, acc

    return reset, jax.jit(run)


def measure(env: MjxQuadTrack, n: int, steps: int, repeats: int) -> dict:
    reset, run = rollout_fn(env, steps)
    b = reset(jax.random.PRNGKey(0), n)
    t0 = time.perf_counter()
    compiled = run.lower(b, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t0
    b, acc = compiled(b, jax.random.PRNGKey(1))
    jax.block_until_ready(acc)
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        b, acc = compiled(b, jax.random.PRNGKey(2 + r))
        jax.block_until_ready(acc)
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {"num_envs": n, "steps": steps, "compile_s": round(compile_s, 3), "best_s": best,
            "steps_per_s": n * steps / best, "finite": bool(np.isfinite(float(acc)))}


def measure_adapter(n: int, steps: int, trajectories) -> dict:
    from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(n, trajectories=trajectories)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = (np.array([0, 0, 0, -0.08]) + 0.1 * rng.standard_normal((n, 4))).astype(np.float32)
    venv.step(acts)  # compile
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(acts)
    dt = time.perf_counter() - t0
    return {"num_envs": n, "steps": steps, "steps_per_s": n * steps / dt}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--steps", type=int, default=100, help="policy steps per timed rollout (in one lax.scan)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--trajectories", default="all")
    p.add_argument("--physics", nargs="+", default=["mjx", "rigid_body"], choices=["mjx", "rigid_body"])
    p.add_argument("--mjx-impl", nargs="+", default=["jax"], choices=MJX_IMPLS,
                   help="MJX implementations measured with --physics mjx (default: jax)")
    p.add_argument("--mjx-jacobian", nargs="+", default=["sparse"], choices=MJX_JACOBIANS,
                   help="mass-matrix forms of the JAX implementation measured (default: sparse)")
    p.add_argument("--adapter-envs", type=int, nargs="*", default=[4096], help="SB3 adapter batch sizes (none to skip)")
    p.add_argument("--adapter-steps", type=int, default=50)
    p.add_argument("--variants", action="store_true",
                   help="also measure procedural trajectories + domain randomisation ('procedural+dr') and the "
                   "timed reference ('timed')")
    p.add_argument("--json", default=None, help="write results here")
    args = p.parse_args(argv)
    if any(n < 1 for n in args.num_envs) or args.steps < 1:
        p.error("--num-envs and --steps must be positive")
    problem = warp_problem() if "warp" in args.mjx_impl else None
    if problem:
        p.error(f"--mjx-impl warp: {problem}")

    dev = jax.devices()[0]
    result = {"device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}", "jax": jax.__version__,
              "host": platform.node(), "cpu": host_hardware(), "runs": [], "adapter": []}
    print(f"device {result['device']}  jax {jax.__version__}")
    variants = {"plain": (args.trajectories, {})}
    if args.variants:
        variants["procedural+dr"] = (f"{args.trajectories}+procedural", {"domain_randomization": "train"})
        variants["timed"] = (args.trajectories, {"reference_mode": "timed", "reference_speed": (1.0, 4.0)})
    forms = []  # (physics label, MjxQuadTrack keywords)
    for physics in args.physics:
        if physics == "rigid_body":
            forms.append(("rigid_body", {"physics": "rigid_body"}))
            continue
        for impl in args.mjx_impl:
            for jac in (args.mjx_jacobian if impl == "jax" else ["sparse"]):
                label = "mjx" if (impl, jac) == ("jax", "sparse") else f"mjx-{impl}" + ("-dense" if jac == "dense" else "")
                forms.append((label, {"physics": "mjx", "mjx_impl": impl, "mjx_jacobian": jac}))
    for physics, form in forms:
        for variant, (trajectories, kw) in variants.items():
            env = MjxQuadTrack(trajectories, **form, **kw)
            for n in args.num_envs:
                r = measure(env, n, args.steps, args.repeats)
                r.update(physics=physics, variant=variant, **{k: v for k, v in form.items() if k != "physics"})
                result["runs"].append(r)
                print(f"{physics:>16}  {variant:>13}  N={n:>7}  {r['steps_per_s']:>14,.0f} env steps/s  "
                      f"compile {r['compile_s']:.1f} s", flush=True)
    for n in args.adapter_envs or []:
        r = measure_adapter(n, args.adapter_steps, args.trajectories)
        result["adapter"].append(r)
        print(f"  sb3 adapter  N={n:>7}  {r['steps_per_s']:>14,.0f} env steps/s (host round trip per step)")
    by = {(r["physics"], r["num_envs"]): r["steps_per_s"] for r in result["runs"] if r["variant"] == "plain"}
    for r in result["runs"]:
        if r["variant"] != "plain":
            base = by[(r["physics"], r["num_envs"])]
            print(f"  {r['physics']} N={r['num_envs']:>7}: {r['variant']} keeps {r['steps_per_s'] / base:.0%} of plain")
    for n in args.num_envs:
        for label, _ in forms:
            if label != "rigid_body" and (label, n) in by and ("rigid_body", n) in by:
                print(f"  N={n:>7}: {label} at {by[(label, n)] / by[('rigid_body', n)]:.2f} of the hand-written ceiling")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

"""Where mjx.step's time goes for the quadrotor: cumulative stages of the MJX pipeline, each
jitted and vmapped over N envs, timed as a prefix so the difference is the stage's cost.
Also the whole QuadTrack env step (controller, reward, auto-reset) for comparison.

    python benchmarks/profile_mjx.py --num-envs 4096 --json profile.json
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import time

import jax
import jax.numpy as jnp

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

from quad_envs.task.model import load_model

STAGES = [
    ("kinematics", lambda m, d: mjx.kinematics(m, d)),
    ("com_pos", lambda m, d: mjx.com_pos(m, d)),
    ("crb", lambda m, d: mjx.crb(m, d)),
    ("factor_m", lambda m, d: mjx.factor_m(m, d)),
    ("transmission", lambda m, d: mjx.transmission(m, d)),
    ("fwd_velocity", lambda m, d: mjx.fwd_velocity(m, d)),
    ("fwd_actuation", lambda m, d: mjx.fwd_actuation(m, d)),
    ("fwd_acceleration", lambda m, d: mjx.fwd_acceleration(m, d)),
    ("euler", lambda m, d: mjx.euler(m, d)),
]


def timed(fn, *args, repeats=7):
    out = fn(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--inner", type=int, default=20, help="physics steps per timed call (lax.scan)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.num_envs < 1 or args.inner < 1:
        p.error("--num-envs and --inner must be positive")
    model = load_model()
    m = mjx.put_model(model)
    d0 = mjx.make_data(m)
    key = jax.random.PRNGKey(0)
    qvel = 0.1 * jax.random.normal(key, (args.num_envs, model.nv))
    batch = jax.vmap(lambda v: d0.replace(qvel=v, ctrl=jnp.full(4, 0.07)))(qvel)

    def checksum(d):  # depends on every field, so no stage is dead code
        return sum(x.sum() for x in jax.tree.leaves(d) if jnp.issubdtype(x.dtype, jnp.floating))

    def prefix(k):
        def f(d):
            def body(d, _):
                d_in = d
                for _, stage in STAGES[:k]:
                    d = stage(m, d)
                # feed the result back so iterations chain, but keep the state bounded
                return d_in.replace(qpos=d_in.qpos + 1e-12 * checksum(d)), None

            return jax.lax.scan(body, d, None, length=args.inner)[0].qpos

        return jax.jit(jax.vmap(f))

    steps = args.num_envs * args.inner
    rows, prev = [], timed(prefix(0), batch)  # the checksum alone, subtracted from the first stage
    for k in range(1, len(STAGES) + 1):
        t = timed(prefix(k), batch)
        rows.append({"stage": STAGES[k - 1][0], "cumulative_ns_per_env_step": 1e9 * t / steps,
                     "stage_ns_per_env_step": 1e9 * (t - prev) / steps})
        prev = t
    full = jax.jit(jax.vmap(lambda d: jax.lax.scan(lambda d, _: (mjx.step(m, d), None), d, None, length=args.inner)[0].qpos))
    t_full = timed(full, batch)
    dev = jax.devices()[0]
    print(f"device {dev.platform}:{getattr(dev, 'device_kind', '')}, N={args.num_envs}, ns per env physics step")
    for r in rows:
        print(f"  + {r['stage']:<17} {r['stage_ns_per_env_step']:9.1f}   (cumulative {r['cumulative_ns_per_env_step']:9.1f})")
    print(f"  mjx.step          {1e9 * t_full / steps:9.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}", "num_envs": args.num_envs,
                       "stages": rows, "mjx_step_ns_per_env_step": 1e9 * t_full / steps}, f, indent=2)


if __name__ == "__main__":
    main()

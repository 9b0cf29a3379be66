"""Where the MJX batch's time goes for the quadrotor.

1. mjx.step: cumulative stages of the MJX pipeline, each jitted and vmapped over N envs, timed
   as a prefix so the difference is the stage's cost.
2. The batch step, QuadTrack's own work beside the physics call: nested parts of one batch step
   (auto-reset, task step with observation and reward, CTBR + wrench assembly, the per-substep
   rebuild of mjx.Data), each timed alone so the differences are their costs.

    python benchmarks/profile_mjx.py --num-envs 4096 --json profile.json
    python benchmarks/profile_mjx.py --mjx-impl warp --num-envs 65536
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

from quad_envs.benchmark.provenance import hardware as host_hardware
from quad_envs.runtimes.mjx_env import MJX_IMPLS, MJX_JACOBIANS, MjxQuadTrack, batched, put_physics_model
from quad_envs.task.control import CTBRController
from quad_envs.task.model import load_model, state_from_qpos_qvel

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


def batch_breakdown(env: MjxQuadTrack, n: int, inner: int) -> dict:
    """ns per env step of nested parts of the batch step, and the cost of each part by difference."""
    reset, step = batched(env)
    b = reset(jax.random.PRNGKey(0), n)
    hover = jnp.asarray(CTBRController(env.vehicle, env.config.controller).hover_action(), jnp.float32)
    acts = hover + 0.05 * jax.random.normal(jax.random.PRNGKey(1), (n, 4))
    m, d0 = env.mjx_model, env._data0
    ctrl = jnp.full(4, env.vehicle.hover_thrust / 4, jnp.float32)
    n_sub = env.config.timing.n_substeps

    def scan(f):
        return jax.jit(lambda x: jax.lax.scan(lambda c, _: (f(c), None), x, None, length=inner)[0])

    def task_only(s):
        t = s.traj_id
        res = env._task_step(env.table.points[t], env.table.n_points[t], s.task, state_from_qpos_qvel(s.qpos, s.qvel),
                             jnp.asarray(True), xp=jnp, path_arc=env.table.arc[t])
        return s._replace(task=res.task, obs=res.obs, reward=res.reward)

    def rebuild_step(qv):
        qpos, qvel = qv
        for _ in range(n_sub):
            xfrc = jnp.zeros((env.model.nbody, 6))
            d = mjx.step(m, d0.replace(qpos=qpos, qvel=qvel, ctrl=ctrl, xfrc_applied=xfrc))
            qpos, qvel = d.qpos, d.qvel
        return qpos, qvel

    def carry_step(d):
        for _ in range(n_sub):
            d = mjx.step(m, d)
        return d

    qv = (b.env.qpos, b.env.qvel)
    carried0 = jax.vmap(lambda q, v: d0.replace(qpos=q, qvel=v, ctrl=ctrl))(*qv)
    parts = {  # name: (function scanned over `inner` steps, its starting value)
        "batch step": (lambda b: step(b, acts), b),
        "env step (no auto-reset)": (lambda s: jax.vmap(env.step)(s, acts), b.env),
        "physics (CTBR, wrench, mjx.step)": (lambda qv: jax.vmap(env.physics)(*qv, acts), qv),
        "mjx.step, Data rebuilt per substep": (jax.vmap(rebuild_step), qv),
        "mjx.step, Data carried": (jax.vmap(carry_step), carried0),
        "task step alone (targets, reward, observation)": (jax.vmap(task_only), b.env),
    }
    ns = {k: 1e9 * timed(scan(f), x0, repeats=3) / (n * inner) for k, (f, x0) in parts.items()}
    rebuilt, carried = ns["mjx.step, Data rebuilt per substep"], ns["mjx.step, Data carried"]
    costs = {
        "auto-reset": ns["batch step"] - ns["env step (no auto-reset)"],
        "task step, sanitise, flags (in the env step)": ns["env step (no auto-reset)"] - ns["physics (CTBR, wrench, mjx.step)"],
        "CTBR + wrench assembly": ns["physics (CTBR, wrench, mjx.step)"] - rebuilt,
        "mjx.step with the per-substep Data rebuild": rebuilt,
        "carrying the whole mjx.Data instead of rebuilding it": carried - rebuilt,
    }
    ours = ns["batch step"] - min(rebuilt, carried)  # everything but the physics call in its cheaper form
    return {"num_envs": n, "inner": inner, "mjx_impl": env.mjx_impl, "ns_per_env_step": ns, "cost_ns_per_env_step": costs,
            "ours_ns_per_env_step": ours, "ours_share": ours / ns["batch step"]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--inner", type=int, default=20, help="physics steps per timed call (lax.scan)")
    p.add_argument("--mjx-impl", default="jax", choices=MJX_IMPLS)
    p.add_argument("--mjx-jacobian", default="sparse", choices=MJX_JACOBIANS)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.num_envs < 1 or args.inner < 1:
        p.error("--num-envs and --inner must be positive")
    model = load_model()
    m, d0 = put_physics_model(model, args.mjx_impl, args.mjx_jacobian)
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
    rows = []
    if args.mjx_impl == "jax":  # the stage functions are the JAX implementation's
        prev = timed(prefix(0), batch)  # the checksum alone, subtracted from the first stage
        for k in range(1, len(STAGES) + 1):
            t = timed(prefix(k), batch)
            rows.append({"stage": STAGES[k - 1][0], "cumulative_ns_per_env_step": 1e9 * t / steps,
                         "stage_ns_per_env_step": 1e9 * (t - prev) / steps})
            prev = t
    full = jax.jit(jax.vmap(lambda d: jax.lax.scan(lambda d, _: (mjx.step(m, d), None), d, None, length=args.inner)[0].qpos))
    t_full = timed(full, batch)
    dev = jax.devices()[0]
    print(f"device {dev.platform}:{getattr(dev, 'device_kind', '')}, N={args.num_envs}, mjx_impl {args.mjx_impl}, "
          f"jacobian {args.mjx_jacobian}; ns per env physics step")
    for r in rows:
        print(f"  + {r['stage']:<17} {r['stage_ns_per_env_step']:9.1f}   (cumulative {r['cumulative_ns_per_env_step']:9.1f})")
    print(f"  mjx.step          {1e9 * t_full / steps:9.1f}", flush=True)
    env = MjxQuadTrack("train", physics="mjx", mjx_impl=args.mjx_impl, mjx_jacobian=args.mjx_jacobian)
    parts = batch_breakdown(env, args.num_envs, args.inner)
    print("batch step, ns per env step (policy step of %d substeps):" % env.config.timing.n_substeps)
    for k, v in parts["ns_per_env_step"].items():
        print(f"  {k:<48} {v:9.1f}")
    print("cost by difference:")
    for k, v in parts["cost_ns_per_env_step"].items():
        print(f"  {k:<48} {v:9.1f}")
    print(f"  QuadTrack's own share of the batch step: {parts['ours_share']:.0%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}", "num_envs": args.num_envs,
                       "mjx_impl": args.mjx_impl, "mjx_jacobian": args.mjx_jacobian, "host": host_hardware(),
                       "stages": rows, "mjx_step_ns_per_env_step": 1e9 * t_full / steps, "batch": parts}, f, indent=2)


if __name__ == "__main__":
    main()

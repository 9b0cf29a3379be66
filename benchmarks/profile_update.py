"""Where the JAX learner's PPO update spends its time, and what its levers buy: the update of
one rollout timed alone (after compilation) for each matmul precision (at the first mini-batch
count) and each mini-batch count (at the default precision),
with the parameters it produces compared against the default's (so a faster form is only
taken where the result stays within tolerance). Also the parts of one update: GAE and the
flattening of the rollout, one mini-batch step, one epoch's shuffle and gathers.

    python benchmarks/profile_update.py --num-envs 65536 --json update.json
    python benchmarks/profile_update.py --num-envs 256 --repeats 1     # CPU smoke run
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from quad_envs.agents.jax_learner import make_learner  # noqa: E402
from quad_envs.agents.options import preset_options  # noqa: E402
from quad_envs.agents.ppo_jax import gae  # noqa: E402
from quad_envs.benchmark.provenance import hardware as host_hardware  # noqa: E402
from profile_mjx import timed as best_time  # noqa: E402  (this folder: the best of repeated timed calls)

PRECISIONS = ("default", "tensorfloat32", "bfloat16", "float32")


def flat_params(params) -> np.ndarray:
    return np.concatenate([np.asarray(x, np.float64).ravel() for x in jax.tree.leaves(params)])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=65536)
    p.add_argument("--n-steps", type=int, default=16)
    p.add_argument("--mini-batches", type=int, nargs="+", default=[8, 4, 2])
    p.add_argument("--precisions", nargs="+", choices=PRECISIONS, default=list(PRECISIONS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.num_envs < 1 or args.n_steps < 1 or args.repeats < 1:
        p.error("--num-envs, --n-steps and --repeats must be positive")
    base = preset_options("reference", num_envs=args.num_envs, n_steps=args.n_steps, physics="rigid_body")  # Table I's network
    ppo, _ = make_learner(base)
    runner = ppo.init(jax.random.PRNGKey(0))
    runner, traj, last_value, _ = jax.jit(ppo.rollout)(runner)
    jax.block_until_ready(last_value)
    s = ppo.s
    n_batch = s.num_envs * s.n_steps
    dev = jax.devices()[0]
    result = {"device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}", "host": host_hardware(),
              "num_envs": args.num_envs, "n_steps": args.n_steps, "samples": n_batch, "n_epochs": s.n_epochs,
              "net_arch": list(s.net_arch), "runs": [], "parts": {}}
    print(f"device {result['device']}, {n_batch:,} samples per update, {s.n_epochs} epochs")

    # parts of the default update
    g = jax.jit(lambda t, v: gae(t.reward, t.value, t.done, v, s.gamma, s.gae_lambda))
    result["parts"]["gae_s"] = best_time(g, traj, last_value, repeats=args.repeats)
    perm = jax.jit(lambda k: jax.random.permutation(k, n_batch).reshape(s.mini_batches, -1))
    result["parts"]["permutation_s"] = best_time(perm, jax.random.PRNGKey(1), repeats=args.repeats)
    idx = perm(jax.random.PRNGKey(1))[0]
    gather = jax.jit(lambda x, i: jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[i], x))
    result["parts"]["gather_minibatch_s"] = best_time(gather, traj, idx, repeats=args.repeats)
    for k, v in result["parts"].items():
        print(f"  {k:<22} {1e3 * v:9.2f} ms")

    reference = None
    for mb in args.mini_batches:
        if n_batch % mb:
            continue
        ppo_mb, _ = make_learner(dataclasses.replace(base, mini_batches=mb))
        # every precision at the first mini-batch count, the default one at the others
        for prec in (args.precisions if mb == args.mini_batches[0] else args.precisions[:1]):
            with jax.default_matmul_precision(prec if prec != "default" else None):
                update = jax.jit(ppo_mb.update)
                t0 = time.perf_counter()
                out = update(runner, traj, last_value)
                jax.block_until_ready(out)
                compile_s = time.perf_counter() - t0
                t = best_time(update, runner, traj, last_value, repeats=args.repeats)
            params = flat_params(out[0].params)
            row = {"mini_batches": mb, "precision": prec, "update_s": t, "compile_s": compile_s,
                   "samples_per_s": n_batch * s.n_epochs / t}
            if mb == args.mini_batches[0] and prec == args.precisions[0]:
                reference = (params, flat_params(runner.params))
            elif reference is not None and mb == args.mini_batches[0]:
                moved = np.linalg.norm(reference[0] - reference[1])
                row["param_change_rel_to_update"] = float(np.linalg.norm(params - reference[0]) / max(moved, 1e-30))
            result["runs"].append(row)
            extra = f", differs from the default by {row['param_change_rel_to_update']:.1e} of the update" \
                if "param_change_rel_to_update" in row else ""
            print(f"  mini-batches {mb:>2} precision {prec:>13}: update {1e3 * t:9.1f} ms "
                  f"({row['samples_per_s']:,.0f} samples/s){extra}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

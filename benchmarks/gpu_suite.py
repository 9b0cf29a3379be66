"""Every GPU measurement of QuadTrack in one run: MJX throughput beside the hand-written step,
MJX's JAX and Warp implementations (Warp where ``pip install '.[warp]'`` made it importable),
the stage profiles, the PPO update's levers, end-to-end training speed of both learners, and
time-to-quality.

    python benchmarks/gpu_suite.py OUT_DIR                 # the whole suite
    python benchmarks/gpu_suite.py OUT_DIR --small         # tiny sizes: a CPU smoke run (tested)
    python benchmarks/gpu_suite.py OUT_DIR --only mjx,profile,update    # physics and update only
    python benchmarks/gpu_suite.py OUT_DIR --only train,time_to_quality # the learners

Each stage runs as its own subprocess with a time limit and writes its JSON and log into
OUT_DIR as it finishes, so a run cut off midway still leaves what it measured.
``OUT_DIR/suite.json`` collects the machine description and every stage's result, and the
summary table is printed at the end (and written to ``OUT_DIR/summary.md``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks"


def _warp_problem() -> str | None:
    try:
        from quad_envs.runtimes.mjx_env import warp_problem
    except Exception as exc:  # recorded, not fatal
        return f"{type(exc).__name__}: {exc}"
    return warp_problem()


def _stages(small: bool, out: Path, ttq_budget: float = 120.0, warp: bool = False) -> list[tuple[str, list[str], int]]:
    """(name, argv, time limit in s). ``small`` shrinks every size for a CPU smoke run; ``warp``
    adds MJX's Warp implementation beside its JAX one."""
    py = sys.executable
    ns = ["64", "128"] if small else ["4096", "65536", "262144"]  # the time-to-quality size and the large ones
    mjx_steps = "5" if small else "50"
    impls = ["jax", "warp"] if warp else ["jax"]
    stages = [
        ("mjx", [py, str(BENCH / "bench_mjx.py"), "--num-envs", *ns, "--steps", mjx_steps, "--repeats", "2",
                 "--mjx-impl", *impls, "--mjx-jacobian", "sparse", "dense",
                 "--adapter-envs", "64" if small else "4096", "--adapter-steps", "5" if small else "30",
                 "--json", str(out / "mjx.json")], 420),
        ("mjx_variants", [py, str(BENCH / "bench_mjx.py"), "--num-envs", ns[-1] if small else "65536",
                          "--steps", mjx_steps, "--repeats", "2", "--adapter-envs", "--variants",
                          "--json", str(out / "mjx_variants.json")], 300),
    ]
    for impl in impls:
        stages.append((f"profile_{impl}", [py, str(BENCH / "profile_mjx.py"), "--num-envs", "64" if small else "65536",
                                           "--inner", "2" if small else "10", "--mjx-impl", impl,
                                           "--json", str(out / f"profile_{impl}.json")], 300))
    stages.append(("update", [py, str(BENCH / "profile_update.py"), "--num-envs", "64" if small else "65536",
                              "--repeats", "1" if small else "3", "--json", str(out / "update.json")]
                   + (["--mini-batches", "8", "--precisions", "default", "bfloat16"] if small else []), 240))
    train_sizes = [("sb3", "64", "jax"), ("jax", "64", "jax")] if small else [  # (learner, envs, MJX implementation)
        ("sb3", "4096", "jax"), ("jax", "4096", "jax"), ("jax", "16384", "jax"), ("jax", "65536", "jax")]
    if warp and not small:
        train_sizes.append(("jax", "65536", "warp"))
    for learner, n, impl in train_sizes:
        name = f"train_{learner}_{n}" + ("_warp" if impl == "warp" else "")
        argv = [py, str(BENCH / "bench_train.py"), "--learner", learner, "--num-envs", n, "--mjx-impl", impl,
                "--json", str(out / f"{name}.json")]
        if learner == "jax" and n == ("64" if small else "65536") and impl == "jax":
            argv += ["--physics", "mjx", "rigid_body"]
        if small:
            argv += ["--steps", "2048"]
        stages.append((name, argv, 240))
    budget = "20" if small else str(ttq_budget)
    stages.append(("time_to_quality", [py, str(BENCH / "time_to_quality.py"), "--time-budget", budget,
                                       "--out", str(out / "ttq_run"), "--json", str(out / "time_to_quality.json")]
                   + (["--small"] if small else ["--", "--num-envs", "4096"]), 420))
    return stages


def machine() -> dict:
    info = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "host": platform.node(), "python": platform.python_version(), "cpu_count": os.cpu_count()}
    if shutil.which("nvidia-smi"):
        q = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
                           capture_output=True, text=True, timeout=30)
        info["gpus"] = [line.strip() for line in q.stdout.splitlines() if line.strip()]
    for mod in ("jax", "jaxlib", "torch", "mujoco", "mujoco.mjx", "stable_baselines3", "optax", "numpy"):
        try:
            m = __import__(mod, fromlist=["_"])
            info[mod] = getattr(m, "__version__", "?")
        except Exception as exc:  # recorded, not fatal: a stage needing it will fail on its own
            info[mod] = f"missing ({type(exc).__name__})"
    try:
        import jax

        info["jax_devices"] = [f"{d.platform}:{getattr(d, 'device_kind', '')}" for d in jax.devices()]
    except Exception as exc:
        info["jax_devices"] = f"error: {exc}"
    return info


def _load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def summary(out: Path) -> str:
    """One markdown table of the headline figures found in OUT_DIR."""
    rows = []
    for mjx in filter(None, (_load(out / "mjx.json"), _load(out / "mjx_variants.json"))):
        by = {}
        for r in mjx.get("runs", []):
            by[(r["physics"], r.get("variant", "plain"), r["num_envs"])] = r
        for (physics, variant, n), r in sorted(by.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2])):
            ratio = ""
            if physics == "mjx" and ("rigid_body", variant, n) in by:
                ratio = f"{r['steps_per_s'] / by[('rigid_body', variant, n)]['steps_per_s']:.2f} of rigid_body"
            rows.append((f"env batch {physics} ({variant}) N={n:,}", f"{r['steps_per_s']:,.0f} steps/s",
                         f"compile {r['compile_s']:.1f} s {ratio}".strip()))
        for r in mjx.get("adapter", []):
            rows.append((f"SB3 adapter N={r['num_envs']:,}", f"{r['steps_per_s']:,.0f} steps/s", "host round trip"))
    for f in sorted(out.glob("profile_*.json")):
        prof = _load(f)
        if not prof:
            continue
        rows.append((f"mjx.step ({prof.get('mjx_impl', 'jax')}) N={prof['num_envs']:,}",
                     f"{prof['mjx_step_ns_per_env_step']:.1f} ns/step",
                     ", ".join(f"{s['stage']} {s['stage_ns_per_env_step']:.1f}" for s in prof["stages"])))
        batch = prof.get("batch")
        if batch:
            rows.append((f"batch step ({prof.get('mjx_impl', 'jax')}): QuadTrack's own share",
                         f"{100 * batch['ours_share']:.0f}%",
                         ", ".join(f"{k} {v:.2f} ns" for k, v in batch["cost_ns_per_env_step"].items())))
    upd = _load(out / "update.json")
    if upd:
        for r in upd.get("runs", []):
            rows.append((f"PPO update N={upd['num_envs']:,} mini-batches {r['mini_batches']} {r['precision']}",
                         f"{1e3 * r['update_s']:.0f} ms",
                         f"{r['samples_per_s']:,.0f} samples/s" + (f", differs by {r['param_change_rel_to_update']:.1e}"
                                                                   if "param_change_rel_to_update" in r else "")))
    for f in sorted(out.glob("train_*.json")):
        for r in (_load(f) or {}).get("runs", []):
            split = r.get("time_split_s", {})
            rows.append((f"train {r['learner']} ({r['physics']}, {r.get('mjx_impl', 'jax')}) N={r['num_envs']:,}",
                         f"{r['steady_steps_per_s']:,.0f} steps/s",
                         ", ".join(f"{k} {v:.1f}" for k, v in split.items() if isinstance(v, (int, float)))))
    ttq = _load(out / "time_to_quality.json")
    if ttq:
        rows.append(("time to quality", f"{ttq.get('train_wall_s', float('nan')):.0f} s training",
                     ttq.get("summary", "")))
    lines = ["| measure | figure | detail |", "| --- | ---: | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out_dir", type=Path)
    p.add_argument("--small", action="store_true", help="tiny sizes, for a CPU smoke run")
    p.add_argument("--ttq-budget", type=float, default=120.0, help="time-to-quality training seconds (default 120)")
    p.add_argument("--only", default=None, help="comma-separated stage names (default: all)")
    args = p.parse_args(argv)
    out = args.out_dir
    out.mkdir(parents=True, exist_ok=True)
    warp_problem = _warp_problem()
    stages = _stages(args.small, out, args.ttq_budget, warp=warp_problem is None)
    if args.only:
        wanted = set(args.only.split(","))
        names = {s[0] for s in stages}

        def picks(w, name):  # an exact stage name, or the prefix of several (train -> train_*)
            return name == w or (w not in names and name.startswith(w))

        unknown = {w for w in wanted if not any(picks(w, s[0]) for s in stages)}
        if unknown:
            p.error(f"unknown stages {sorted(unknown)}; known: {[s[0] for s in stages]}")
        order = args.only.split(",")  # in the order given
        stages = sorted((s for s in stages if any(picks(w, s[0]) for w in wanted)),
                        key=lambda s: min(i for i, w in enumerate(order) if picks(w, s[0])))
    suite = {"machine": dict(machine(), mjx_warp=warp_problem or "available"), "stages": {}}
    (out / "suite.json").write_text(json.dumps(suite, indent=2))
    print(json.dumps(suite["machine"], indent=2), flush=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1", XLA_PYTHON_CLIENT_PREALLOCATE="false")
    for name, cmd, limit in stages:
        t0 = time.perf_counter()
        print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
        with open(out / f"{name}.log", "w") as log:
            try:
                rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, timeout=limit, env=env, cwd=REPO).returncode
            except subprocess.TimeoutExpired:
                rc = "timeout"
        wall = time.perf_counter() - t0
        suite["stages"][name] = {"rc": rc, "wall_s": round(wall, 1), "limit_s": limit}
        (out / "suite.json").write_text(json.dumps(suite, indent=2))
        tail = (out / f"{name}.log").read_text().splitlines()[-3:]
        print(f"   rc={rc} in {wall:.0f} s; " + " | ".join(tail), flush=True)
    table = summary(out)
    (out / "summary.md").write_text(table + "\n")
    print(table)
    return 0 if all(s["rc"] == 0 for s in suite["stages"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())

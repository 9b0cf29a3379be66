"""Train several configurations x seeds of ``quadtrack-train`` at once on one machine (a GPU runs
several small-batch JAX runs side by side), each to the same number of env steps, within one
wall-clock deadline. Evaluate the run folders afterwards with ``benchmarks/evaluate_runs.py``.

    python benchmarks/sweep.py OUT --seeds 0 1 2 --total-steps 60000000 --parallel 6 --deadline 480 \\
        --config recipe= --config timed30="--timed-fraction 0.3"

Each ``--config NAME=ARGS`` adds ``quadtrack-train`` options to the default recipe. Runs start in
the order given (configs, then seeds), ``--parallel`` at a time; each gets ``--time-budget`` of what
is left of the deadline, so a run cut short still writes its policy. ``OUT/sweep.json`` records
every run's command, exit status, wall time and env steps, written as each run ends; a second
sweep into the same folder adds its runs to it.

A run longer than one machine's spell: give ``--time-budget`` (the schedules' budget, larger than
the deadline, so that the steps drive the anneal). At the deadline every run still going gets
SIGTERM and writes its checkpoint (SIGKILL follows after ``STOP_GRACE_S``); the same sweep again
with ``--resume`` continues each run folder that holds one (``quadtrack-train --resume``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

STOP_GRACE_S = 60.0  # after the deadline's SIGTERM, the time a run has to write its checkpoint


def parse_config(text: str) -> tuple[str, list[str]]:
    name, sep, args = text.partition("=")
    if not sep or not name or not name.replace("_", "").isalnum():
        raise argparse.ArgumentTypeError(f"--config wants NAME=ARGS with NAME made of letters, digits and _, got {text!r}")
    return name, shlex.split(args)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path, help="folder for the run folders and sweep.json")
    p.add_argument("--config", type=parse_config, action="append", required=True, metavar="NAME=ARGS")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--total-steps", type=int, required=True, help="env steps per run")
    p.add_argument("--parallel", type=int, default=4, help="runs at a time (default 4)")
    p.add_argument("--deadline", type=float, required=True, help="wall-clock seconds for the whole sweep")
    p.add_argument("--time-budget", type=float, default=None,
                   help="each run's --time-budget (default: what is left of the deadline, less 20 s)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run folders that hold a checkpoint (quadtrack-train --resume)")
    args = p.parse_args(argv)
    if args.parallel < 1 or args.total_steps < 1 or args.deadline <= 0:
        p.error("--parallel, --total-steps and --deadline must be positive")
    if args.time_budget is not None and args.time_budget <= 0:
        p.error("--time-budget must be positive")
    args.out.mkdir(parents=True, exist_ok=True)
    queue = [(f"{name}_s{seed}", extra, seed) for name, extra in args.config for seed in args.seeds]
    t0 = time.monotonic()
    running: dict[str, tuple[subprocess.Popen, float, list[str]]] = {}
    logs: dict[str, object] = {}
    stopped: set[str] = set()
    summary = args.out / "sweep.json"
    try:
        record: dict[str, dict] = json.loads(summary.read_text()) if summary.exists() else {}
    except ValueError:
        p.error(f"{summary} is not JSON; move it away or pick another folder")

    def finish(name: str, proc: subprocess.Popen, started: float, cmd: list[str]) -> None:
        run = {}
        try:
            run = json.loads((args.out / name / "run.json").read_text())
        except (OSError, ValueError):
            pass
        earlier = record.get(name) if "--resume" in cmd else None  # the segment this one continues
        record[name] = {"command": cmd, "returncode": proc.returncode, "wall_s": round(time.monotonic() - started, 1),
                        "env_steps": run.get("env_steps"), "policy": (args.out / name / "policy.npz").exists(),
                        **({"continues": earlier} if earlier else {})}
        print(f"[sweep {time.monotonic() - t0:6.0f} s] {name}: rc {proc.returncode}, "
              f"{record[name]['env_steps']} steps in {record[name]['wall_s']} s", flush=True)
        summary.write_text(json.dumps(record, indent=2) + "\n")

    while queue or running:
        for name, (proc, started, cmd) in list(running.items()):
            if proc.poll() is not None:
                finish(name, proc, started, cmd)
                del running[name]
                logs.pop(name).close()
        left = args.deadline - (time.monotonic() - t0)
        while queue and len(running) < args.parallel and left > 30:
            name, extra, seed = queue.pop(0)
            budget = str(int(args.time_budget if args.time_budget is not None else left - 20))
            control = ["--total-steps", str(args.total_steps), "--time-budget", budget,
                       "--out", str(args.out / name), "--no-progress-bar", "--no-tensorboard"]
            resume = args.resume and (args.out / name / "run.json").is_file()
            # a resumed run gets its config too: quadtrack-train warns of any option that differs from its record
            cmd = [sys.executable, "-m", "quad_envs.agents.train", *(["--resume"] if resume else []),
                   *extra, "--seed", str(seed), *control]
            logs[name] = open(args.out / f"{name}.log", "a" if resume else "w")
            running[name] = (subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT), time.monotonic(), cmd)
            print(f"[sweep {time.monotonic() - t0:6.0f} s] {'resume' if resume else 'start'} {name}: "
                  f"{shlex.join(extra)}", flush=True)
        if left <= 30:
            queue.clear()
        if left <= 0:  # one SIGTERM (a second one ends a run at once): it writes its checkpoint and policy
            for name, (proc, _, _) in running.items():
                if left <= -STOP_GRACE_S:
                    proc.kill()
                elif name not in stopped:
                    proc.send_signal(signal.SIGTERM)
                    stopped.add(name)
        time.sleep(1.0)
    summary.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Which timed-reference goals the vehicle can fly at all: the sideways acceleration each path
takes at each commanded speed against the most the MJCF's rotors give.

    python benchmarks/timed_feasibility.py                       # common 14 at 2 and 4 m/s
    python benchmarks/timed_feasibility.py --speeds 1,2,3,4 --json out.json
    python benchmarks/timed_feasibility.py --vehicle racer --speeds 1,2,3,4,5,6

The computation is :mod:`quad_envs.benchmark.feasibility` (``quadtrack-bench --reference-mode
timed`` reports the same share per trajectory and speed): flying a curve of curvature kappa at
speed v takes v^2 kappa sideways; at constant height the rotors give at most
sqrt((4 f_max / m)^2 - g^2) (``VehicleParams.max_sideways_accel``: 19.1 m/s^2 for the Crazyflie,
thrust to weight 2.18; 32.1 for the hummingbird, 3.42; 44.2 for the racer, 4.61). A path is
also out of reach when its schedule (from rest at the task's 5 m/s^2 ramp) does not reach its
end within the episode (``--max-steps``, 1600 policy steps of 0.01 s: 16 s).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from quad_envs import trajectories
from quad_envs.benchmark.feasibility import path_feasibility, sideways_accel_limit, timed_limits
from quad_envs.task.model import DEFAULT_VEHICLE, VehicleParams, load_model


def feasibility(name: str, speeds, a_max: float, time_limit: float, accel: float) -> dict:
    """Per speed: the largest sideways acceleration the path takes, the share of its length
    that takes more than ``a_max``, the schedule's duration and whether it ends in time."""
    traj = trajectories.load(name)
    s, kappa = trajectories.curvature_profile(traj.points)
    row = {"name": name, "length_m": float(traj.length), "max_curvature": float(kappa.max())}
    for v in speeds:
        f = path_feasibility(traj.points, v, a_max, time_limit, accel)
        row[f"{v:g}"] = {"max_accel": f["max_sideways_accel"], "share_over_limit": 1.0 - f["share_within_limit"],
                         "schedule_s": f["schedule_s"], "within_time": f["within_time"], "feasible": f["feasible"]}
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trajectories", default="common", help="a tag or comma-separated names (default: common)")
    p.add_argument("--speeds", default="2,4", help="comma-separated speeds, m/s (default: 2,4)")
    p.add_argument("--vehicle", default=DEFAULT_VEHICLE, metavar="NAME|MJCF",
                   help="crazyflie, hummingbird, racer or the path of an MJCF (default: crazyflie)")
    p.add_argument("--max-steps", type=int, default=None, help="episode length in policy steps (default: the task's 1600)")
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = p.parse_args(argv)
    try:
        speeds = [float(v) for v in args.speeds.split(",")]
        if not all(math.isfinite(v) and v > 0 for v in speeds):
            raise ValueError
    except ValueError:
        p.error(f"--speeds must be positive numbers, e.g. 2,4; got {args.speeds!r}")
    try:
        names = trajectories.resolve_trajectories(args.trajectories.split(","))
    except (KeyError, ValueError, FileNotFoundError) as exc:
        p.error(f"--trajectories {args.trajectories!r}: {exc}")
    try:
        vehicle = VehicleParams.from_model(load_model(vehicle=args.vehicle))
    except ValueError as exc:
        p.error(f"--vehicle: {exc}")
    if args.max_steps is not None and args.max_steps < 1:
        p.error(f"--max-steps must be >= 1, got {args.max_steps}")
    a_max = sideways_accel_limit(vehicle)
    time_limit, accel = timed_limits({"timing": {"max_steps": args.max_steps}} if args.max_steps else None)
    rows = [feasibility(n, speeds, a_max, time_limit, accel) for n in names]
    print(f"vehicle {args.vehicle}: most sideways acceleration at constant height: {a_max:.1f} m/s^2 "
          f"(thrust to weight {vehicle.max_total_thrust / vehicle.hover_thrust:.2f})\n")
    head = " | ".join(f"{v:g} m/s: most needed, share over, schedule s" for v in speeds)
    print(f"| trajectory | length m | {head} |")
    print("| --- | ---: |" + " ---: |" * len(speeds))
    for r in rows:
        cells = " | ".join(f"{r[f'{v:g}']['max_accel']:.0f} m/s^2, {100 * r[f'{v:g}']['share_over_limit']:.0f}%, "
                           f"{r[f'{v:g}']['schedule_s']:.1f}" + ("" if r[f"{v:g}"]["within_time"] else " (too long)")
                           for v in speeds)
        print(f"| {r['name']} | {r['length_m']:.1f} | {cells} |")
    for v in speeds:
        ok = [r["name"] for r in rows if r[f"{v:g}"]["feasible"]]
        print(f"\n{v:g} m/s: {len(ok)}/{len(rows)} feasible (within the limit everywhere, ending within "
              f"{time_limit:g} s): {', '.join(ok)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"vehicle": args.vehicle, "thrust_to_weight": vehicle.thrust_to_weight,
                                         "max_sideways_accel": a_max, "episode_s": time_limit, "reference_accel": accel,
                                         "speeds": speeds, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

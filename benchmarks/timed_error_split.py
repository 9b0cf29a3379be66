"""Where a policy's timed-reference error comes from: one episode per trajectory and speed on the
CPU env, the error vector (scheduled point - position) split along the drone's velocity (+ =
behind the target) and across it, over the whole episode and over its second half (past the
start transient, while the target runs at full speed), and over the end window, the last
``n_targets`` x 0.1 s, in which the observed schedule points stop at the last waypoint unless
the policy observes them past it (``observe_schedule_past_end``; the error there, and the
drone's mean speed against the reference's):

    python benchmarks/timed_error_split.py --policy pretrained_timed --trajectories line_x,circle \\
        --speeds 0.5,1,2 --json split.json

The scheduled point comes from ``quad_envs.task.timed`` (the env's own functions); each step's
computed distance is checked against the env's ``tracking_error``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from quad_envs.benchmark.evaluate import episode_steps, start_episode
from quad_envs.benchmark.policies import load_policy_spec, policy_env_kwargs
from quad_envs.benchmark.provenance import hardware
from quad_envs.benchmark.variants import parse_speeds
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task import timed
from quad_envs.task.config import make_config


def scheduled_points(env, speed: float):
    """``point(step)``: the scheduled point after ``step`` policy steps on ``env``'s path."""
    points = np.asarray(env.trajectory.points, dtype=np.float64)
    table, accel = timed.path_table(points, xp=np), float(env.config.task.reference_accel)

    def point(step: int) -> np.ndarray:
        arc = timed.schedule_arc(step * env.ctrl_dt, speed, accel, xp=np)
        return np.array(timed.point_at(points, table, len(points), arc, xp=np)[0], dtype=np.float64)

    return point


def split(policy, env_kwargs: dict, trajectory: str, speed: float) -> dict:
    env = QuadTrackEnv(trajectory=trajectory, **env_kwargs, reference_mode="timed", reference_speed=speed)
    obs = start_episode(env, policy, trajectory, seed=0)
    point = scheduled_points(env, speed)
    along, cross, total, speeds, last = [], [], [], [], None
    for n, last in enumerate(episode_steps(env, policy, obs, trajectory), start=1):
        state = env.state()
        e = point(n) - np.asarray(state.pos, dtype=np.float64)
        norm = float(np.linalg.norm(e))
        if abs(norm - last.info["tracking_error"]) > 1e-6:
            raise RuntimeError(f"scheduled point disagrees with the env's tracking error at step {n} on {trajectory}")
        v = np.asarray(state.vel, dtype=np.float64)
        a = float(e @ v) / max(float(np.linalg.norm(v)), 1e-9)
        along.append(a)
        cross.append(float(np.sqrt(max(norm * norm - a * a, 0.0))))
        total.append(norm)
        speeds.append(float(np.linalg.norm(v)))
    h = len(total) // 2
    window = max(1, round(env.config.task.n_targets * timed.SCHEDULE_DT / env.ctrl_dt))
    cm = lambda xs: round(100.0 * float(np.mean(xs)), 3)  # noqa: E731
    return {"trajectory": trajectory, "speed": speed, "steps": len(total), "completed": bool(last.completed),
            "error_cm": cm(total), "second_half_error_cm": cm(total[h:]),
            "second_half_along_cm": cm(along[h:]), "second_half_cross_cm": cm(cross[h:]),
            "end_window_steps": window, "end_window_error_cm": cm(total[-window:]),
            "end_window_speed": round(float(np.mean(speeds[-window:])), 3)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="pretrained_timed", help="a policy file or name (default pretrained_timed)")
    p.add_argument("--trajectories", default="line_x,circle", help="comma-separated names (default line_x,circle)")
    p.add_argument("--speeds", default="0.5,1,2", help="comma-separated m/s (default 0.5,1,2)")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args(argv)
    try:
        speeds = parse_speeds(args.speeds)
    except ValueError as exc:
        p.error(str(exc))
    try:
        policy, description = load_policy_spec(args.policy, make_config(reference_mode="timed"))
        kwargs = policy_env_kwargs(policy)
        rows = [split(policy, kwargs, t, s) for t in args.trajectories.split(",") for s in speeds]
    except (ValueError, FileNotFoundError) as exc:
        print(f"timed_error_split: error: {exc}", file=sys.stderr)
        return 2
    print(f"{description}: timed error, second half of the episode (along: + = behind the target)")
    for r in rows:
        print(f"  {r['trajectory']:>14s} {r['speed']:4.1f} m/s: {r['error_cm']:6.2f} cm; second half "
              f"{r['second_half_error_cm']:5.2f} cm = along {r['second_half_along_cm']:+5.2f}, across "
              f"{r['second_half_cross_cm']:5.2f}; last {r['end_window_steps']} steps {r['end_window_error_cm']:5.2f} cm "
              f"at {r['end_window_speed']:.2f} m/s ({'completed' if r['completed'] else 'not completed'})")
    if args.json:
        meta = {"policy": description, "hardware": hardware(), "command": sys.argv}
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

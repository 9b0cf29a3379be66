"""Benchmark any callable: a policy is just ``obs (19,) -> action (4,)``.

    python examples/custom_policy.py --out out/chase.json            # the 14 common trajectories
    python examples/custom_policy.py --smoke                         # one short trajectory

The policy below is a small hand-written law ("chase the first target": a PD acceleration
command turned into body rates and collective thrust), standing in for yours: a trained
network from any library, a JAX function, an MPC. ``quad_envs.bench.evaluate`` flies it on the
CPU env and ``quad_envs.bench.write_json`` writes the result in the benchmark's format (with
the benchmark version, trajectory digests, env options and seeds in ``meta``).
"""

from __future__ import annotations

import argparse

import numpy as np

from quad_envs import bench
from quad_envs.task.observation import ObsLayout

MASS, MAX_THRUST, G = 0.028, 0.6, 9.81  # kg, N (four rotors), m/s^2: the default vehicle
MAX_RATE = np.array([10.0, 10.0, 5.0])  # rad/s at action +-1


class ChaseFirstTarget:
    """obs -> CTBR action. The observation's named parts (target offsets, quaternion w x y z,
    velocity, body rates) come from the env's ObsLayout, unscaled (docs/env.md)."""

    layout = ObsLayout()  # the default 19-number observation

    def __init__(self, kp: float = 6.0, kd: float = 3.5, k_att: float = 10.0):
        self.kp, self.kd, self.k_att = kp, kd, k_att

    def reset(self):  # called by evaluate() before every episode (a stateless law needs nothing)
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        parts = self.layout.decode(np.asarray(obs, dtype=np.float64))
        rel, (w, x, y, z), vel = parts.targets[0], parts.quat, parts.vel
        accel = self.kp * rel - self.kd * vel + np.array([0.0, 0.0, G])
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        z_body, z_des = R[:, 2], accel / np.linalg.norm(accel)
        rates = self.k_att * (R.T @ np.cross(z_body, z_des))  # tilt towards z_des, in body axes
        rates[2] = 0.0
        thrust = MASS * float(accel @ z_body)
        action = np.append(rates / MAX_RATE, 2.0 * thrust / MAX_THRUST - 1.0)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trajectories", default="common", help="comma-separated: a tag, names or CSV paths (default: common)")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="out/custom_policy.json", help="result JSON (default out/custom_policy.json)")
    p.add_argument("--smoke", action="store_true", help="one short trajectory (CI)")
    args = p.parse_args(argv)
    if args.smoke:
        args.trajectories = "line_x"
    specs = [t.strip() for t in args.trajectories.split(",") if t.strip()]
    results = bench.evaluate(ChaseFirstTarget(), specs, episodes=args.episodes, seed=args.seed)
    bench.write_json(results, args.out, meta={"policy": "examples/custom_policy.py ChaseFirstTarget"})
    print(bench.to_markdown(results, title="ChaseFirstTarget"))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A plain loop over ``gymnasium.make_vec("QuadTrack-v0", vectorization_mode="vector_entry_point")``
(the MJX batch as a Gymnasium VectorEnv), as another library's trainer runs it.

    python examples/vector_env.py --num-envs 1024 --steps 2000
    python examples/vector_env.py --smoke                     # 4 envs, short episodes (CI)

The env auto-resets in the same step (Gymnasium's SAME_STEP mode): when an env finishes,
the ``obs`` returned is already the next episode's first observation, and the finished
episode's last observation is in ``infos["final_obs"][i]`` where ``infos["_final_obs"][i]``
is True. A learner must store that one as the transition's next observation, and bootstrap
the value only when the episode was truncated, never when it terminated.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import quad_envs  # noqa: F401  (registers QuadTrack-v0)


def collect(num_envs: int, steps: int, seed: int = 0, **env_kwargs) -> dict:
    """Run a random-with-hover-bias policy for ``steps`` batched steps; return the transitions
    a learner would store (next_obs with the SAME_STEP final observations put back) and the
    finished episodes' returns and lengths."""
    envs = gym.make_vec("QuadTrack-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    rng = np.random.default_rng(seed)
    hover = np.array([0.0, 0.0, 0.0, 2 * 0.028 * 9.81 / 0.6 - 1], dtype=np.float32)  # collective thrust = weight
    obs, _ = envs.reset(seed=seed)
    buffer = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated", "truncated")}
    returns, lengths = [], []
    for _ in range(steps):
        action = np.clip(hover + 0.3 * rng.standard_normal((num_envs, 4)), -1, 1).astype(np.float32)
        next_obs, reward, terminated, truncated, infos = envs.step(action)
        real_next = next_obs.copy()
        if "_final_obs" in infos:  # some envs finished: their true next obs is final_obs
            done = infos["_final_obs"]
            real_next[done] = infos["final_obs"][done]
            returns += infos["episode_return"][done].tolist()
            lengths += infos["episode_length"][done].tolist()
        for key, value in zip(buffer, (obs, action, reward, real_next, terminated, truncated)):
            buffer[key].append(np.asarray(value))
        obs = next_obs  # already reset where done: the next episode's first observation
    envs.close()
    out = {k: np.stack(v) for k, v in buffer.items()}  # (steps, num_envs, ...)
    out["episode_returns"], out["episode_lengths"] = np.array(returns), np.array(lengths, dtype=np.int64)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=500, help="batched steps (default 500)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--smoke", action="store_true", help="4 envs, 40 steps, episodes of at most 10 steps (CI)")
    args = p.parse_args(argv)
    kwargs = {"max_steps": 10} if args.smoke else {}
    if args.smoke:
        args.num_envs, args.steps = 4, 40
    start = time.perf_counter()
    data = collect(args.num_envs, args.steps, args.seed, **kwargs)
    seconds = time.perf_counter() - start
    n = len(data["episode_returns"])
    mean_return = float(data["episode_returns"].mean()) if n else float("nan")
    print(f"{args.steps * args.num_envs} env steps in {seconds:.1f} s (with JIT compilation); {n} episodes "
          f"finished, mean return {mean_return:.2f}, mean length {data['episode_lengths'].mean() if n else 0:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

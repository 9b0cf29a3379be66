"""Fly a policy on one trajectory in the CPU env and save off-screen frames (MUJOCO_GL=egl):
a PNG strip of a few moments of the flight.

    MUJOCO_GL=egl python benchmarks/render_flight.py --policy pretrained --trajectory ouroboros --out flight.png
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quad_envs.bench import load_policy_spec, policy_env_kwargs  # noqa: E402
from quad_envs.runtimes.cpu_env import QuadTrackEnv  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="pretrained")
    p.add_argument("--trajectory", default="ouroboros")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--follow", type=float, default=0.9, help="chase-camera distance (m); 0 frames the whole path")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    args.follow = args.follow or None
    policy, _ = load_policy_spec(args.policy)
    env_kwargs = policy_env_kwargs(policy)
    env = QuadTrackEnv(trajectory=args.trajectory, render_mode="rgb_array", width=480, height=360, **env_kwargs)
    obs, _ = env.reset(seed=0)
    if hasattr(policy, "reset"):
        policy.reset()
    frames, positions, done, t = [], [], False, 0
    while not done:
        obs, _, term, trunc, info = env.step(policy(obs))
        positions.append(env.state().pos)
        done = term or trunc or info["completed"]
        t += 1
        if t % 40 == 0:
            env.render()  # creates the renderer
            frames.append((t, env._renderer.render(env.data, env._points, int(env._task.target_idx), follow=args.follow)))
    env.close()
    picks = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(args.frames, len(frames)))]
    fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks), 3.2))
    for ax, (step, frame) in zip(np.atleast_1d(axes), picks):
        ax.imshow(frame)
        ax.set_title(f"{args.trajectory}, t = {step * env.ctrl_dt:.1f} s", fontsize=10)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out} ({t} steps, completed={info['completed']})")


if __name__ == "__main__":
    main()

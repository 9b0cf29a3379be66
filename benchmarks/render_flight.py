"""Fly a policy on one trajectory in the CPU env and render it off-screen (MUJOCO_GL=egl on a
headless machine): a PNG strip of a few moments of the flight (--out *.png), or an animation
(--out *.gif, or *.mp4 when imageio and imageio-ffmpeg are installed) at --fps frames per
second of flight time, so it plays in real time, with the trajectory, time, speed and tracking
error drawn into each frame.

    MUJOCO_GL=egl python benchmarks/render_flight.py --policy pretrained --trajectory ouroboros --out flight.png
    MUJOCO_GL=egl python benchmarks/render_flight.py --policy pretrained --trajectory <held-out name> --out flight.gif
    MUJOCO_GL=egl python benchmarks/render_flight.py --policy pretrained --trajectory circle \\
        --reference-mode timed --speed 2.0 --out flight_timed.gif
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

PROG = "render_flight"
ANIMATED = (".gif", ".mp4")
STRIP_STEP = 40  # policy steps between the PNG strip's candidate frames
GIF_PALETTE_SAMPLE = 8  # frames the GIF's shared palette is drawn from


def _fail(msg: str):
    raise SystemExit(f"{PROG}: error: {' '.join(str(msg).split())}")


def _mp4_writer():
    """imageio's ffmpeg writer, or the one-line error saying to use .gif."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (imageio's ffmpeg plugin needs it)
    except ImportError:
        _fail("writing .mp4 needs imageio and imageio-ffmpeg (pip install imageio imageio-ffmpeg); "
              "use --out <name>.gif instead")
    return imageio


def overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """The frame with ``lines`` of text drawn at its top left, on a dark band."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    pad, y = 3, 2
    for line in lines:
        box = draw.textbbox((pad, y), line, font=font)
        draw.rectangle((box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1), fill=(0, 0, 0))
        draw.text((pad, y), line, fill=(255, 255, 255), font=font)
        y = box[3] + 3
    return np.asarray(img)


def fly(policy, env, width: int, height: int, *, frame_every: int, max_steps: int | None, follow: float | None,
        timed: bool, label: str):
    """Fly one episode; every ``frame_every`` policy steps, a rendered frame with its overlay.

    Returns (list of (step, frame, overlay lines), info of the last step, steps flown, mean
    tracking error, how the flight ended)."""
    from quad_envs.runtimes.rendering import PathRenderer
    from quad_envs.task.timed import path_table, point_at, schedule_arc

    # A shadow map beyond ~4x the frame adds nothing visible, and on a software GL (llvmpipe)
    # the model's 4096 px one is most of each frame's cost.
    quality = env.model.vis.quality
    quality.shadowsize = min(quality.shadowsize, max(512, 4 * max(width, height)))
    renderer = PathRenderer(env.model, width, height)
    try:
        obs, reset_info = env.reset(seed=0)
        if hasattr(policy, "reset"):
            policy.reset()
        speed_ref = reset_info.get("reference_speed")
        frames, errors, done, t, info = [], [], False, 0, {}
        while not done and (max_steps is None or t < max_steps):
            obs, _, term, trunc, info = env.step(policy(obs))
            t += 1
            errors.append(info["tracking_error"])
            done = term or trunc or info["completed"]
            if t % frame_every == 0 or done:
                task = env._task
                arc = schedule_arc(t * env.ctrl_dt, task.speed, env.config.task.reference_accel, xp=np)
                target = (np.array(point_at(env._points, path_table(env._points, xp=np), len(env._points), arc, xp=np)[0])
                          if timed else None)
                frame = renderer.render(env.data, env._points, int(task.target_idx), follow=follow, target=target)
                head = label + (f", timed {speed_ref:g} m/s" if timed else "")
                status = " completed" if info["completed"] else (" crashed" if term else "")
                now = (f"t {t * env.ctrl_dt:5.2f} s  {info['speed']:4.2f} m/s  "
                       f"err {100 * info['tracking_error']:5.2f} cm{status}")
                frames.append((t, frame, [head, now]))
    finally:
        renderer.close()
    if info.get("completed"):
        end = "completed"
    elif term:
        why = [k.replace("_", " ") for k in ("out_of_corridor", "below_floor", "nonfinite_state") if info.get(k)]
        end = f"crashed: {', '.join(why) or 'terminated'}"
    else:
        end = "time limit" if trunc else "stopped at --max-seconds"
    return frames, info, t, float(np.mean(errors)) if errors else float("nan"), end


def write_strip(frames, out: Path, n: int, label: str, ctrl_dt: float) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(n, len(frames)))]
    fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks), 3.2))
    for ax, (step, frame, _) in zip(np.atleast_1d(axes), picks):
        ax.imshow(frame)
        ax.set_title(f"{label}, t = {step * ctrl_dt:.1f} s", fontsize=10)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return len(picks)


def write_animation(frames, out: Path, frame_s: float) -> int:
    images = [overlay(frame, lines) for _, frame, lines in frames]
    if out.suffix.lower() == ".mp4":
        _mp4_writer().mimwrite(out, images, fps=1.0 / frame_s, macro_block_size=1)
    else:
        from PIL import Image

        pics = [Image.fromarray(im) for im in images]
        # One 128-colour palette from a sample of frames, without dithering: flat areas stay
        # flat, so the GIF compresses ~25% better than with per-frame palettes, and saves faster.
        sample = pics[:: max(1, len(pics) // GIF_PALETTE_SAMPLE)][:GIF_PALETTE_SAMPLE]
        mosaic = Image.new("RGB", (sample[0].width, sample[0].height * len(sample)))
        for i, pic in enumerate(sample):
            mosaic.paste(pic, (0, i * pic.height))
        palette = mosaic.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        pics = [pic.quantize(palette=palette, dither=Image.Dither.NONE) for pic in pics]
        pics[0].save(out, save_all=True, append_images=pics[1:], duration=round(1000 * frame_s), loop=0)
    return len(images)


def main(argv=None):
    p = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="pretrained", help="'baseline', 'pretrained', 'bc_clone' (any named policy) or a policy .npz")
    p.add_argument("--trajectory", default="ouroboros", help="a dataset name or a CSV path")
    p.add_argument("--out", type=Path, required=True, help="*.png (strip), *.gif or *.mp4 (animation)")
    p.add_argument("--frames", type=int, default=4, help="PNG strip: number of moments shown")
    p.add_argument("--fps", type=float, default=25.0,
                   help="animation: frames per second of flight time; every round(100 / fps)-th policy step "
                        "at 100 Hz is rendered and the file plays in real time (default 25)")
    p.add_argument("--width", type=int, default=None, help="frame width in pixels (default 320; 480 for .png)")
    p.add_argument("--height", type=int, default=None, help="frame height in pixels (default 240; 360 for .png)")
    p.add_argument("--max-seconds", type=float, default=None, help="stop the flight after this many seconds")
    p.add_argument("--reference-mode", choices=("waypoints", "timed"), default="waypoints",
                   help="the env's reference: waypoints (the report's) or timed (a point moving at --speed)")
    p.add_argument("--speed", type=float, default=None, help="timed reference speed (m/s; default the env's)")
    p.add_argument("--follow", type=float, default=0.9, help="chase-camera distance (m); 0 frames the whole path")
    args = p.parse_args(argv)

    suffix = args.out.suffix.lower()
    if suffix not in (".png",) + ANIMATED:
        p.error(f"--out must end in .png, .gif or .mp4, got {args.out}")
    if suffix == ".mp4":
        _mp4_writer()  # fail before flying
    animated = suffix in ANIMATED
    width = args.width or (320 if animated else 480)
    height = args.height or (240 if animated else 360)
    for name, value in (("--fps", args.fps), ("--width", width), ("--height", height), ("--frames", args.frames)):
        if not value > 0:
            p.error(f"{name} must be positive, got {value}")
    if suffix == ".mp4" and (width % 2 or height % 2):
        p.error(f"an .mp4 (H.264, yuv420p) needs an even --width and --height, got {width}x{height}")
    if args.max_seconds is not None and not args.max_seconds > 0:
        p.error(f"--max-seconds must be positive, got {args.max_seconds}")
    if args.speed is not None and args.reference_mode != "timed":
        p.error("--speed needs --reference-mode timed")
    if args.speed is not None and not args.speed > 0:
        p.error(f"--speed must be positive m/s, got {args.speed}")
    follow = args.follow or None

    from quad_envs.bench import load_policy_spec, policy_env_kwargs
    from quad_envs.runtimes.cpu_env import QuadTrackEnv
    from quad_envs.task.config import make_config

    try:
        policy, description = load_policy_spec(args.policy, make_config())
        env_kwargs = dict(policy_env_kwargs(policy))
        if args.reference_mode == "timed":
            env_kwargs["reference_mode"] = "timed"
            if args.speed is not None:
                env_kwargs["reference_speed"] = args.speed
        env = QuadTrackEnv(trajectory=args.trajectory, **env_kwargs)
    except (ValueError, FileNotFoundError, OSError) as exc:
        _fail(exc)
    frame_every = max(1, round(1.0 / (args.fps * env.ctrl_dt))) if animated else STRIP_STEP
    max_steps = None if args.max_seconds is None else max(1, round(args.max_seconds / env.ctrl_dt))
    label = env.trajectory.name
    try:
        frames, info, steps, mean_err, end = fly(policy, env, width, height, frame_every=frame_every, max_steps=max_steps,
                                            follow=follow, timed=args.reference_mode == "timed", label=label)
    except Exception as exc:
        if "OpenGL" in str(exc) or "EGL" in str(exc) or "GL" in type(exc).__name__:
            _fail(f"off-screen rendering failed ({exc}); on a headless machine set MUJOCO_GL=egl or osmesa")
        raise
    finally:
        env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if animated:
        n = write_animation(frames, args.out, frame_every * env.ctrl_dt)
    else:
        n = write_strip(frames, args.out, args.frames, label, env.ctrl_dt)
    size = os.path.getsize(args.out)
    print(f"wrote {args.out}: {n} frames, {width}x{height}, {size / 1e6:.2f} MB; {description} on {label}"
          f"{' (timed reference)' if args.reference_mode == 'timed' else ''}: {steps} steps "
          f"({steps * env.ctrl_dt:.2f} s), completed={bool(info.get('completed'))}"
          f"{'' if info.get('completed') else f' ({end})'}, "
          f"mean tracking error {100 * mean_err:.2f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())

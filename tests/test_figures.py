"""The README's figure tools: benchmarks/plot_learning_curve.py (both learners' progress.csv,
several seeds) and benchmarks/render_flight.py (PNG strip, animated GIF, timed reference)."""

import csv
import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(f"bench_script_{name}", REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


plc = _script("plot_learning_curve")

JAX_FIELDS = ["env_steps", "completed_fraction", "episode_length", "episode_return", "speed", "std",
              "tracking_error", "reward_progress", "wall_s", "steps_per_s"]


def _write(path, fields, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)
    return path


def jax_run(folder, slope, n=11, nan_every=3):
    """A JAX-learner progress.csv: tracking error = slope * env_steps / 1e6 cm, NaN episode
    columns every ``nan_every`` rows (no episode ended in that update)."""
    rows = []
    for i in range(n):
        steps = 100_000 * i
        ended = i % nan_every != 1
        rows.append({"env_steps": steps, "wall_s": 6.0 * i, "speed": 0.1 * i, "std": 1.0, "steps_per_s": 1.0,
                     "tracking_error": slope * steps / 1e6 / 100.0, "reward_progress": 0.0,
                     "completed_fraction": 0.05 * i if ended else math.nan,
                     "episode_return": 10.0 * i if ended else math.nan,
                     "episode_length": 100.0 if ended else math.nan})
    return _write(folder / "progress.csv", JAX_FIELDS, rows)


def sb3_run(path, n=6):
    fields = ["time/total_timesteps", "time/time_elapsed", "time/fps", "quadtrack/tracking_error",
              "quadtrack/speed", "quadtrack/captured", "quadtrack/completion_rate", "rollout/ep_rew_mean"]
    rows = [{"time/total_timesteps": 2048 * (i + 1), "time/time_elapsed": 30 * (i + 1), "time/fps": 70,
             "quadtrack/tracking_error": 0.05 - 0.005 * i, "quadtrack/speed": 0.2 * i, "quadtrack/captured": 0.1,
             "quadtrack/completion_rate": "" if i == 0 else 0.1 * i, "rollout/ep_rew_mean": 5.0 * i}
            for i in range(n)]
    return _write(path, fields, rows)


def test_reads_both_formats_skipping_nan_rows(tmp_path):
    jax = plc.read_run(jax_run(tmp_path / "seed0", slope=2.0).parent)
    assert jax.fmt == "jax" and jax.label == "seed0"
    x, y = jax.points("steps", "tracking_error")
    np.testing.assert_allclose(y, 2.0 * x / 1e6)  # in cm
    x, y = jax.points("minutes", "completed")
    assert len(x) == 11 - 4 and np.isfinite(y).all()  # rows 1, 4, 7, 10 had no ended episode
    np.testing.assert_allclose(x, 0.1 * np.array([0, 2, 3, 5, 6, 8, 9]))  # 6 s a row, in minutes
    assert jax.final()["action_std"] == 1.0 and len(jax.points("steps", "action_std")[0]) == 11
    sb3 = plc.read_run(sb3_run(tmp_path / "ppo" / "progress.csv"), label="sb3")
    assert sb3.fmt == "sb3" and sb3.label == "sb3"
    assert sb3.final()["tracking_error"] == pytest.approx(2.5) and sb3.final()["completed"] == pytest.approx(0.5)
    assert len(sb3.points("steps", "completed")[0]) == 5  # its empty first cell is skipped
    assert not sb3.points("steps", "action_std")[0].size  # not in this file: NaN, drawn as "not logged"


def test_resumed_run_clock_carries_on(tmp_path):
    # A resumed JAX run appends rows whose wall_s restarts near 0.
    rows = [{"env_steps": s, "wall_s": w, "tracking_error": 0.01} for s, w in
            ((1, 10.0), (2, 20.0), (3, 5.0), (4, 15.0))]
    run = plc.read_run(_write(tmp_path / "r" / "progress.csv", ["env_steps", "wall_s", "tracking_error"], rows))
    np.testing.assert_allclose(run.x["minutes"] * 60, [10, 20, 25, 35])


def test_sb3_resume_segments_are_joined(tmp_path):
    sb3_run(tmp_path / "run" / "progress.csv", n=3)
    sb3_run(tmp_path / "run" / "progress.resume1.csv", n=2)  # its clock restarts at 30 s
    run = plc.read_run(tmp_path / "run")
    assert len(run.x["steps"]) == 5
    np.testing.assert_allclose(run.x["minutes"] * 60, [30, 60, 90, 120, 150])


def test_mean_of_two_runs_on_the_common_grid(tmp_path):
    a = plc.read_run(jax_run(tmp_path / "a", slope=2.0))
    b = plc.read_run(jax_run(tmp_path / "b", slope=4.0, n=8))  # shorter: the grid stops at its end
    grid, mean, lo, hi = plc.mean_curve([a, b], "steps", "tracking_error", n=50)
    assert grid[0] == 0 and grid[-1] == pytest.approx(700_000)
    np.testing.assert_allclose(mean, 3.0 * grid / 1e6, atol=1e-9)
    np.testing.assert_allclose(lo, 2.0 * grid / 1e6, atol=1e-9)
    np.testing.assert_allclose(hi, 4.0 * grid / 1e6, atol=1e-9)
    # NaN rows are skipped, not read as zeros: episode return is 10 per row in both, and b's
    # last row (7) has none, so that panel's common range ends at row 6.
    grid, mean, _, _ = plc.mean_curve([a, b], "steps", "episode_return", n=31)
    assert grid[-1] == pytest.approx(600_000)
    np.testing.assert_allclose(mean, np.linspace(0, 60, 31), atol=1e-9)


def test_configs_are_drawn_without_the_mean_of_seeds(tmp_path):
    runs = [plc.read_run(jax_run(tmp_path / name, slope=s), name) for name, s in (("a", 1.0), ("b", 2.0))]
    assert plc.plot(runs, tmp_path / "seeds.png") == ["a", "b", "min-max", "mean of 2"]
    assert plc.plot(runs, tmp_path / "configs.png", show_mean=False) == ["a", "b"]
    assert plc.main([str(tmp_path / "a"), str(tmp_path / "b"), "--no-mean", "--out", str(tmp_path / "c.png")]) == 0


def test_cli_writes_png_and_json(tmp_path, capsys):
    runs = [jax_run(tmp_path / f"seed{i}", slope=1.0 + i).parent for i in range(2)]
    sb3 = sb3_run(tmp_path / "sb3" / "progress.csv")
    out, js = tmp_path / "figs" / "curve.png", tmp_path / "curve.json"
    assert plc.main([*map(str, runs), str(sb3), "--out", str(out), "--json", str(js), "--smooth", "3"]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads(js.read_text())
    assert list(summary["runs"]) == ["seed0", "seed1", "sb3"]
    err = summary["final_over_runs"]["tracking_error"]
    assert err["min"] == pytest.approx(1.0) and err["max"] == pytest.approx(2.5)
    assert err["mean"] == pytest.approx((1.0 + 2.0 + 2.5) / 3)
    assert "wrote" in capsys.readouterr().out
    # one run, labelled
    assert plc.main([str(runs[0]), "--label", "recipe", "--out", str(tmp_path / "one.png")]) == 0
    assert (tmp_path / "one.png").stat().st_size > 10_000


def test_cli_bad_inputs_one_line(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    header_only = tmp_path / "header" / "progress.csv"
    _write(header_only, ["env_steps", "wall_s"], [])
    other = _write(tmp_path / "other.csv", ["a", "b"], [{"a": 1, "b": 2}])
    out = str(tmp_path / "x.png")
    for args, msg in (([str(tmp_path / "missing.csv")], "no such file"),
                      ([str(tmp_path)], "not a run folder"),
                      ([str(empty)], "is empty"),
                      ([str(header_only.parent)], "is empty"),
                      ([str(other)], "neither a JAX learner's progress.csv")):
        with pytest.raises(SystemExit, match=msg) as exc:
            plc.main([*args, "--out", out])
        assert "\n" not in str(exc.value) and str(exc.value).startswith("plot_learning_curve: error:")
    run = jax_run(tmp_path / "ok", slope=1.0)
    with pytest.raises(SystemExit):  # argparse: 2 labels for 1 run
        plc.main([str(run), "--label", "a", "--label", "b", "--out", out])
    assert not Path(out).exists()


# ------------------------------------------------------------------ render_flight

def _render(tmp_path, *argsets):
    """Run render_flight.main for each argument list in one subprocess (MUJOCO_GL must be set
    before mujoco is imported); skip where off-screen GL is unavailable."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import json, render_flight as r\n"
            "for a in json.loads(sys.argv[2]): r.main(a)\n")
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.run([sys.executable, "-c", code, str(REPO / "benchmarks"), json.dumps(argsets)],
                          capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    if proc.returncode != 0 and ("OpenGL" in proc.stderr or "EGL" in proc.stderr or "rendering failed" in proc.stderr):
        pytest.skip(f"off-screen rendering unavailable: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_render_gif_png_and_timed(tmp_path):
    from PIL import Image

    gif, timed, strip = tmp_path / "line_x.gif", tmp_path / "timed.gif", tmp_path / "strip.png"
    out = _render(tmp_path,
                  ["--policy", "baseline", "--trajectory", "line_x", "--max-seconds", "0.3", "--width", "64",
                   "--height", "48", "--out", str(gif)],
                  ["--policy", "baseline", "--trajectory", "line_x", "--reference-mode", "timed", "--speed", "1.0",
                   "--max-seconds", "0.1", "--fps", "50", "--width", "64", "--height", "48", "--out", str(timed)],
                  ["--policy", "baseline", "--trajectory", "line_x", "--max-seconds", "0.4", "--frames", "2",
                   "--width", "64", "--height", "48", "--out", str(strip)])
    lines = out.strip().splitlines()
    assert len(lines) == 3
    # 0.3 s at 100 Hz, every 4th step (25 fps): 7 frames of 40 ms, looping.
    assert f"wrote {gif}: 7 frames, 64x48" in lines[0] and "stopped at --max-seconds" in lines[0]
    with Image.open(gif) as im:
        assert im.is_animated and im.n_frames == 7 and im.size == (64, 48)
        assert im.info["duration"] == 40 and im.info["loop"] == 0
    # timed: 0.1 s at 50 fps = every 2nd step
    assert f"wrote {timed}: 5 frames" in lines[1] and "(timed reference)" in lines[1]
    with Image.open(timed) as im:
        assert im.n_frames == 5 and im.info["duration"] == 20
    assert f"wrote {strip}: 1 frames" in lines[2]  # one strip candidate every 40 steps
    with Image.open(strip) as im:
        assert im.format == "PNG"


def test_render_mp4_without_ffmpeg_says_use_gif(tmp_path):
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
        pytest.skip("imageio-ffmpeg is installed: .mp4 is written")
    except ImportError:
        pass
    rf = _script("render_flight")
    with pytest.raises(SystemExit, match=r"needs imageio and imageio-ffmpeg .* use --out <name>\.gif"):
        rf.main(["--policy", "baseline", "--trajectory", "line_x", "--out", str(tmp_path / "f.mp4")])
    assert not (tmp_path / "f.mp4").exists()


def test_render_mp4_with_ffmpeg(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    mp4 = tmp_path / "f.mp4"
    out = _render(tmp_path, ["--policy", "baseline", "--trajectory", "line_x", "--max-seconds", "0.2",
                             "--width", "64", "--height", "48", "--out", str(mp4)])
    assert f"wrote {mp4}: 5 frames" in out
    with imageio.get_reader(mp4) as reader:
        assert reader.get_meta_data()["fps"] == pytest.approx(25) and sum(1 for _ in reader) == 5


def test_overlay_writes_the_text_into_the_frame():
    rf = _script("render_flight")
    frame = np.zeros((48, 160, 3), dtype=np.uint8)
    out = rf.overlay(frame, ["line_x", "t 0.10 s  1.00 m/s  err 0.50 cm"])
    assert out.shape == frame.shape and out.dtype == np.uint8 and not frame.any()  # input untouched
    light = (out > 128).all(-1)  # the font is anti-aliased
    first, second = light[:15].sum(), light[15:30].sum()
    assert first > 20 and second > 2 * first  # two lines, the second much longer
    assert not light[30:].any()


def test_render_bad_inputs_one_line(tmp_path):
    rf = _script("render_flight")
    with pytest.raises(SystemExit, match="unknown trajectory 'nope'"):
        rf.main(["--policy", "baseline", "--trajectory", "nope", "--out", str(tmp_path / "f.gif")])
    with pytest.raises(SystemExit, match="no such|not found|No such"):
        rf.main(["--policy", str(tmp_path / "missing.npz"), "--trajectory", "line_x", "--out", str(tmp_path / "f.gif")])
    for bad in (["--out", str(tmp_path / "f.jpg")], ["--out", str(tmp_path / "f.gif"), "--speed", "2"],
                ["--out", str(tmp_path / "f.gif"), "--fps", "0"]):
        with pytest.raises(SystemExit) as exc:
            rf.main(["--policy", "baseline", *bad])
        assert exc.value.code == 2  # argparse's one-line usage error

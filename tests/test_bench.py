"""The benchmark API and the quadtrack-bench CLI: metrics, JSON safety, errors, pictures."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_envs import bench
from quad_envs.bench import (TABLE_II, evaluate, main, polyline_distance, spearman, summarize,
                             to_json, to_markdown)
from quad_envs.benchmark.policy_file import MLPPolicy
from quad_envs.trajectories import COMPLEXITY_METHODS, names

REQUIRED = ("name", "mean_cm", "std_cm", "max_cm", "min_cm", "rmse_cm", "completed", "completion_rate",
            "crash_rate", "time_s", "mean_speed", "peak_speed", "episodes", "complexity", "null_reasons")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def baseline_results():
    return evaluate("baseline", ["line_x", "circle"], episodes=1, seed=0)


def strict_json(obj) -> dict:
    return json.loads(json.dumps(obj, allow_nan=False))


def cut_thrust(obs):
    return np.array([0.0, 0.0, 0.0, -1.0], dtype=np.float32)


# ------------------------------------------------------------------ evaluate


def test_baseline_completes_short_common_trajectories(baseline_results):
    """Measured with the default env: line_x 0.52 cm at 1.33 m/s, circle 0.54 cm at 1.58 m/s.
    1.0 cm is ~2x that and still below every Table II mean (1.08-1.86 cm)."""
    assert [r.name for r in baseline_results] == ["line_x", "circle"]
    for r in baseline_results:
        assert r.completed and r.completion_rate == 1.0 and r.crash_rate == 0.0
        assert r.mean_cm < 1.0
        assert r.min_cm <= r.mean_cm <= r.max_cm and r.std_cm >= 0
        assert r.rmse_cm < 1.5  # distance to the whole polyline, never far above the segment error
        assert 0.8 < r.mean_speed <= r.peak_speed < 3.0
        assert r.time_s == pytest.approx(r.steps * 0.01)
        assert r.time_s < 16.0
        assert r.beats_table_ii is True


def test_rows_have_all_fields_and_are_strict_json(baseline_results):
    rows = [strict_json(r.to_row()) for r in baseline_results]
    for row in rows:
        assert set(REQUIRED) <= set(row)
        assert set(row["complexity"]) == set(COMPLEXITY_METHODS)
        assert row["episodes"] == 1 and row["null_reasons"] == {}
        assert row["table_ii"]["mean_cm"] == TABLE_II[row["name"]][0]
    assert rows[0]["complexity"]["reference"] == 0.0  # a straight line
    doc = strict_json(to_json(baseline_results, {"policy": "baseline"}))
    assert doc["meta"]["policy"] == "baseline" and doc["meta"]["ctrl_dt"] == 0.01
    assert doc["summary"]["n_trajectories"] == 2 and doc["summary"]["all_completed"] is True
    assert doc["summary"]["spearman"] == {m: None for m in COMPLEXITY_METHODS}  # fewer than 3
    assert "at least 3" in doc["summary"]["null_reasons"]["spearman.curvature"]


def test_crashing_policy_gives_null_time_with_reason():
    (r,) = evaluate(cut_thrust, "line_x", episodes=2)
    assert "(crashed 2/2)" in to_markdown([r])  # never a low error without its crash beside it
    assert not r.completed and r.completion_rate == 0.0 and r.crash_rate == 1.0
    assert r.time_s is None
    assert all(e.crashed and e.steps < 100 for e in r.episodes)  # falls below z = 0.8 m
    row = strict_json(r.to_row())
    assert row["time_s"] is None and "no episode completed" in row["null_reasons"]["time_s"]
    assert row["beats_table_ii"] is False  # a crash never beats the reference
    strict_json(to_json([r]))


def test_nan_policy_is_refused_and_later_nans_are_counted():
    with pytest.raises(ValueError, match="non-finite"):
        evaluate(lambda obs: np.full(4, np.nan), "line_x")
    calls = {"n": 0}

    def late_nan(obs):
        calls["n"] += 1
        return np.array([0, 0, 0, np.nan if calls["n"] > 1 else 0.0])

    (r,) = evaluate(late_nan, "line_x", env_kwargs={"max_steps": 20})
    assert r.to_row()["nonfinite_actions"] > 0
    strict_json(r.to_row())


def test_same_seed_same_results_other_seed_differs():
    kw = dict(trajectories="line_x", episodes=2, reset_noise=0.03)
    a = [r.to_row() for r in evaluate("baseline", seed=5, **kw)]
    b = [r.to_row() for r in evaluate("baseline", seed=5, **kw)]
    c = [r.to_row() for r in evaluate("baseline", seed=6, **kw)]
    assert a == b
    assert a[0]["mean_cm"] != c[0]["mean_cm"]
    assert [e["seed"] for e in a[0]["episode_details"]] == [5, 6]


def test_wrong_action_shape_is_a_clear_value_error():
    with pytest.raises(ValueError, match=r"shape \(3,\).*expected shape \(4,\)"):
        evaluate(lambda obs: np.zeros(3), "line_x")
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        evaluate("baseline", "line_x", episodes=0)


def tiny_policy(rng, n_out=4) -> MLPPolicy:
    return MLPPolicy([rng.normal(0, 0.1, (8, 19)), rng.normal(0, 0.1, (n_out, 8))],
                     [np.zeros(8), np.zeros(n_out)], "tanh", obs_mean=np.zeros(19), obs_var=np.ones(19))


def test_exported_policy_file_evaluates_by_path(tmp_path):
    path = tiny_policy(np.random.default_rng(0)).save(tmp_path / "p.npz")
    for spec in (path, str(path)):
        (r,) = evaluate(spec, "line_x", env_kwargs={"max_steps": 50})
        assert r.steps >= 1 and r.n_episodes == 1
        strict_json(r.to_row())


def test_pretrained_missing_says_so(monkeypatch):
    from quad_envs.agents import shipped

    monkeypatch.setattr(shipped, "PRETRAINED_FILE", "pretrained/not_shipped.npz")
    try:
        evaluate("pretrained", "line_x")
    except FileNotFoundError as exc:
        assert "no pretrained policy is shipped yet" in str(exc) and "not_shipped.npz" in str(exc)
    else:
        pytest.fail("a missing pretrained file was not reported")


def test_zip_checkpoint_needs_trust(tmp_path):
    ck = tmp_path / "checkpoint.zip"
    ck.write_bytes(b"PK\x05\x06" + bytes(18))
    with pytest.raises(bench.UntrustedCheckpointError, match="quadtrack-train export"):
        evaluate(str(ck), "line_x")


def test_trusted_sb3_checkpoint_with_vecnormalize(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    venv = DummyVecEnv([lambda: QuadTrackEnv(trajectory="line_x", max_steps=20)])
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, device="cpu", policy_kwargs={"net_arch": [8]})
    model.save(tmp_path / "checkpoint.zip")
    vn = VecNormalize(venv)
    vn.obs_rms.mean = np.full(19, 0.1)
    vn.obs_rms.var = np.full(19, 4.0)
    vn.save(str(tmp_path / "vecnormalize.pkl"))
    pol = bench.SB3Policy(tmp_path / "checkpoint.zip")
    assert pol.normalised
    obs = np.linspace(-1, 1, 19).astype(np.float32)
    expected, _ = model.predict(((obs - 0.1) / np.sqrt(4.0 + vn.epsilon)).astype(np.float32), deterministic=True)
    np.testing.assert_allclose(pol(obs), expected, atol=1e-6)
    (r,) = evaluate(str(tmp_path / "checkpoint.zip"), "line_x", env_kwargs={"max_steps": 20}, trust_checkpoint=True)
    assert r.steps >= 1


def test_csv_copy_of_a_dataset_trajectory_flies_identically(tmp_path):
    from quad_envs.trajectories import format_csv, load

    path = tmp_path / "copy_of_line_x.csv"
    path.write_text(format_csv(load("line_x").points))
    kw = dict(episodes=2, seed=3, reset_noise=0.02)
    (a,), (b,) = evaluate("baseline", "line_x", **kw), evaluate("baseline", [path], **kw)
    ra, rb = a.to_row(), b.to_row()
    assert rb["name"] == "copy_of_line_x" and rb["table_ii"] is None
    for key in ("mean_cm", "max_cm", "rmse_cm", "time_s", "steps", "episode_details"):
        assert ra[key] == rb[key], key


# ------------------------------------------------------------------ metrics helpers


def test_polyline_distance_hand_cases():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    pos = np.array([[0.5, 0.2, 0], [2, 0.5, 0], [-1, 0, 0], [1.5, 1.5, 0.0], [0.9, 0.5, 0.0]])
    np.testing.assert_allclose(polyline_distance(pos, pts), [0.2, 1.0, 1.0, math.sqrt(0.5), 0.1], atol=1e-12)


def test_polyline_distance_memory_grows_with_the_trajectory_not_the_episode():
    import tracemalloc

    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.uniform(-0.01, 0.01, (20_000, 3)), axis=0)
    pos = pts[rng.integers(0, len(pts), 400)] + 0.001
    tracemalloc.start()
    d = polyline_distance(pos, pts)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # All pairs at once would hold 400 x 19,999 x 3 float64 (192 MB) per array.
    assert peak < 120e6, f"peak {peak / 1e6:.0f} MB"
    a, ab = pts[:-1], np.diff(pts, axis=0)
    t = np.clip(np.einsum("sk,sk->s", pos[0] - a, ab) / np.einsum("sk,sk->s", ab, ab), 0, 1)
    brute = [np.linalg.norm(pos[0] - a - t[:, None] * ab, axis=1).min()]
    np.testing.assert_allclose(d[:1], brute, atol=1e-12)
    assert (d <= 0.0018).all()  # every position is within sqrt(3) mm of a point


def test_spearman_hand_cases():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [1, 4, 9, 16]) == pytest.approx(1.0)  # monotone, not linear
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # ties: ranks x = [1, 2.5, 2.5, 4], y = [1, 2, 3, 4] -> Pearson of ranks = 0.9486833
    assert spearman([0, 1, 1, 2], [1, 2, 3, 4]) == pytest.approx(3 / math.sqrt(10), abs=1e-12)
    scipy_stats = pytest.importorskip("scipy.stats")
    x, y = [5, 1, 3, 3, 9, 0], [2, 2, 7, 1, 8, 3]
    assert spearman(x, y) == pytest.approx(scipy_stats.spearmanr(x, y).statistic)
    assert spearman([1, 2], [2, 1]) is None  # fewer than 3
    assert spearman([1, 1, 1], [1, 2, 3]) is None  # constant
    assert spearman([0.0, 1.0, math.inf], [1, 2, 3]) == pytest.approx(1.0)  # inf still orders


def test_summary_and_markdown_over_a_set(baseline_results):
    crashed = evaluate(cut_thrust, "ellipse")
    results = list(baseline_results) + crashed
    s = strict_json(summarize(results))
    assert s["n_trajectories"] == 3 and s["all_completed"] is False
    assert s["beats_table_ii"] == "2/3"
    assert all(v is None or -1 <= v <= 1 for v in s["spearman"].values())
    md = to_markdown(results)
    assert "| line_x | **" in md and "1.74 ± 0.87" in md and "✓" in md and "✗" in md
    assert "| ellipse |" in md and "| ellipse | **" not in md
    assert "Spearman" in md


# ------------------------------------------------------------------ CLI


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc, err, *fragments):
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("quadtrack-bench: error: ")
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], lines[0]


def test_cli_errors_exit_2_with_one_line(capsys, tmp_path):
    rc, _, err = run_cli(capsys, "--trajectories", "circel")
    assert_one_line_error(rc, err, "unknown trajectory 'circel'", "circle")
    rc, _, err = run_cli(capsys, "--policy", str(tmp_path / "missing.npz"))
    assert_one_line_error(rc, err, "policy file not found")
    bad = tiny_policy(np.random.default_rng(1), n_out=3).save(tmp_path / "bad.npz")
    rc, _, err = run_cli(capsys, "--policy", str(bad), "--trajectories", "line_x")
    assert_one_line_error(rc, err, "shape (3,)")
    ck = tmp_path / "model.zip"
    ck.write_bytes(b"not really a zip")
    rc, _, err = run_cli(capsys, "--policy", str(ck), "--trajectories", "line_x")
    assert_one_line_error(rc, err, "--trust-checkpoint", "quadtrack-train export")
    csv = tmp_path / "mine.csv"
    csv.write_text("x,y,z\n0,0,1\n0.1,abc,1\n")
    rc, _, err = run_cli(capsys, "--trajectories", "line_x", "--trajectory-file", str(csv))
    assert_one_line_error(rc, err, "line 3", "non-numeric")
    rc, _, err = run_cli(capsys, "--trajectory-file", str(tmp_path / "nope.csv"))
    assert_one_line_error(rc, err, "not found")
    rc, _, err = run_cli(capsys, "--episodes", "0")
    assert_one_line_error(rc, err, "--episodes: must be >= 1")
    rc, _, err = run_cli(capsys, "--seed", "-1")  # was a traceback
    assert_one_line_error(rc, err, "--seed: must be >= 0, got -1")
    low = tmp_path / "low.csv"
    low.write_text("x,y,z\n0,0,0.5\n1,0,0.5\n")
    rc, _, err = run_cli(capsys, "--trajectories", "none", "--trajectory-file", str(low))  # was scored, exit 0
    assert_one_line_error(rc, err, "'low' cannot be flown", "below the 0.8 m floor")
    tiny = tmp_path / "tiny.csv"
    tiny.write_text("x,y,z\n0,0,1\n0.001,0,1\n")
    rc, _, err = run_cli(capsys, "--trajectories", "none", "--trajectory-file", str(tiny))
    assert_one_line_error(rc, err, "fewer than 2 distinct points")
    rc, _, err = run_cli(capsys, "--episodes", "two")
    assert_one_line_error(rc, err, "invalid int value")
    assert not list(tmp_path.glob("*.json"))


def test_cli_user_csv_and_plots(capsys, tmp_path):
    csv = tmp_path / "hook.csv"
    csv.write_text("x,y,z\n0,0,1\n0.2,0,1\n0.4,0,1\n0.5,0.1,1\n0.5,0.3,1\n")
    plots = tmp_path / "out" / "plots"
    js = tmp_path / "out" / "deep" / "r.json"
    rc, out, err = run_cli(capsys, "--trajectories", "line_x", "--trajectory-file", str(csv),
                           "--plots", str(plots), "--json", str(js))
    assert rc == 0, err
    assert "| line_x | **" in out and "| hook |" in out
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["error_vs_complexity.png", "hook_error.png", "hook_path.png", "line_x_error.png",
                     "line_x_path.png"]
    for p in plots.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    doc = json.loads(js.read_text())
    hook = doc["rows"][1]
    assert hook["name"] == "hook" and hook["table_ii"] is None and "table_ii" in hook["null_reasons"]
    assert hook["completed"] is True


def test_cli_subprocess_writes_files(tmp_path):
    js, md = tmp_path / "a" / "bench.json", tmp_path / "b" / "bench.md"
    proc = subprocess.run([sys.executable, "-m", "quad_envs.bench", "--trajectories", "line_x",
                           "--json", str(js), "--markdown", str(md)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    (row,) = doc["rows"]
    assert row["name"] == "line_x" and row["completed"] is True and row["mean_cm"] < 1.0
    assert doc["meta"]["policy"] == "baseline"
    text = md.read_text()
    assert text == proc.stdout
    assert "| line_x | **" in text and "1.74 ± 0.87" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]  # nothing written elsewhere


def test_cli_defaults_ignore_folders_and_files_named_like_tags(capsys, tmp_path, monkeypatch):
    """Issue 23 #5: `quadtrack-bench` with defaults in a folder holding common/, train/ and a
    file held_out: the dataset's tags win."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "common").mkdir()
    (tmp_path / "train").mkdir()
    (tmp_path / "held_out").write_text("x,y,z\n0,0,1\n1,0,1\n")
    rc, out, err = run_cli(capsys, "--max-steps", "2", "--json", "common.json", "--quiet")
    assert rc == 0, err
    flown = [r["name"] for r in json.loads(Path("common.json").read_text())["rows"]]
    assert flown == names("common") and len(flown) == 14
    rc, out, err = run_cli(capsys, "--max-steps", "2", "--trajectories", "held_out", "--json", "held.json", "--quiet")
    assert rc == 0, err
    files = json.loads(Path("held.json").read_text())["meta"]["trajectory_set"]["files"]
    assert {f["source"] for f in files} == {"dataset"} and {f["name"] for f in files} <= set(names("held_out"))
    assert len(files) >= 10  # the held-out split the task can fly, not the 2-point file


def test_cli_trajectories_with_an_empty_entry_is_refused(capsys):
    rc, _, err = run_cli(capsys, "--trajectories", "circle,", "--max-steps", "2")
    assert_one_line_error(rc, err, "empty entry")
    rc, _, err = run_cli(capsys, "--trajectories", "train+", "--max-steps", "2")
    assert_one_line_error(rc, err, "empty entry in the trajectory mix")


def test_cli_bad_output_paths_fail_before_the_evaluation(capsys, tmp_path, monkeypatch):
    """Issue 23 #13: --json/--markdown at a folder failed only after the whole evaluation and
    left a .NAME.tmp behind."""
    import quad_envs.benchmark.cli as cli

    monkeypatch.setattr(cli, "evaluate", lambda *a, **k: pytest.fail("evaluated before checking the outputs"))
    folder = tmp_path / "taken"
    folder.mkdir()
    blocker = tmp_path / "file.txt"
    blocker.write_text("mine")
    cases = [(["--json", str(folder)], "--json", "is a folder"),
             (["--markdown", str(folder)], "--markdown", "is a folder"),
             (["--json", str(blocker / "sub" / "r.json")], "--json", "is a file, not a folder"),
             (["--plots", str(blocker)], "--plots", "is a file, not a folder"),
             (["--reference-mode", "timed", "--json", str(folder)], "--json", "is a folder")]
    for argv, *fragments in cases:
        rc, _, err = run_cli(capsys, "--trajectories", "line_x", *argv)
        assert_one_line_error(rc, err, *fragments)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["file.txt", "taken"]  # no .NAME.tmp


def test_atomic_write_leaves_no_temporary_file_on_failure(tmp_path):
    from quad_envs._files import atomic_write

    def broken(f):
        f.write(b"half")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "out.json", broken)
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder"):
        atomic_write(tmp_path / "dir.json", lambda f: f.write(b"{}"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.json"]


def test_a_trajectory_file_without_extension_or_separator_is_still_a_file(capsys, tmp_path, monkeypatch):
    """Paths must look like paths in a selection string; --trajectory-file and Path objects are
    files whatever their names."""
    monkeypatch.chdir(tmp_path)
    Path("hook").write_text("x,y,z\n0,0,1\n0.2,0,1\n0.4,0,1\n")
    rc, out, err = run_cli(capsys, "--trajectories", "none", "--trajectory-file", "hook", "--max-steps", "3")
    assert rc == 0, err
    assert "| hook |" in out
    (result,) = evaluate("baseline", [Path("hook")], env_kwargs={"max_steps": 3})
    assert result.name == "hook" and result.steps == 3


# ------------------------------------------------------------------ the procedural test set


def test_procedural_set_is_deterministic_nested_and_digested(tmp_path):
    from quad_envs.benchmark import procedural_set as P

    first = [P.member_rng(k).uniform(size=96) for k in range(5)]
    again = [P.member_rng(k).uniform(size=96) for k in range(5)]
    np.testing.assert_array_equal(first, again)
    assert P.member_specs(3) == ["procedural#0", "procedural#1", "procedural#2"]
    paths = [P.member(k) for k in range(20)]
    assert len({p.points.tobytes() for p in paths}) == 20  # 20 different paths
    assert all(p.split == "held_out" and p.tags[0] == "procedural" for p in paths)
    np.testing.assert_array_equal(paths[0].points, np.round(paths[0].points, 3))  # as its CSV holds it
    # the same N gives the same digest; procedural:5 is the first 5 of procedural:20
    from quad_envs.benchmark.provenance import trajectory_set

    five, twenty = trajectory_set(P.member_specs(5)), trajectory_set(P.member_specs(20))
    assert five == trajectory_set(P.member_specs(5)) and five["sha256"] != twenty["sha256"]
    assert five["files"] == twenty["files"][:5]
    assert five["files"][2] == {"name": "procedural_0002", "source": "procedural", "path": "procedural#2",
                                "sha256": P.member_sha256(2)}
    # the digest is the one of the path's CSV: written out and flown as a file, the same path
    csv = tmp_path / "p2.csv"
    csv.write_text(P.member_csv(2))
    from quad_envs import trajectories

    np.testing.assert_array_equal(trajectories.read_csv(csv).points, paths[2].points)
    from quad_envs._files import sha256_file

    assert sha256_file(csv) == P.member_sha256(2)


def test_bench_flies_procedural_n_and_records_the_set(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["--trajectories", "procedural:2", "--max-steps", "60", "--json", str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert [r["name"] for r in data["rows"]] == ["procedural_0000", "procedural_0001"]
    assert data["summary"]["n_trajectories"] == 2 and data["summary"]["completion_rate"] == 0.0  # 0.6 s flown
    meta = data["meta"]
    from quad_envs.benchmark import procedural_set as P

    assert meta["procedural_set"]["n_paths"] == 2 and meta["procedural_set"]["sha256"] == meta["trajectory_set"]["sha256"]
    assert meta["procedural_set"]["namespace"] == P.PROCEDURAL_SET_NAMESPACE
    assert [f["sha256"] for f in meta["trajectory_set"]["files"]] == [P.member_sha256(0), P.member_sha256(1)]
    # the Python API takes the same spec; the flight is the same
    again = evaluate("baseline", "procedural:2", env_kwargs={"max_steps": 60})
    assert [r.to_row()["mean_cm"] for r in again] == [r["mean_cm"] for r in data["rows"]]


@pytest.mark.parametrize("spec, message", [
    ("procedural:0", "needs 1 <= N <= 10000, got 0"),
    ("procedural:-3", "needs 1 <= N <= 10000, got -3"),
    ("procedural:abc", "needs a whole number of paths N, got 'abc'"),
    ("procedural", "the benchmark flies the fixed procedural test set: procedural:N"),
])
def test_bad_procedural_specs_are_refused_in_one_line(spec, message, capsys):
    assert main(["--trajectories", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_procedural_test_paths_differ_from_the_training_draws():
    """Training draws procedural paths from Gymnasium's np_random (CPU env, seeded per reset) and
    jax.random keys (MJX); the test set from SeedSequence(PROCEDURAL_SET_ENTROPY, spawn_key=(k,)).
    For the seeds training uses, no training path is a test path."""
    from quad_envs.benchmark import procedural_set as P
    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    test = {P.member(k).points.tobytes() for k in range(100)}
    assert P.PROCEDURAL_SET_ENTROPY >= 2**64  # no small training seed equals it
    env = QuadTrackEnv(trajectories="procedural")
    seen = 0
    for seed in (0, 1, 2, 3, 69_058_560):  # the recipe's seeds, SB3's env seeds seed + i, a resumed run's seed + steps
        env.reset(seed=seed)
        for _ in range(10):
            pts = np.round(np.asarray(env.trajectory.points), 3) + 0.0
            assert pts.tobytes() not in test
            seen += 1
            env.reset()
    assert seen == 50
    # the draw k of a plain default_rng(k) (the dataset gallery's stream) is not test path k either
    from quad_envs.dataset.procedural import draw

    assert all(not np.array_equal(np.round(draw(np.random.default_rng(k))[0], 3) + 0.0, P.member(k).points)
               for k in range(10))


def test_procedural_test_paths_differ_from_the_mjx_training_draws():
    pytest.importorskip("jax")
    import jax

    from quad_envs.benchmark import procedural_set as P
    from quad_envs.runtimes.mjx_env import MjxQuadTrack

    test = [P.member(k).points for k in range(100)]
    env = MjxQuadTrack("procedural", physics="rigid_body")
    for seed in range(3):
        points, n, _ = jax.vmap(env.draw_path)(jax.random.split(jax.random.PRNGKey(seed), 16))
        for p, m in zip(np.asarray(points), np.asarray(n)):
            drawn = np.round(p[: int(m)].astype(np.float64), 3)
            assert not any(t.shape == drawn.shape and np.allclose(t, drawn, atol=2e-3) for t in test)

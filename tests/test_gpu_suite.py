"""The GPU suite runs end to end on the CPU with tiny sizes and leaves every stage's result."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_gpu_suite_small_runs_every_stage(tmp_path):
    out = tmp_path / "suite"
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "gpu_suite.py"), str(out), "--small"],
                         capture_output=True, text=True, timeout=1200, cwd=REPO)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    suite = json.loads((out / "suite.json").read_text())
    assert suite["machine"]["jax_devices"], suite["machine"]
    assert all(s["rc"] == 0 for s in suite["stages"].values()), suite["stages"]
    assert {"mjx", "mjx_variants", "profile_jax", "update", "time_to_quality"} <= set(suite["stages"])
    assert suite["machine"]["mjx_warp"]  # "available", or why not
    mjx = json.loads((out / "mjx.json").read_text())
    assert {"mjx", "mjx-jax-dense", "rigid_body"} <= {r["physics"] for r in mjx["runs"]}
    assert all(r["steps_per_s"] > 0 and r["finite"] for r in mjx["runs"])
    variants = json.loads((out / "mjx_variants.json").read_text())
    assert {r["variant"] for r in variants["runs"]} == {"plain", "procedural+dr", "timed"}
    profile = json.loads((out / "profile_jax.json").read_text())
    parts = profile["batch"]["cost_ns_per_env_step"]
    assert {"auto-reset", "CTBR + wrench assembly", "mjx.step with the per-substep Data rebuild"} <= set(parts)
    assert all(v > 0 for v in profile["batch"]["ns_per_env_step"].values())
    update = json.loads((out / "update.json").read_text())
    assert {(r["mini_batches"], r["precision"]) for r in update["runs"]} == {(8, "default"), (8, "bfloat16")}
    splits = {"sb3": "learner_update_s", "jax": "update_s"}  # each learner's own time split
    for learner in ("sb3", "jax"):
        data = json.loads((out / f"train_{learner}_64.json").read_text())
        runs = data["runs"]
        assert runs and all(r["steady_steps_per_s"] > 0 for r in runs)
        assert all(r["learner"] == learner and splits[learner] in r["time_split_s"] for r in runs), runs
        assert "cores" in data["host"]  # the CPU model and core count
    ttq = json.loads((out / "time_to_quality.json").read_text())
    assert ttq["common"]["summary"]["n_trajectories"] == 2
    summary = (out / "summary.md").read_text()
    assert "time to quality" in summary and "train jax" in summary and "env batch mjx" in summary
    assert "QuadTrack's own share" in summary and "PPO update" in summary


def test_bench_train_refuses_a_run_of_another_learner(tmp_path, monkeypatch):
    """Issue 27 #4: the "sb3" run had been the JAX recipe since the default preset changed."""
    import importlib.util

    import pytest

    spec = importlib.util.spec_from_file_location("bench_train", REPO / "benchmarks" / "bench_train.py")
    bench_train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_train)
    from quad_envs.agents import train

    def fake_main(argv):  # what quadtrack-train did before: the preset's learner, whatever was asked
        out = Path(argv[argv.index("--out") + 1])
        out.mkdir(parents=True)
        (out / "run.json").write_text(json.dumps({"learner": "jax", "options": {}, "time_split": {}}))
        return 0

    monkeypatch.setattr(train, "main", fake_main)
    with pytest.raises(bench_train.WrongLearner, match="asked for --learner sb3, but .* names 'jax'"):
        bench_train.main(["--learner", "sb3", "--steps", "64", "--num-envs", "4"])

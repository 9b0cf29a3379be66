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
    assert {"mjx", "mjx_variants", "profile", "time_to_quality"} <= set(suite["stages"])
    mjx = json.loads((out / "mjx.json").read_text())
    assert {r["physics"] for r in mjx["runs"]} == {"mjx", "rigid_body"}
    assert all(r["steps_per_s"] > 0 and r["finite"] for r in mjx["runs"])
    variants = json.loads((out / "mjx_variants.json").read_text())
    assert {r["variant"] for r in variants["runs"]} == {"plain", "procedural+dr", "timed"}
    for learner in ("sb3", "jax"):
        runs = json.loads((out / f"train_{learner}_64.json").read_text())["runs"]
        assert runs and all(r["steady_steps_per_s"] > 0 for r in runs)
    ttq = json.loads((out / "time_to_quality.json").read_text())
    assert ttq["common"]["summary"]["n_trajectories"] == 2
    summary = (out / "summary.md").read_text()
    assert "time to quality" in summary and "train jax" in summary and "env batch mjx" in summary

"""The examples run (their --smoke mode, imported and called) and produce what they promise."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_custom_policy_writes_a_versioned_result(tmp_path):
    out = tmp_path / "custom.json"
    assert example("custom_policy").main(["--smoke", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["name"] for r in data["rows"]] == ["line_x"]
    assert data["meta"]["benchmark_version"] == "v0" and data["meta"]["seeds"] == [0]
    assert data["rows"][0]["completed"]  # the hand-written law does fly line_x to its end


def test_sb3_sac_trains_saves_and_benchmarks(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "sac"
    assert example("sb3_sac").main(["--smoke", "--out", str(out)]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["env_steps"] == 300 and run["wall_clock_s"] > 0 and run["hardware"]
    result = json.loads((out / "line_x.json").read_text())
    assert result["meta"]["training"]["env_steps"] == 300
    assert result["rows"][0]["steps"] >= 1
    assert (out / "model.zip").is_file()


def test_vector_env_loop_puts_back_the_same_step_final_obs():
    pytest.importorskip("jax")
    mod = example("vector_env")
    data = mod.collect(num_envs=3, steps=12, seed=0, trajectory="line_x", max_steps=5)
    # Episodes of 5 steps, truncated: 2 finish per env in 12 steps, each of length 5.
    assert data["episode_lengths"].tolist() == [5] * 6
    done_t = np.nonzero(data["truncated"][:, 0])[0]
    assert done_t.tolist() == [4, 9]
    t = done_t[0]
    # The stored next obs is the finished episode's last one, not the reset obs that follows ...
    assert not np.allclose(data["next_obs"][t], data["obs"][t + 1])
    # ... which is the new episode's start (at rest, level, at line_x's first point) ...
    assert np.allclose(data["obs"][t + 1], data["obs"][0], atol=1e-5)
    assert np.allclose(data["obs"][t + 1][:, 9:13], [1, 0, 0, 0]) and not np.allclose(data["next_obs"][t][:, 13:16], 0)
    # Elsewhere next_obs is the following obs.
    assert np.allclose(data["next_obs"][t + 1], data["obs"][t + 2])

"""benchmarks/sweep.py trains configs x seeds to equal env steps; benchmarks/evaluate_runs.py flies
them through the four sets and takes the median over seeds."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sweep_config_names_are_checked():
    sweep = _script("sweep")
    assert sweep.parse_config("cap=--capture-radius 0.025 --timed-speeds '1,3'") == (
        "cap", ["--capture-radius", "0.025", "--timed-speeds", "1,3"])
    assert sweep.parse_config("recipe=") == ("recipe", [])
    for bad in ("noequals", "=--seed 1", "a/b=--n-epochs 2"):
        with pytest.raises(Exception, match="NAME=ARGS"):
            sweep.parse_config(bad)


def test_sweep_trains_each_seed_to_the_step_count_and_evaluation_takes_the_median(tmp_path):
    out = tmp_path / "sw"
    out.mkdir()
    earlier = {"earlier_s0": {"command": ["an", "earlier", "sweep"], "returncode": 0}}
    (out / "sweep.json").write_text(json.dumps(earlier))  # a sweep before this one, into the same folder
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "sweep.py"), str(out), "--seeds", "0", "1",
                          "--total-steps", "4096", "--parallel", "2", "--deadline", "600",
                          "--config", "tiny=--num-envs 16 --trajectories line_x"],
                         capture_output=True, text=True, timeout=900, cwd=REPO)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    record = json.loads((out / "sweep.json").read_text())
    assert set(record) == {"earlier_s0", "tiny_s0", "tiny_s1"} and record["earlier_s0"] == earlier["earlier_s0"]
    del record["earlier_s0"]
    for name, r in record.items():
        assert r["returncode"] == 0 and r["policy"], (name, r)
        assert 4096 <= r["env_steps"] < 4096 + 16 * 512  # stopped at the first update past the count
        assert json.loads((out / name / "run.json").read_text())["options"]["seed"] == int(name[-1])

    evaluate = _script("evaluate_runs")
    sets = {"common": ["--trajectories", "line_x,circle"], "held_out": ["--trajectories", "wheel"],
                   "dr": ["--trajectories", "line_x", "--domain-randomization", "eval", "--episodes", "2"],
                   "timed": ["--trajectories", "line_x", "--reference-mode", "timed", "--speeds", "1,2"]}
    evaluate.SETS = sets
    table = tmp_path / "table.json"
    assert evaluate.main([str(out / "tiny_s0"), str(out / "tiny_s1"), "--json", str(table)]) == 0
    rows = json.loads(table.read_text())
    for name in ("tiny_s0", "tiny_s1"):
        common = json.loads((out / name / "eval" / "common.json").read_text())
        m = rows[name]
        assert m["env_steps"] == record[name]["env_steps"]
        assert m["common_completed"] == sum(r["completed"] for r in common["rows"]) <= 2
        assert m["mean_cm"] == pytest.approx(common["summary"]["mean_cm"])
        assert m["held_total"] == 1 and m["timed1_feasible"] == 1
    with pytest.raises(SystemExit):
        evaluate.main([str(tmp_path / "missing_run")])


def test_a_sweep_stopped_at_its_deadline_checkpoints_and_the_same_sweep_with_resume_continues_it(tmp_path):
    """A run longer than one machine's spell (benchmarks/gpu_session.sh KEEP=1, RESUME_FROM): the
    deadline's SIGTERM leaves a checkpoint, and --resume goes on from its steps with the run's options."""
    out = tmp_path / "sw"
    args = [sys.executable, str(REPO / "benchmarks" / "sweep.py"), str(out), "--seeds", "1", "--total-steps",
            "50000000", "--deadline", "35", "--time-budget", "9000", "--config", "long=--num-envs 16 --trajectories line_x"]
    first = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=REPO)
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    stopped = json.loads((out / "sweep.json").read_text())["long_s1"]
    assert stopped["returncode"] == 143 and stopped["policy"] and 0 < stopped["env_steps"] < 50_000_000
    assert (out / "long_s1" / "jax_checkpoint.npz").is_file()
    second = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    assert "resume long_s1" in second.stdout
    assert "ignored" not in (out / "long_s1.log").read_text()  # its config, given again, matches its record
    resumed = json.loads((out / "sweep.json").read_text())["long_s1"]
    assert resumed["continues"] == stopped and resumed["env_steps"] > stopped["env_steps"]
    first_part, second_part = json.loads((out / "long_s1" / "run.json").read_text())["segments"]
    assert not first_part["resume"] and second_part["resume"]
    assert second_part["start_steps"] == stopped["env_steps"]
    assert first_part["hardware"]["cpu_count"] >= 1 and second_part["hardware"]["host"]  # a run may move machines
    assert json.loads((out / "long_s1" / "run.json").read_text())["options"]["seed"] == 1
    changed = [a.replace("--trajectories line_x", "--trajectories line_x --gamma 0.9") for a in args]
    third = subprocess.run(changed + ["--resume"], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert third.returncode == 0, third.stdout[-2000:] + third.stderr[-2000:]
    assert "--gamma 0.9 ignored" in (out / "long_s1.log").read_text()  # the run keeps its recorded options
    assert "--time-budget must be positive" in subprocess.run(
        args[:2] + [str(tmp_path / "x"), "--total-steps", "1", "--deadline", "9", "--time-budget", "0", "--config", "a="],
        capture_output=True, text=True, timeout=60).stderr


def test_sweep_refuses_a_folder_whose_sweep_json_it_cannot_read(tmp_path):
    (tmp_path / "sweep.json").write_text("{not json")
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "sweep.py"), str(tmp_path), "--total-steps", "1",
                          "--deadline", "60", "--config", "a="], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "sweep.json is not JSON; move it away or pick another folder" in res.stderr
    assert not list(tmp_path.glob("a_s*"))


def test_dr_factors_isolates_each_eval_factor_and_its_none_row_is_the_nominal_bench(tmp_path):
    factors = _script("dr_factors")
    from quad_envs.task.config import DR_PRESETS, DRConfig

    wind = factors.group_config(factors.GROUPS["wind"])
    assert wind == DRConfig(wind_force=DR_PRESETS["eval"].wind_force)
    fields = [f for g in factors.GROUPS.values() for f in g]
    assert sorted(fields) == sorted(f.name for f in __import__("dataclasses").fields(DRConfig)
                                    if getattr(DR_PRESETS["eval"], f.name) != getattr(DRConfig(), f.name))
    out = tmp_path / "f.json"
    assert factors.main(["--policy", "baseline", "--trajectories", "line_x", "--episodes", "1",
                         "--groups", "wind", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert set(rows) == {"none", "all", "wind"}
    from quad_envs.bench import evaluate

    nominal = evaluate("baseline", "line_x", episodes=1, seed=0)[0].to_row()
    assert rows["none"]["completed"] == nominal["completion_rate"] == 1.0
    assert rows["none"]["mean_cm_completed"] == pytest.approx(nominal["mean_cm"])
    with pytest.raises(SystemExit):
        factors.main(["--groups", "gusts"])


def test_dr_draw_ablation_flies_the_benchmark_episodes_draw_with_one_factor_back_at_nominal(tmp_path, capsys):
    ablation = _script("dr_draw_ablation")
    from quad_envs.runtimes.cpu_env import QuadTrackEnv
    from quad_envs.task.randomization import DRParams

    for change in ablation.NOMINAL.values():
        assert set(change) <= set(DRParams._fields)
    out = tmp_path / "a.json"
    assert ablation.main(["--policy", "baseline", "--episode", "1", "--trajectories", "line_x", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    _, info = QuadTrackEnv(trajectory="line_x", domain_randomization="eval").reset(seed=1, options={"trajectory": "line_x"})
    assert record["draw"]["mass_scale"] == pytest.approx(info["dr_mass_scale"], abs=1e-4)
    assert record["draw"]["wind"] == pytest.approx(info["dr_wind"], abs=1e-4)
    rows = record["rows"]["line_x"]
    assert set(rows) == {"as drawn", *ablation.NOMINAL}
    assert all(r["outcome"] in "CXT" and r["steps"] > 0 for r in rows.values())
    env = QuadTrackEnv(trajectory="line_x", domain_randomization="eval")
    drawn = DRParams(*(np.asarray(info[f"dr_{f}"]) for f in DRParams._fields))
    from quad_envs.benchmark.policies import load_policy_spec

    policy, _ = load_policy_spec("baseline", None, False)
    assert ablation.fly(env, policy, "line_x", 1, drawn) == rows["as drawn"]  # deterministic, the draw passed in
    assert ablation.main(["--policy", "baseline", "--trajectories", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_timed_error_split_finds_no_steady_error_for_the_feed_forward_controller(tmp_path, capsys):
    """baseline_timed has the schedule's velocity as feed-forward: past the start transient its
    error on line_x at 1 m/s is near zero (measured 0.05 cm, against 1.40 cm over the episode)."""
    split = _script("timed_error_split")
    out = tmp_path / "s.json"
    assert split.main(["--policy", "baseline_timed", "--trajectories", "line_x", "--speeds", "1", "--json", str(out)]) == 0
    row, = json.loads(out.read_text())["rows"]
    assert row["completed"] and row["speed"] == 1.0
    assert row["second_half_error_cm"] < 0.3 < 1.0 < row["error_cm"]
    # the two parts of the error vector bound its length: |along| <= total and across <= total
    assert abs(row["second_half_along_cm"]) <= row["second_half_error_cm"] + 1e-9
    assert row["second_half_cross_cm"] <= row["second_half_error_cm"] + 1e-9
    # the end window (the last 3 x 0.1 s, the schedule points stopped at the last waypoint): it
    # holds the reference's speed to the end
    assert row["end_window_steps"] == 30 and row["end_window_error_cm"] < 0.5
    assert row["end_window_speed"] == pytest.approx(1.0, abs=0.1)
    for bad in (["--speeds", "0"], ["--speeds", "fast"]):
        with pytest.raises(SystemExit):
            split.main(bad)
    assert split.main(["--trajectories", "nope"]) == 2
    assert "nope" in capsys.readouterr().err

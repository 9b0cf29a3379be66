"""quadtrack-bench's robustness (--domain-randomization) and agility (--reference-mode timed) reports."""

import dataclasses
import json

import numpy as np
import pytest

from quad_envs.benchmark.cli import main


def test_robustness_report_aggregates_k_draws(tmp_path, capsys):
    out = tmp_path / "dr.json"
    assert main(["--trajectories", "line_x", "--domain-randomization", "eval", "--episodes", "2",
                 "--max-steps", "150", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Robustness" in text and "worst episode mean cm" in text
    data = json.loads(out.read_text())
    assert data["meta"]["env_kwargs"]["domain_randomization"] == "eval"


def test_agility_table_has_one_column_per_speed(tmp_path, capsys):
    assert main(["--trajectories", "line_x", "--reference-mode", "timed", "--speeds", "0.5,1",
                 "--max-steps", "450", "--plots", str(tmp_path), "--json", str(tmp_path / "a.json")]) == 0  # 4.5 s: both schedules end in time
    text = capsys.readouterr().out
    assert "| line_x |" in text and "0.5 m/s" in text and "1 m/s" in text
    assert (tmp_path / "agility.png").is_file()
    data = json.loads((tmp_path / "a.json").read_text())
    assert data["speeds"] == [0.5, 1.0] and set(data["results_by_speed"]) == {"0.5", "1"}
    assert data["reference_accel"] == 5.0  # the schedule's ramp, which changed what timed results mean
    assert data["meta"]["benchmark_version"] and data["meta"]["trajectory_set"]  # versioned like every result
    from quad_envs.benchmark.leaderboard import _timed_cell

    rows = data["results_by_speed"]["1"]
    cell = _timed_cell(data)
    k = data["summary"]["completed_within_3cm_feasible"]
    assert cell.startswith(f"{k} of 2 feasible; 0.5 m/s: ")
    assert f"1 m/s: {100 * rows[0]['completion_rate']:.0f}%, {rows[0]['schedule_error_mean_cm']:.2f}" in cell
    assert f"completed within 3 cm: {k} of the 2 feasible pairs" in text.lower()


def test_timed_rows_name_the_schedule_and_the_path_error(tmp_path):
    """The schedule error (to the scheduled point, the env's info["tracking_error"]) and the path
    error (to the polyline) have their own keys; no Table II fields (Table II is the waypoint task)."""
    out = tmp_path / "a.json"
    assert main(["--trajectories", "circle", "--reference-mode", "timed", "--speeds", "2", "--max-steps", "120",
                 "--json", str(out), "--quiet"]) == 0
    (row,) = json.loads(out.read_text())["results_by_speed"]["2"]
    for gone in ("mean_cm", "rmse_cm", "table_ii", "beats_table_ii"):
        assert gone not in row
    # the drone starts on the path, behind a schedule that leaves at once: off the scheduled point
    # by more than it is off the polyline
    assert row["schedule_error_mean_cm"] > row["path_error_mean_cm"] >= 0.0
    assert row["path_error_rmse_cm"] >= row["path_error_mean_cm"]
    assert row["episode_details"][0]["schedule_error_mean_cm"] == pytest.approx(row["schedule_error_mean_cm"])


def test_feasibility_share_from_the_model():
    """circle (radius 1 m) at 2 m/s takes 4 m/s^2 sideways: feasible; sin's tips (curvature up to
    ~64 1/m before smoothing) exceed the rotors' limit at 2 m/s on part of the path."""
    from quad_envs import trajectories
    from quad_envs.benchmark.feasibility import path_feasibility, sideways_accel_limit
    from quad_envs.task.model import VehicleParams, load_model

    vehicle = VehicleParams.from_model(load_model())
    a_max = sideways_accel_limit(vehicle)
    t2w = vehicle.max_total_thrust / (vehicle.mass * vehicle.gravity)
    assert a_max == pytest.approx(vehicle.gravity * np.sqrt(t2w**2 - 1))  # from the MJCF, not typed in
    circle = path_feasibility(trajectories.load("circle").points, 2.0, a_max)
    assert circle["feasible"] and circle["share_within_limit"] == 1.0
    assert circle["max_sideways_accel"] == pytest.approx(4.0, rel=0.1)  # v^2 / r (a 30-gon: a few % more)
    sin = path_feasibility(trajectories.load("sin").points, 2.0, a_max)
    assert not sin["feasible"] and 0.5 < sin["share_within_limit"] < 1.0 and sin["max_sideways_accel"] > a_max
    line = path_feasibility(trajectories.load("line_x").points, 6.0, a_max)
    assert line["feasible"] and line["max_sideways_accel"] == 0.0
    # a weaker vehicle has a lower limit: the circle at 2 m/s is no longer feasible
    weak = dataclasses.replace(vehicle, f_max=vehicle.f_max * 0.48)  # thrust to weight 1.05: 3 m/s^2
    assert not path_feasibility(trajectories.load("circle").points, 2.0, sideways_accel_limit(weak))["feasible"]


def test_a_path_whose_schedule_outlasts_the_episode_is_not_feasible():
    """At 1 m/s swirl's schedule (25.3 m) takes 25 s, past the 16 s episode: no controller can
    complete it, so it does not count among the feasible pairs; at 2 m/s it ends in time. The
    duration inverts the env's schedule (ramp from rest at reference_accel)."""
    from quad_envs import trajectories
    from quad_envs.benchmark.feasibility import path_feasibility, schedule_duration, sideways_accel_limit, timed_limits
    from quad_envs.task.timed import schedule_arc

    limit, accel = timed_limits(None)
    assert (limit, accel) == pytest.approx((16.0, 5.0))  # 1600 steps of 0.01 s; the task's ramp
    for length, speed in ((0.05, 1.0), (2.0, 1.0), (25.0, 2.0)):  # within the ramp, and past it
        t = schedule_duration(length, speed, accel)
        assert float(schedule_arc(t, speed, accel, xp=np)) == pytest.approx(length)
    a_max = sideways_accel_limit()
    swirl = trajectories.load("swirl").points
    slow = path_feasibility(swirl, 1.0, 1e9, limit, accel)  # no acceleration limit: only time counts
    assert slow["schedule_s"] > limit and not slow["within_time"] and not slow["feasible"]
    assert path_feasibility(swirl, 2.0, 1e9, limit, accel)["feasible"]
    assert path_feasibility(swirl, 1.0, 1e9)["feasible"]  # no time limit given: the old rule
    # a run with a longer episode makes it feasible again
    assert path_feasibility(swirl, 1.0, a_max, *timed_limits({"timing": {"max_steps": 3000}}))["within_time"]


def _row(name, speed, feasible, completed, error):
    return {"name": name, "speed": speed, "feasible": feasible, "completed": completed,
            "completed_within_3cm": completed and error <= 3.0, "completion_rate": float(completed),
            "schedule_error_mean_cm": error, "path_error_mean_cm": error / 2, "sideways_accel_limit": 19.05}


def test_agility_summary_counts_only_the_feasible_pairs():
    from quad_envs.benchmark.variants import agility_summary

    rows = {"1": [_row("a", 1, True, True, 2.0), _row("b", 1, True, True, 3.5), _row("c", 1, True, False, 1.0)],
            "4": [_row("a", 4, True, True, 2.5), _row("b", 4, False, True, 1.0), _row("c", 4, False, False, 9.0)]}
    s = agility_summary(rows)
    # within 3 cm and completed: a@1, a@4 (b@4 too, but it is beyond the limit: not counted)
    assert (s["completed_within_3cm_feasible"], s["feasible_pairs"], s["pairs"]) == (2, 4, 6)
    assert s["by_speed"]["4"]["feasible_pairs"] == 1 and s["by_speed"]["1"]["completed_within_3cm_feasible"] == 1
    assert s["line"].startswith("completed within 3 cm: 2 of the 4 feasible pairs")


def test_bad_speeds_get_a_clear_error(capsys):
    assert main(["--trajectories", "line_x", "--reference-mode", "timed", "--speeds", "1,-2"]) == 2
    assert "--speeds" in capsys.readouterr().err


def test_speeds_without_the_timed_mode_or_repeated_are_refused(capsys):
    """Issue 23: --speeds was ignored without --reference-mode timed, and "1,1" kept one entry."""
    assert main(["--trajectories", "line_x", "--speeds", "2,4"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--speeds applies to --reference-mode timed only" in err
    assert main(["--trajectories", "line_x", "--reference-mode", "timed", "--speeds", "1,1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--speeds: each speed once, got '1,1'" in err


def test_leaderboard_counts_old_timed_files_by_their_paths():
    """A timed file written before the feasibility fields and the schedule-error rename (its
    ``mean_cm`` is the schedule error) is counted from the dataset paths and the shipped vehicle."""
    from quad_envs.benchmark.leaderboard import _timed_cell

    old = {"meta": {}, "results_by_speed": {"2": [
        {"name": "circle", "completed": True, "completion_rate": 1.0, "mean_cm": 2.5},   # feasible, within 3 cm
        {"name": "sin", "completed": True, "completion_rate": 1.0, "mean_cm": 1.0},      # beyond the limit at 2 m/s
        {"name": "line_x", "completed": True, "completion_rate": 1.0, "mean_cm": 3.5},   # feasible, 3.5 cm
    ]}}
    assert _timed_cell(old) == "1 of 2 feasible; 2 m/s: 100%, 2.33"

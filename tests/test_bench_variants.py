"""quadtrack-bench's robustness (--domain-randomization) and agility (--reference-mode timed) reports."""

import json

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
                 "--max-steps", "150", "--plots", str(tmp_path), "--json", str(tmp_path / "a.json")]) == 0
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
    assert cell.startswith("0.5 m/s: ") and f"1 m/s: {100 * rows[0]['completion_rate']:.0f}%, {rows[0]['mean_cm']:.2f}" in cell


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

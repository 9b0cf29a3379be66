"""The shipped policies still fly: a change to the env that silently breaks one fails here.

``pretrained`` is the recipe's PPO policy, trained from scratch (agents/pretrained/policy.npz,
run record run.json); ``bc_clone`` the behaviour clone of the classical baseline. Each is guarded
where it meets issue 14's per-trajectory goals (completed, under Table II, >= 1 m/s); the
measured values are in the comments.
"""

import pytest

from quad_envs.bench import TABLE_II, evaluate

GUARDED = {
    "pretrained": ("line_x", "sin", "spiral_v"),  # 0.91, 1.00, 0.69 cm at 1.51, 1.31, 1.32 m/s
    "bc_clone": ("line_x", "circle", "ouroboros_z", "spiral_v"),  # 0.43, 0.55, 0.79, 0.24 cm
}


@pytest.fixture(scope="module", params=sorted(GUARDED))
def shipped(request):
    name = request.param
    return name, {r.name: r for r in evaluate(name, trajectories=list(GUARDED[name]), episodes=1, seed=0)}


def test_shipped_policy_completes_under_table_ii_at_1_m_s(shipped):
    policy, results = shipped
    for name, result in results.items():
        r = result.to_row()
        assert r["completed"] and r["crash_rate"] == 0, f"{policy} on {name}: not completed"
        assert r["mean_cm"] < TABLE_II[name][0], f"{policy} on {name}: {r['mean_cm']:.2f} cm vs Table II {TABLE_II[name][0]}"
        assert r["mean_speed"] >= 1.0, f"{policy} on {name}: {r['mean_speed']:.2f} m/s"


def test_pretrained_flies_a_held_out_shape_and_a_randomised_vehicle():
    held, = evaluate("pretrained", trajectories=["circle_tilted"], episodes=1, seed=0)  # measured 1.31 cm, 1.14 m/s
    assert "held_out" in held.tags and held.completed and held.mean_cm < 3.5
    # One draw of the DR eval ranges (episode seed 3: measured completed, 1.23 cm; of seeds 1-5, 2-5 complete).
    dr, = evaluate("pretrained", trajectories=["line_x"], episodes=1, seed=3, env_kwargs={"domain_randomization": "eval"})
    assert dr.completed and dr.crash_rate == 0


def test_pretrained_timed_completes_the_timed_reference_at_2_m_s():
    """``pretrained_timed`` (PPO from scratch on the timed reference only, agents/pretrained/timed.npz:
    run KQ8 seed 0, TG4E with 8x the precision term timed.on_schedule and the std capped at 0.5,
    55.8 M steps, 2026-12-25) measured at 2 m/s: line_x 2.75 cm, circle 1.48 cm, ellipse 2.41 cm from
    the moving target, all completed. The line_x and circle bounds refuse the policy shipped before
    (TG4E2 seed 0: 3.04 and 1.94 cm); at 1 m/s circle is 0.79 cm (0.81 before)."""
    results = evaluate("pretrained_timed", trajectories=["line_x", "circle", "ellipse"], episodes=1, seed=0,
                       env_kwargs={"reference_mode": "timed", "reference_speed": 2.0})
    bound = {"line_x": 2.9, "circle": 1.6, "ellipse": 2.6}
    assert sorted(r.name for r in results) == sorted(bound)
    for r in results:
        row = r.to_row()
        assert row["completed"] and row["crash_rate"] == 0, f"pretrained_timed on {r.name}: not completed"
        assert row["schedule_error_mean_cm"] < bound[r.name], (r.name, row["schedule_error_mean_cm"])
    task = results[0].env_config["task"]
    assert results[0].timed and task["observe_reference_mode"] and task["observe_schedule_past_end"]  # from the file's meta
    slow, = evaluate("pretrained_timed", trajectories=["circle"], episodes=1, seed=0,
                     env_kwargs={"reference_mode": "timed", "reference_speed": 1.0})
    assert slow.completed and slow.to_row()["schedule_error_mean_cm"] < 0.85, slow.to_row()["schedule_error_mean_cm"]

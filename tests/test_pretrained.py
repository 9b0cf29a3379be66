"""The shipped pretrained policy still flies: a change to the env that silently breaks it fails here."""

import pytest

from quad_envs.bench import TABLE_II, evaluate

# Trajectories with a comfortable margin under Table II (measured: 0.43, 0.55, 0.79, 0.24 cm).
GUARDED = ("line_x", "circle", "ouroboros_z", "spiral_v")


@pytest.fixture(scope="module")
def results():
    return {r.name: r for r in evaluate("pretrained", trajectories=list(GUARDED), episodes=1, seed=0)}


@pytest.mark.parametrize("name", GUARDED)
def test_pretrained_completes_within_table_ii(results, name):
    r = results[name].to_row()
    assert r["completed"], f"{name}: not completed"
    assert r["crash_rate"] == 0
    assert r["mean_cm"] < TABLE_II[name][0], f"{name}: {r['mean_cm']:.2f} cm vs Table II {TABLE_II[name][0]}"
    assert r["mean_speed"] >= 1.0


# The shipped from-scratch PPO policy (`--policy ppo`, agents/pretrained/ppo_recipe.npz): guarded where
# it meets issue 14's per-trajectory goals (measured: line_x 1.24 cm at 1.74 m/s, sin 1.40 cm at
# 1.55 m/s, spiral_v 1.10 cm at 1.64 m/s); it does not meet them on every common trajectory
# (docs/training.md, "The recipe").
PPO_GUARDED = ("line_x", "sin", "spiral_v")


@pytest.fixture(scope="module")
def ppo_results():
    return {r.name: r for r in evaluate("ppo", trajectories=list(PPO_GUARDED), episodes=1, seed=0)}


@pytest.mark.parametrize("name", PPO_GUARDED)
def test_ppo_completes_under_table_ii_at_1_m_s(ppo_results, name):
    r = ppo_results[name].to_row()
    assert r["completed"] and r["crash_rate"] == 0, f"{name}: not completed"
    assert r["mean_cm"] < TABLE_II[name][0], f"{name}: {r['mean_cm']:.2f} cm vs Table II {TABLE_II[name][0]}"
    assert r["mean_speed"] >= 1.0, f"{name}: {r['mean_speed']:.2f} m/s"


def test_ppo_flies_a_held_out_shape_and_a_randomised_vehicle():
    held, = evaluate("ppo", trajectories=["wheel_rot90"], episodes=1, seed=0)  # measured 1.56 cm, 1.38 m/s
    assert "held_out" in held.tags and held.completed and held.mean_cm < 2.5
    # One draw of the DR eval ranges (episode seed 2: measured completed, 2.60 cm).
    dr, = evaluate("ppo", trajectories=["line_x"], episodes=1, seed=2, env_kwargs={"domain_randomization": "eval"})
    assert dr.completed and dr.crash_rate == 0

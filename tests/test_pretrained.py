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

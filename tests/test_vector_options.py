"""MJX VectorEnv reset options and fresh unseeded resets (issue 11, case 2); only resets are
compiled, so these stay fast."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("jax")
import quad_envs  # noqa: E402, F401
from quad_envs.runtimes.cpu_env import QuadTrackEnv  # noqa: E402


@pytest.fixture(scope="module")
def venv():
    return gym.make_vec("QuadTrack-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        trajectories=["line_x", "sin"], reset_noise=0.05)


def current_names(venv):
    batch = venv.unwrapped.batch if hasattr(venv, "unwrapped") else venv.batch
    return set(batch.trajectory_names(np.asarray(batch._batch.env.traj_id)))


def test_reset_option_trajectory_is_honoured(venv):
    obs, _ = venv.reset(seed=1, options={"trajectory": "circle"})
    assert current_names(venv) == {"circle"}
    cpu = QuadTrackEnv(trajectory="circle")
    cpu_obs, _ = cpu.reset(seed=0)
    targets = slice(0, 9)  # the start noise moves the drone by <= 5 cm: targets within 5/3 cm
    np.testing.assert_allclose(obs[:, targets], np.repeat(cpu_obs[None, targets], 3, 0), atol=0.05 / 3 + 1e-6)
    venv.reset(seed=1, options={"trajectory": "sin"})  # in the pool: no new table
    assert current_names(venv) == {"sin"}
    venv.reset(seed=1)  # back to the pool
    assert current_names(venv) <= {"line_x", "sin"}


def test_misspelt_trajectory_and_unknown_options_are_refused(venv):
    with pytest.raises(ValueError, match="unknown trajectory 'circel'.*circle"):
        venv.reset(options={"trajectory": "circel"})
    with pytest.raises(ValueError, match=r"unknown reset options \['trajectories'\]"):
        venv.reset(options={"trajectories": ["circle"]})


def test_unseeded_resets_draw_fresh_episodes_seeded_ones_replay(venv):
    a, _ = venv.reset(seed=7)
    b, _ = venv.reset()
    c, _ = venv.reset()
    assert not np.allclose(a, b) and not np.allclose(b, c)
    again, _ = venv.reset(seed=7)
    np.testing.assert_array_equal(a, again)


def test_documented_options_reach_make_vec():
    venv = gym.make_vec("QuadTrack-v0", num_envs=1, vectorization_mode="vector_entry_point", trajectories=["line_x"],
                        corridor_mode="first_target", reward_scales={"access": 0.0}, observe_previous_target=True)
    cfg = venv.batch.config
    assert cfg.task.corridor_mode == "first_target" and cfg.reward.resolved_scales()["access"] == 0.0
    assert venv.single_observation_space.shape == (22,)


def test_sb3_vec_env_passes_set_options():
    pytest.importorskip("stable_baselines3")
    from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(2, trajectories=["line_x"], physics="rigid_body")
    venv.set_options({"trajectroy": "circle"})
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset()
    assert venv._options == [{}, {}]  # options apply to one reset only

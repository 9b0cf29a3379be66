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


# ------------------------------------------------------------------ issue 23 #9: the CPU env's checks
@pytest.mark.parametrize("make", [lambda n: np.ones((n, 4), bool), lambda n: np.ones((n, 4), complex),
                                  lambda n: [["0.1"] * 4] * n, lambda n: np.zeros((n, 4), object),
                                  lambda n: np.zeros((n, 3)), lambda n: np.zeros(4)])
def test_vector_env_refuses_actions_the_cpu_env_refuses(venv, make):
    """Bool, complex, string and object actions were converted to float32 (complex silently lost
    its imaginary part); they are refused as by the CPU env, before anything is stepped."""
    venv.reset(seed=0)
    bad = make(3)
    with pytest.raises(ValueError, match=r"action must be 3 x 4 real numbers, shape \(3, 4\); got shape"):
        venv.step(bad)
    cpu = QuadTrackEnv(trajectory="line_x")
    cpu.reset(seed=0)
    if np.asarray(bad).ndim == 2 and np.asarray(bad).shape[1] == 4:
        with pytest.raises(ValueError, match=r"action must be 4 real numbers"):
            cpu.step(np.asarray(bad)[0])


@pytest.mark.parametrize("num_envs", [2.5, "4", True, 0, -3])
def test_vector_env_refuses_a_num_envs_that_is_not_a_positive_integer(num_envs):
    with pytest.raises(ValueError, match="num_envs must be"):
        gym.make_vec("QuadTrack-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", trajectory="line_x")


@pytest.mark.parametrize("seed", [-1, 3.7, "5", np.float64(2.0)])
def test_vector_env_refuses_the_seeds_gymnasium_refuses(venv, seed):
    from gymnasium.error import Error

    with pytest.raises(Error, match="Seed must be"):
        venv.reset(seed=seed)
    with pytest.raises(Error, match="Seed must be"):
        QuadTrackEnv(trajectory="line_x").reset(seed=seed)


def test_vector_env_takes_large_seeds_as_distinct_replayable_episodes(venv):
    """reset(seed=2**70) was an OverflowError, and PRNGKey wrapped 2**32 onto seed 0."""
    zero, _ = venv.reset(seed=0)
    for big in (2**32, 2**70):
        a, _ = venv.reset(seed=big)
        again, _ = venv.reset(seed=big)
        np.testing.assert_array_equal(a, again)
        assert not np.allclose(a, zero)
    import jax

    from quad_envs.runtimes.mjx_batch import seed_key

    for small in (0, 7, 2**32 - 1):  # seeds below 2**32 keep their keys, so their episodes
        np.testing.assert_array_equal(seed_key(small), jax.random.PRNGKey(small))


def test_sb3_vec_env_refuses_bool_actions_too():
    pytest.importorskip("stable_baselines3")
    from quad_envs.runtimes.sb3_vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(2, trajectories=["line_x"], physics="rigid_body")
    venv.reset()
    with pytest.raises(ValueError, match=r"action must be 2 x 4 real numbers.*dtype bool"):
        venv.step(np.ones((2, 4), bool))

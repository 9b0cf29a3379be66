"""Config and env-option validation (issues 10 and 11): each case failed before its fix."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import quad_envs  # noqa: F401  (registers QuadTrack-v0)
from quad_envs.runtimes.cpu_env import QuadTrackEnv
from quad_envs.task.config import REWARD_SCALES, EnvConfig, RewardConfig, make_config
from quad_envs.task.tracking import METRIC_KEYS


def test_partial_scales_fill_from_the_variant_defaults():
    cfg = EnvConfig(reward=RewardConfig("report", {"access": 0.0}))
    assert dict(cfg.reward.resolved_scales()) == {**REWARD_SCALES["report"], "access": 0.0}
    env = QuadTrackEnv(trajectory="line_x", config=cfg)
    env.reset(seed=0)
    _, reward, *_, info = env.step(env.action_space.sample() * 0)  # raised KeyError before
    terms = {k: v for k, v in info.items() if k.startswith("reward_")}
    assert set(terms) == {f"reward_{k}" for k in REWARD_SCALES["report"]}
    assert reward == pytest.approx(sum(terms.values()))


def test_unknown_or_bad_scales_are_refused_by_name():
    with pytest.raises(ValueError, match=r"unknown reward terms \['progress'\]"):
        RewardConfig("report", {"progress": 1.0})
    with pytest.raises(ValueError, match="finite numbers"):
        RewardConfig("report", {"access": math.nan})


def test_reward_config_freezes_the_callers_dict_and_hashes():
    scales = {"access": 2.0}
    cfg = RewardConfig("report", scales)
    scales["access"] = 99.0
    scales["speed"] = 5.0
    assert cfg.resolved_scales()["access"] == 2.0 and cfg.resolved_scales()["speed"] == 1.0
    assert hash(cfg) == hash(RewardConfig("report", {"access": 2.0}))
    assert hash(EnvConfig(reward=cfg)) == hash(EnvConfig(reward=RewardConfig("report", {"access": 2.0})))
    with pytest.raises(TypeError):
        cfg.scales["access"] = 1.0


def test_make_config_keeps_custom_scales_when_the_variant_changes():
    base = EnvConfig(reward=RewardConfig("shaped", {"crash": -3.0}))
    assert make_config(base, reward_variant="shaped").reward.resolved_scales()["crash"] == -3.0
    with pytest.raises(ValueError, match="unknown reward terms"):  # never dropped silently
        make_config(base, reward_variant="report")
    cfg = make_config(base, reward_scales={"progress": 10.0})
    assert cfg.reward.resolved_scales()["crash"] == -3.0 and cfg.reward.resolved_scales()["progress"] == 10.0


@pytest.mark.parametrize("noise", [-1.0, math.nan, math.inf, 1e6])
def test_reset_noise_is_validated(noise):
    with pytest.raises(ValueError, match="reset_noise must be a number in"):
        QuadTrackEnv(trajectory="line_x", reset_noise=noise)


def test_mujoco_warning_ends_the_episode_as_nonfinite(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the warning to MUJOCO_LOG.TXT in the working directory
    env = QuadTrackEnv(trajectory="line_x", reset_noise=0.5)
    env.reset(seed=0)
    env.data.qvel[3:6] = 1e12  # MuJoCo will call this unstable and reset the body to qpos0
    _, _, terminated, truncated, info = env.step(np.zeros(4))
    assert env.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or \
        env.data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number > 0
    assert terminated and not truncated and info["nonfinite_state"]


def test_every_documented_option_reaches_gym_make():
    env = gym.make("QuadTrack-v0", trajectory="line_x", corridor_mode="first_target", end_on_completion=True,
                   observe_previous_target=True, n_targets=2, reset_noise=0.01, reward_variant="shaped",
                   action_mode="rotor_thrust", max_steps=10)
    cfg = env.unwrapped.config
    assert cfg.task.corridor_mode == "first_target" and cfg.task.n_targets == 2 and cfg.action_mode == "rotor_thrust"
    assert env.observation_space.shape == (2 * 3 + 10 + 3,)
    with pytest.raises(ValueError, match="corridor_mode must be one of"):
        gym.make("QuadTrack-v0", trajectory="line_x", corridor_mode="tube")


@pytest.mark.parametrize("action, shape", [([0.0, 0.0, 0.0], "(3,)"), (np.zeros((4, 1)), r"(4, 1)"),
                                           (np.zeros(4, complex), "(4,)"), (np.zeros(4, bool), "(4,)"),
                                           (["a", "b", "c", "d"], "(4,)")])
def test_bad_action_shape_or_dtype_says_what_was_expected(action, shape):
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be 4 real numbers, shape \(4,\); got shape " + shape.replace("(", r"\(").replace(")", r"\)")):
        env.step(action)
    env.step(np.zeros(4, np.int64))  # integers are real numbers
    env.step([0.0, 0.0, 0.0, 0.0])


def test_reset_options_unknown_key_refused():
    env = QuadTrackEnv(trajectory="line_x")
    with pytest.raises(ValueError, match=r"unknown reset options \['trajectroy'\]"):
        env.reset(options={"trajectroy": "circle"})


def test_step_metrics_are_the_declared_keys():
    env = QuadTrackEnv(trajectory="line_x")
    env.reset(seed=0)
    info = env.step(np.zeros(4))[-1]
    assert set(METRIC_KEYS) <= set(info)


def test_unflyable_trajectories_are_refused_with_the_reason(tmp_path):
    low = tmp_path / "low.csv"
    low.write_text("x,y,z\n0,0,0.5\n1,0,0.5\n")
    with pytest.raises(ValueError, match="'low' cannot be flown: 2 of its 2 points lie below the 0.8 m floor"):
        QuadTrackEnv(trajectory=str(low))
    with pytest.raises(ValueError, match="cannot be flown"):
        QuadTrackEnv(trajectories=[str(low)])
    tiny = tmp_path / "tiny.csv"
    tiny.write_text("x,y,z\n0,0,1\n0.001,0,1\n")
    env = QuadTrackEnv(trajectory="line_x")
    with pytest.raises(ValueError, match="fewer than 2 distinct points"):
        env.reset(options={"trajectory": str(tiny)})


def test_a_tag_pool_leaves_out_unflyable_dataset_entries_with_a_warning(monkeypatch):
    """Every dataset trajectory is flyable (tests/test_trajectories.py); a stricter rule that
    refuses one of them shows how a tag pool treats it."""
    from quad_envs import trajectories
    from quad_envs.runtimes import pools

    cross = trajectories.load("cross").points
    monkeypatch.setattr(pools, "unflyable_reason",
                        lambda points, task: "a test rule" if np.array_equal(points, cross) else None)
    with pytest.warns(UserWarning, match="cross"):
        env = QuadTrackEnv(trajectories="all")
    assert "cross" in env.skipped_trajectories and "cross" not in env._pool
    assert "roll" in env._pool and len(env._pool) == len(trajectories.names()) - 1
    with pytest.raises(ValueError, match="'cross' cannot be flown: a test rule"):
        QuadTrackEnv(trajectory="cross")


def test_a_name_in_a_plus_mix_is_as_explicit_as_one_in_a_list(monkeypatch):
    """Issue 23: "cross+circle" warned while ["circle", "cross"] (and `--trajectories
    circle,cross`) refused. A name is refused wherever it is named; only a tag leaves it out.
    (Every dataset trajectory is flyable since the v0 freeze; a stricter test rule refuses cross.)"""
    from quad_envs import trajectories
    from quad_envs.runtimes import pools

    cross = trajectories.load("cross").points
    monkeypatch.setattr(pools, "unflyable_reason",
                        lambda points, task: "a test rule" if np.array_equal(points, cross) else None)
    for spec in ("cross+circle", ["circle", "cross"], "circle+cross+procedural"):
        with pytest.raises(ValueError, match="'cross' cannot be flown"):
            QuadTrackEnv(trajectories=spec)
    with pytest.warns(UserWarning, match="cross"):
        env = QuadTrackEnv(trajectories="uncommon+circle")  # cross came with the tag: left out
    assert "cross" not in env._pool and "circle" in env._pool


# ------------------------------------------------------------------ issue 23 #14: option types
@pytest.mark.parametrize("option, value, message", [
    ("observe_previous_target", "false", "observe_previous_target must be True or False, got 'false'"),
    ("end_on_completion", 1, "end_on_completion must be True or False, got 1"),
    ("observe_reference_mode", "yes", "observe_reference_mode must be True or False"),
    ("max_steps", 1.5, "max_steps must be an integer, got 1.5"),
    ("max_steps", "30", "max_steps must be an integer, got '30'"),
    ("max_steps", True, "max_steps must be an integer, got True"),
    ("n_targets", 2.7, "n_targets must be an integer, got 2.7"),
    ("n_targets", 0, "n_targets must be an integer >= 1, got 0"),
])
def test_bool_and_int_options_refuse_other_types_naming_the_option(option, value, message):
    """"false" counted as True and 1.5 / 2.7 were truncated."""
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        gym.make("QuadTrack-v0", trajectory="line_x", **{option: value})


def test_integral_numbers_and_numpy_bools_are_taken_as_their_values():
    cfg = make_config(max_steps=np.int64(30), n_targets=2.0, observe_previous_target=np.bool_(True))
    assert cfg.timing.max_steps == 30 and type(cfg.timing.max_steps) is int
    assert cfg.task.n_targets == 2 and type(cfg.task.n_targets) is int
    assert cfg.task.observe_previous_target is True
    from dataclasses import replace

    with pytest.raises(ValueError, match="max_steps must be an integer, got 1.5"):
        replace(EnvConfig(), timing=replace(EnvConfig().timing, max_steps=1.5))  # direct construction too


@pytest.mark.parametrize("value", [True, "2", b"2", (1.0,), (1.0, 2.0, 3.0), ("1", "2"), None])
def test_reference_speed_must_be_a_number_or_a_pair_of_numbers(value):
    """True flew at 1 m/s, "2" was a numpy TypeError: both refused in one line."""
    with pytest.raises(ValueError, match=r"^reference_speed must be a number \(m/s\) or a \(lo, hi\) pair"):
        EnvConfig(task=EnvConfig().task.__class__(reference_mode="timed", reference_speed=value))
    if value is not None:  # make_config's None means "keep the default"
        with pytest.raises(ValueError, match="^reference_speed must be"):
            make_config(reference_mode="timed", reference_speed=value)
    assert make_config(reference_mode="timed", reference_speed=np.float32(2.0)).task.reference_speed == 2.0
    assert make_config(reference_mode="timed", reference_speed=[1, 3]).task.reference_speed == (1, 3)


def test_every_make_config_shortcut_sets_the_field_of_its_name_and_an_unknown_one_is_refused():
    from quad_envs.task.config import CONFIG_SHORTCUTS

    other = {"action_mode": "rotor_thrust", "max_steps": 77, "n_targets": 4, "reset_noise": 0.1,
             "observe_previous_target": True, "end_on_completion": True, "random_start": 0.5,
             "random_start_speed": 2.0, "stall_steps": 5, "capture_radius": 0.1, "corridor_mode": "first_target",
             "reference_mode": "timed", "reference_speed": 2.0, "reference_accel": 3.0,
             "observe_reference_mode": True, "observe_error_integral": True, "observe_previous_action": True,
             "observe_feed_forward": True, "observe_schedule_past_end": True,
             "vehicle": "racer"}
    assert set(other) == set(CONFIG_SHORTCUTS)
    default = EnvConfig()
    for name, value in other.items():
        part = CONFIG_SHORTCUTS[name][0]
        cfg = make_config(**{name: value})
        assert getattr(getattr(cfg, part) if part else cfg, name) == value, name
        assert make_config(default, **{name: None}) == default, name  # None keeps the base's value
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_target'"):
        make_config(n_target=4)

"""The JAX PPO learner: the update's maths, determinism, resume, export and that it learns.

Small batches on the hand-written rigid-body physics keep each compile and run to seconds.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quad_envs.agents import jax_learner
from quad_envs.agents.options import preset_options
from quad_envs.agents.ppo_jax import apply, check_settings, clipped_surrogate, gae, log_prob, with_action_std_cap
from quad_envs.benchmark.policy_file import load_policy

SMALL_OPTIONS = dict(num_envs=32, n_steps=8, mini_batches=4, n_epochs=2, net_arch=(32, 32), trajectories="line_x",
                     physics="rigid_body", reward_variant="shaped", observe_previous_target=True,
                     end_on_completion=True, tensorboard=False, progress_bar=False, seed=3)
SMALL = preset_options("reference", **SMALL_OPTIONS)
STEPS_PER_UPDATE = SMALL.num_envs * SMALL.n_steps


def small(**changes):
    """The small JAX learner's options with ``changes``."""
    return preset_options("reference", **{**SMALL_OPTIONS, **changes})


@pytest.fixture(scope="module")
def learner():
    ppo, env = jax_learner.make_learner(SMALL, devices=1)
    return ppo, jax.jit(ppo.rollout), jax.jit(ppo.update)


def _leaves(runner):
    return [np.asarray(x) for x in jax.tree.leaves(runner.params)]


def test_logged_completion_leaves_out_episodes_that_started_at_a_random_point():
    from quad_envs.agents.ppo_jax import rollout_metrics

    # 4 steps x 3 envs; ended episodes: (0,0) completed from point 0, (1,1) completed from a random
    # point, (2,2) crashed from point 0, (3,0) completed from a random point
    done = jnp.zeros((4, 3), bool).at[0, 0].set(True).at[1, 1].set(True).at[2, 2].set(True).at[3, 0].set(True)
    completed = jnp.zeros((4, 3), bool).at[0, 0].set(True).at[1, 1].set(True).at[3, 0].set(True)
    random = jnp.zeros((4, 3), bool).at[1, 1].set(True).at[3, 0].set(True)
    info = {"done": done, "completed": completed, "random_start": random, "reward": jnp.ones((4, 3)),
            "final_return": jnp.zeros((4, 3)), "final_length": jnp.zeros((4, 3), jnp.int32)}
    out = rollout_metrics(info)
    assert int(out["episodes"]) == 4 and float(out["completed_fraction"]) == pytest.approx(0.5)  # 1 of 2 from point 0
    assert "random_start" not in out
    only_random = rollout_metrics(dict(info, random_start=done))
    assert np.isnan(float(only_random["completed_fraction"]))  # no episode from point 0: not measured


def test_clipped_surrogate_has_no_gradient_past_the_clip():
    grad = jax.grad(lambda r, a: clipped_surrogate(r, a, 0.2).sum())
    ratio = jnp.array([0.5, 0.9, 1.1, 1.5, 0.5, 1.5])
    adv = jnp.array([1.0, 1.0, 1.0, 1.0, -1.0, -1.0])
    g = np.asarray(grad(ratio, adv))
    # inside the clip the gradient is the advantage; past it in the advantage's direction, 0
    np.testing.assert_allclose(g, [1.0, 1.0, 1.0, 0.0, 0.0, -1.0])


def test_gae_matches_a_hand_computed_case():
    r = jnp.array([[1.0], [1.0], [1.0]])
    v = jnp.array([[0.5], [0.5], [0.5]])
    done = jnp.array([[False], [True], [False]])
    adv, ret = gae(r, v, done, jnp.array([2.0]), gamma=0.9, lam=0.5)
    a2 = 1 + 0.9 * 2.0 - 0.5  # last step bootstraps from last_value
    a1 = 1 - 0.5  # the episode ended with step 1: no bootstrap
    a0 = (1 + 0.9 * 0.5 - 0.5) + 0.9 * 0.5 * a1
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), np.asarray(adv) + 0.5, rtol=1e-6)


def test_one_update_lowers_the_surrogate_loss_on_its_batch(learner):
    ppo, rollout, update = learner
    runner, traj, last_value, _ = rollout(ppo.init(jax.random.PRNGKey(0)))
    adv, _ = gae(traj.reward, traj.value, traj.done, last_value, ppo.s.gamma, ppo.s.gae_lambda)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)

    def surrogate(params):
        mean, _ = apply(params, traj.obs, ppo.s)
        ratio = jnp.exp(log_prob(mean, params["log_std"], traj.action) - traj.log_prob)
        return float(-clipped_surrogate(ratio, adv, ppo.s.clip_range).mean()), np.asarray(ratio)

    before, ratio0 = surrogate(runner.params)
    np.testing.assert_allclose(ratio0, 1.0, atol=1e-4)  # the rollout's own policy: ratio 1
    runner, metrics = update(runner, traj, last_value)
    after, ratio1 = surrogate(runner.params)
    assert after < before - 1e-4, (before, after)
    assert 0.0 <= float(metrics["clip_fraction"]) <= 1.0


def test_same_seed_gives_identical_parameters(learner):
    ppo, rollout, update = learner

    def two_updates(seed):
        runner = ppo.init(jax.random.PRNGKey(seed))
        for _ in range(2):
            runner, traj, last_value, _ = rollout(runner)
            runner, _ = update(runner, traj, last_value)
        return _leaves(runner)

    a, b, c = two_updates(5), two_updates(5), two_updates(6)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, z) for x, z in zip(a, c))


def test_resume_equals_an_uninterrupted_run_and_export_matches(tmp_path):
    opts = small(checkpoint_every=STEPS_PER_UPDATE)
    jax_learner.train(dataclasses.replace(opts, total_steps=4 * STEPS_PER_UPDATE), tmp_path / "straight")
    jax_learner.train(dataclasses.replace(opts, total_steps=2 * STEPS_PER_UPDATE), tmp_path / "split")
    info = json.loads((tmp_path / "split" / "checkpoint.json").read_text())
    assert info["update"] == 2
    jax_learner.train(dataclasses.replace(opts, total_steps=4 * STEPS_PER_UPDATE), tmp_path / "split", resume=True)
    a = np.load(tmp_path / "straight" / "jax_checkpoint.npz")
    b = np.load(tmp_path / "split" / "jax_checkpoint.npz")
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)

    # the weights-only export acts as the in-JAX actor (deterministic mean, normalised obs)
    ppo, _ = jax_learner.make_learner(opts, devices=1)
    runner = jax_learner.load_checkpoint(tmp_path / "straight" / "jax_checkpoint.npz", ppo.init(jax.random.PRNGKey(0)))
    policy = load_policy(tmp_path / "straight" / "policy.npz")
    obs = np.asarray(runner.batch.env.obs)
    mean, _ = apply(runner.params, runner.obs_stats.normalize(obs, ppo.s.clip_obs), ppo.s)
    np.testing.assert_allclose(policy(obs), np.clip(np.asarray(mean), -1, 1), atol=1e-5)
    assert policy.meta["env"]["observe_previous_target"] is True


def test_timed_fraction_mixes_reference_modes_in_one_batch_and_the_policy_observes_which(tmp_path):
    from quad_envs.benchmark.policies import policy_env_kwargs
    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    opts = small(timed_fraction=0.25, timed_speeds=(1.0, 3.0), random_start=0.3,
                total_steps=2 * STEPS_PER_UPDATE)
    ppo, _ = jax_learner.make_learner(opts, devices=1)
    runner = ppo.init(jax.random.PRNGKey(0))
    mode = np.asarray(runner.batch.env.obs)[:, -1]
    np.testing.assert_array_equal(mode, [0.0] * 24 + [1.0] * 8)  # 25 % of 32 envs fly the timed reference
    waypoints, timed = runner.batch.parts
    assert np.all(np.asarray(waypoints.env.task.speed) == 0.0)
    speeds = np.asarray(timed.env.task.speed)
    assert np.all((speeds >= 1.0) & (speeds <= 3.0)) and speeds.std() > 0
    runner, _, _, roll = jax.jit(ppo.rollout)(runner)
    assert {"reward_on_schedule", "reward_progress"} <= set(roll)  # both modes' terms, 0 where a mode lacks one
    np.testing.assert_array_equal(np.asarray(runner.batch.env.obs)[:, -1], mode)  # auto-resets keep each env's mode

    jax_learner.train(opts, tmp_path / "run")
    policy = load_policy(tmp_path / "run" / "policy.npz")
    assert policy.meta["env"]["observe_reference_mode"] is True and policy.meta["env"]["timed_fraction"] == 0.25
    env = QuadTrackEnv(trajectory="line_x", reference_mode="timed", **policy_env_kwargs(policy))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (policy.meta["obs_size"],) and obs[-1] == 1.0
    assert np.all(np.isfinite(policy(obs)))


def test_the_previous_action_entry_travels_in_the_policy_file_and_a_warm_start_checks_it(tmp_path):
    from quad_envs.agents.warm_start import init_policy_problem
    from quad_envs.benchmark.policies import policy_env_kwargs
    from quad_envs.runtimes.cpu_env import QuadTrackEnv

    opts = small(observe_previous_action=True, total_steps=STEPS_PER_UPDATE)
    jax_learner.train(opts, tmp_path / "run")
    path = tmp_path / "run" / "policy.npz"
    policy = load_policy(path)
    assert policy.meta["env"]["observe_previous_action"] is True and policy.obs_size == 26  # 22 + 4
    obs, _ = QuadTrackEnv(trajectory="line_x", **policy_env_kwargs(policy)).reset(seed=0)
    assert obs.shape == (26,) and np.all(obs[22:26] == 0.0)
    assert init_policy_problem(path, opts) is None
    # the error integral and the mode flag add 4 entries too: the same size, other entries
    other = dataclasses.replace(opts, observe_previous_action=False, observe_error_integral=True, timed_fraction=0.25)
    assert init_policy_problem(path, other) == "it was made with observe_error_integral=False, the run has True"


def test_a_mixed_batch_refuses_parts_of_other_sizes_and_a_wrong_count():
    from quad_envs.runtimes.mjx_env import MjxQuadTrack
    from quad_envs.runtimes.mjx_mixed import mixed_batched

    three = MjxQuadTrack("line_x", physics="rigid_body")
    four = MjxQuadTrack("line_x", physics="rigid_body", n_targets=4)
    with pytest.raises(ValueError, match="must agree on observation and action sizes"):
        mixed_batched([(three, 2), (four, 2)])
    reset, _ = mixed_batched([(three, 2), (MjxQuadTrack("line_x", physics="rigid_body", reference_mode="timed"), 1)])
    with pytest.raises(ValueError, match=r"holds 3 envs \(\[2, 1\]\), not 4"):
        reset(jax.random.PRNGKey(0), 4)


def test_damaged_checkpoint_is_refused_with_its_name(tmp_path):
    (tmp_path / "jax_checkpoint.npz").write_bytes(b"PK\x03\x04 truncated")
    ppo, _ = jax_learner.make_learner(SMALL, devices=1)
    with pytest.raises(jax_learner.CheckpointError, match="jax_checkpoint.npz: damaged checkpoint"):
        jax_learner.load_checkpoint(tmp_path / "jax_checkpoint.npz", ppo.init(jax.random.PRNGKey(0)))


def test_settings_refuse_an_uneven_minibatch_split_and_unresolved_sizes():
    with pytest.raises(ValueError, match="divisible by mini_batches"):
        check_settings(preset_options("reference", num_envs=10, n_steps=3, mini_batches=4))
    with pytest.raises(ValueError, match="num_envs and n_steps must be set"):
        check_settings(preset_options("reference"))
    with pytest.raises(TypeError, match="takes TrainOptions"):
        jax_learner.make_learner(dict(SMALL_OPTIONS))


def test_short_training_on_line_x_raises_the_return(tmp_path):
    """200k steps on line_x (about 30 s): the mean episode return of the last 5 updates beats
    that of the first 5 by more than 30. Measured with these settings (seeds 0, 1, 2): -37 -> +235,
    -34 -> +10, -33 -> +189; the test flies seed 0."""
    opts = small(num_envs=256, n_steps=16, n_epochs=8, mini_batches=8, net_arch=(64, 64),
                learning_rate=1e-3, total_steps=200_000, log_every=1, seed=0)
    jax_learner.train(opts, tmp_path / "run")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    returns = [float(r["episode_return"]) for r in rows if r["episode_return"] not in ("nan", "")]
    first, last = np.mean(returns[:5]), np.mean(returns[-5:])
    assert last > first + 30.0, (first, last)


@pytest.mark.skipif(sys.platform != "linux", reason="forced host devices")
def test_two_devices_equal_one_device():
    code = textwrap.dedent(f"""
        import jax, numpy as np
        from quad_envs.agents import jax_learner
        from quad_envs.agents.options import preset_options
        opts = preset_options('reference', **{SMALL_OPTIONS!r})
        out = []
        for d in (1, 2):
            ppo, _ = jax_learner.make_learner(opts, devices=d)
            runner = ppo.init(jax.random.PRNGKey(0))
            for _ in range(2):
                runner, traj, last_value, _ = jax.jit(ppo.rollout)(runner)
                runner, _ = jax.jit(ppo.update)(runner, traj, last_value)
            out.append([np.asarray(x) for x in jax.tree.leaves(runner.params)])
        assert len(jax.local_devices()) == 2
        worst = max(float(np.abs(a - b).max()) for a, b in zip(*out))
        print("max abs difference", worst)
        assert worst < 1e-4, worst
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]


def test_the_linear_schedule_anneals_the_learning_rate_to_zero_over_the_run(tmp_path):
    opts = small(lr_schedule="linear", learning_rate=1e-3, total_steps=4 * STEPS_PER_UPDATE, log_every=1)
    assert opts.learning_rate_at(0, 0.0) == 1e-3 and opts.learning_rate_at(opts.total_steps, 0.0) == 0.0
    timed = dataclasses.replace(opts, total_steps=10**9, time_budget=100.0)
    assert timed.learning_rate_at(0, 25.0) == pytest.approx(7.5e-4)  # by time, when the budget ends first
    assert timed.learning_rate_at(10**9 // 2, 25.0) == pytest.approx(5e-4)  # by steps, when they are further on
    tail = dataclasses.replace(timed, lr_decay_start=0.6, lr_final=0.1)  # held, then down to a floor
    assert tail.learning_rate_at(0, 59.0) == tail.learning_rate_at(0, 60.0) == 1e-3
    assert tail.learning_rate_at(0, 80.0) == pytest.approx(1e-3 * (1 - 0.9 * 0.5))
    assert tail.learning_rate_at(0, 100.0) == tail.learning_rate_at(0, 150.0) == pytest.approx(1e-4)
    jax_learner.train(opts, tmp_path / "run")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    np.testing.assert_allclose([float(r["learning_rate"]) for r in rows], [1e-3, 7.5e-4, 5e-4, 2.5e-4], rtol=1e-5)


def test_the_action_noise_anneal_caps_the_std_log_linearly_and_keeps_a_lower_learned_one(tmp_path):
    opts = small(action_std_final=0.01, init_log_std=0.0, total_steps=4 * STEPS_PER_UPDATE, log_every=1)
    assert small().action_std_cap_at(0, 0.0) is None
    assert opts.action_std_cap_at(0, 0.0) == pytest.approx(1.0)
    assert opts.action_std_cap_at(2 * STEPS_PER_UPDATE, 0.0) == pytest.approx(0.1)  # log-linear: halfway, 10^-1
    assert opts.action_std_cap_at(8 * STEPS_PER_UPDATE, 0.0) == pytest.approx(0.01)
    tail = dataclasses.replace(opts, lr_schedule="linear", lr_decay_start=0.5)  # held until the decay starts
    assert tail.action_std_cap_at(2 * STEPS_PER_UPDATE, 0.0) == pytest.approx(1.0)
    assert tail.action_std_cap_at(3 * STEPS_PER_UPDATE, 0.0) == pytest.approx(0.1)
    held = dataclasses.replace(opts, action_std_final=None, action_std_max=0.25)  # constant for the whole run
    assert [held.action_std_cap_at(k * STEPS_PER_UPDATE, 0.0) for k in (0, 4)] == [0.25, 0.25]
    both = dataclasses.replace(opts, action_std_max=0.25)  # the lower of the two caps holds
    assert [both.action_std_cap_at(k * STEPS_PER_UPDATE, 0.0) for k in (0, 2, 4)] == pytest.approx([0.25, 0.1, 0.01])
    ppo, _ = jax_learner.make_learner(opts, devices=1)
    runner = ppo.init(jax.random.PRNGKey(0))
    runner = runner._replace(params={**runner.params, "log_std": jnp.log(jnp.asarray([0.05, 0.5, 1.0, 2.0]))})
    capped = with_action_std_cap(runner, 0.2)
    np.testing.assert_allclose(np.exp(np.asarray(capped.params["log_std"])), [0.05, 0.2, 0.2, 0.2], rtol=1e-6)
    jax_learner.train(opts, tmp_path / "run")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    # the std each update ended with: the cap of its rollout (1, 10^-0.5, 10^-1, 10^-1.5), moved by the
    # update's few Adam steps on the log std (lr 3e-4) at most
    np.testing.assert_allclose([float(r["std"]) for r in rows], 10.0 ** (-np.arange(4) / 2), rtol=0.01)


def test_the_dr_curriculum_moves_the_ranges_over_its_span_and_logs_the_level(tmp_path):
    opts = small(domain_randomization="train", dr_curriculum="eval", dr_curriculum_span=(0.25, 0.75),
                 total_steps=4 * STEPS_PER_UPDATE, log_every=1)
    half = 2 * STEPS_PER_UPDATE
    assert opts.dr_level_at(0, 0.0) == 0.0 and opts.dr_level_at(STEPS_PER_UPDATE, 0.0) == 0.0
    assert opts.dr_level_at(half, 0.0) == pytest.approx(0.5) and opts.dr_level_at(4 * STEPS_PER_UPDATE, 0.0) == 1.0
    ppo, env = jax_learner.make_learner(opts, devices=1)
    runner = ppo.init(jax.random.PRNGKey(0))
    assert env._dr_queue.max_delay == 2  # eval's delay fits the queue from the start
    np.testing.assert_array_equal(np.asarray(runner.batch.env.dr_level), 0.0)
    jax_learner.train(opts, tmp_path / "run")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "run" / "progress.csv")))
    # the level each rollout flew at: at 0, 1/4, 2/4 and 3/4 of the run
    np.testing.assert_allclose([float(r["dr_level"]) for r in rows], [0.0, 0.0, 0.5, 1.0], atol=1e-6)
    assert json.loads((tmp_path / "run" / "run.json").read_text())["options"]["dr_curriculum"] == "eval"


def test_the_privileged_critic_sees_the_dr_draw_and_the_ended_episodes_draw_for_its_bootstrap(tmp_path):
    from quad_envs.task.randomization import PRIVILEGED_SIZE

    opts = small(domain_randomization="eval", privileged_critic=True, total_steps=2 * STEPS_PER_UPDATE, stall_steps=3)
    ppo, env = jax_learner.make_learner(opts, devices=1)
    runner = ppo.init(jax.random.PRNGKey(0))
    n_obs = env.obs_size
    assert ppo.privileged_size == PRIVILEGED_SIZE
    assert runner.params["vf"][0]["w"].shape[0] == n_obs + PRIVILEGED_SIZE  # the critic's input
    assert runner.params["pi"][0]["w"].shape[0] == n_obs  # the actor's is unchanged
    b = runner.batch
    params = b.env.dr.params
    np.testing.assert_allclose(b.privileged[:, 0], (np.asarray(params.mass_scale) - 1) / 0.2, rtol=1e-5)
    np.testing.assert_allclose(b.privileged[:, 5], np.asarray(params.action_delay) / 2.0)
    # the value depends on the privileged entries: the critic uses them
    obs = runner.obs_stats.normalize(b.env.obs, opts.clip_obs)
    _, v = apply(runner.params, obs, opts, b.privileged)
    _, v_other = apply(runner.params, obs, opts, b.privileged + 1.0)
    assert np.abs(np.asarray(v) - np.asarray(v_other)).max() > 1e-4
    # an episode that ends (a stall after 3 steps) keeps its draw in terminal_privileged
    step = jax.jit(ppo.step_fn)
    for _ in range(4):
        before = b
        b = step(b, jnp.zeros((opts.num_envs, 4)))
        done = np.asarray(b.env.terminated | b.env.truncated)
        if done.any():
            break
    assert done.any()
    old = (np.asarray(before.env.dr.params.mass_scale) - 1) / 0.2
    new = (np.asarray(b.env.dr.params.mass_scale) - 1) / 0.2
    np.testing.assert_allclose(np.asarray(b.terminal_privileged)[:, 0], old, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(b.privileged)[:, 0], new, rtol=1e-5)
    assert not np.allclose(old[done], new[done])  # the reset drew afresh
    # it trains, and the policy file holds the actor only
    jax_learner.train(opts, tmp_path / "run")
    policy = load_policy(tmp_path / "run" / "policy.npz")
    assert policy.weights[0].shape[1] == n_obs


def test_the_caps_terms_are_the_mean_action_gaps_of_continuing_steps_and_of_perturbed_observations():
    from quad_envs.agents.ppo_jax import SMOOTH_SPATIAL_STD, actor_mean, init_params, smoothness_terms

    s = small(smooth_temporal=0.3, smooth_spatial=0.2)
    params = init_params(jax.random.PRNGKey(1), 6, 4, s)
    params["pi_head"] = dict(params["pi_head"], w=params["pi_head"]["w"] * 100.0)  # actions that differ
    obs = jax.random.normal(jax.random.PRNGKey(2), (5, 6))
    next_obs = obs.at[:4].add(0.1).at[4].set(50.0)  # sample 4's episode ended: its next obs is another's start
    continues = jnp.array([1.0, 1.0, 1.0, 1.0, 0.0])
    mean, _ = apply(params, obs, s)
    np.testing.assert_allclose(actor_mean(params, obs, s), mean, rtol=1e-6)
    key = jax.random.PRNGKey(3)
    terms = smoothness_terms(params, obs, mean, next_obs, continues, key, s)
    gap = np.sum((np.asarray(actor_mean(params, next_obs, s)) - np.asarray(mean)) ** 2, axis=-1)
    assert float(terms["smooth_temporal"]) == pytest.approx(gap[:4].mean(), rel=1e-5)  # the ended sample left out
    assert gap[4] > 10 * gap[:4].max()
    noisy = obs + SMOOTH_SPATIAL_STD * jax.random.normal(key, obs.shape)
    spatial = np.sum((np.asarray(actor_mean(params, noisy, s)) - np.asarray(mean)) ** 2, axis=-1).mean()
    assert float(terms["smooth_spatial"]) == pytest.approx(spatial, rel=1e-5) and spatial > 0
    assert smoothness_terms(params, obs, mean, next_obs, continues, key, small()) == {}  # off: no term


def test_the_temporal_smoothness_term_makes_the_actor_smoother_than_the_same_run_without_it():
    from quad_envs.agents.ppo_jax import actor_mean

    def gap_after_updates(weight):
        ppo, _ = jax_learner.make_learner(small(smooth_temporal=weight, learning_rate=3e-3, n_epochs=4), devices=1)
        rollout, update = jax.jit(ppo.rollout), jax.jit(ppo.update)
        runner = ppo.init(jax.random.PRNGKey(0))
        for _ in range(4):
            runner, traj, last_value, _ = rollout(runner)
            runner, metrics = update(runner, traj, last_value)
        runner, traj, _, _ = rollout(runner)
        m = actor_mean(runner.params, traj.obs, ppo.s)  # (T, N, 4): consecutive steps of each env
        keep = ~np.asarray(traj.done[:-1])
        return float(np.sum(np.diff(np.asarray(m), axis=0) ** 2, axis=-1)[keep].mean()), metrics

    plain, metrics_plain = gap_after_updates(0.0)
    smooth, metrics = gap_after_updates(100.0)
    assert "smooth_temporal" in metrics and "smooth_temporal" not in metrics_plain
    assert smooth < 0.5 * plain, (smooth, plain)

"""PPO in JAX, on the device: rollout over the MJX batch, GAE and every epoch and mini-batch of an
update compiled into XLA programs, in the PureJaxRL / CleanRL-JAX style.

Semantics (docs/training.md compares them with SB3's and skrl's):
- Gaussian policy with a state-independent log std; actions are clipped to [-1, 1] for the env
  only (the stored action is the sample, as SB3 does).
- Running observation normalisation (SB3's VecNormalize: updated with every step's batch,
  clip 10, eps 1e-8) and reward scaling by the running std of the discounted return.
- Time-limit bootstrapping: a truncated episode's reward gets gamma * V(last observation); a
  termination (crash, completion) does not.
- GAE(gamma, lambda); advantages normalised per mini-batch; clipped surrogate; value clipping
  around the old value; entropy bonus; global grad-norm clip; Adam (eps 1e-5).
- Beyond SB3, as the reference's skrl PPO: an optional shared trunk for policy and value, the
  KL-adaptive learning rate after every epoch, and a running standardiser for value targets.
- Data-parallel over the devices of a 1-D mesh: the env batch is sharded along its first axis
  and the update is one program over the global batch, whose gradient mean XLA computes with
  all-reduces across the devices (the same numbers as one device, up to float summation order).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from quad_envs.agents.nets import JAX_ACTIVATIONS, jax_activation
from quad_envs.agents.options import LR_SCHEDULES, TrainOptions
from quad_envs.benchmark.policy_file import OBS_EPSILON, MLPPolicy

ACTIVATIONS = {name: jax_activation(name) for name in JAX_ACTIVATIONS}  # keyed by the policy file's names
NORM_EPS = OBS_EPSILON
KL_FACTOR, LR_FACTOR, MIN_LR, MAX_LR = 2.0, 1.5, 1e-6, 1e-2  # skrl's KLAdaptiveLR
SMOOTH_SPATIAL_STD = 0.05  # --smooth-spatial: the perturbation's std, in normalised observation units


def check_settings(s: TrainOptions) -> None:
    """ValueError for options the learner cannot run: num_envs and n_steps unresolved, an
    unknown activation or LR schedule, a batch that mini_batches does not split."""
    if s.num_envs is None or s.n_steps is None:
        raise ValueError("num_envs and n_steps must be set (quadtrack-train resolves them; pass them when calling "
                         "the learner directly)")
    if s.activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {s.activation!r}")
    if s.lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {s.lr_schedule!r}")
    if (s.num_envs * s.n_steps) % s.mini_batches:
        raise ValueError(f"num_envs * n_steps ({s.num_envs * s.n_steps}) must be divisible by "
                         f"mini_batches ({s.mini_batches})")


# ------------------------------------------------------------------ running statistics
class RunningStats(NamedTuple):
    """Mean and variance of a stream of batches (Chan et al.), as SB3's RunningMeanStd."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def create(cls, shape=()) -> "RunningStats":
        return cls(jnp.zeros(shape, jnp.float32), jnp.ones(shape, jnp.float32), jnp.asarray(1e-4, jnp.float32))

    def update(self, x: jax.Array) -> "RunningStats":
        x = x.reshape((-1,) + self.mean.shape)
        b_mean, b_var, b_n = x.mean(0), x.var(0), x.shape[0]
        delta = b_mean - self.mean
        total = self.count + b_n
        mean = self.mean + delta * b_n / total
        m2 = self.var * self.count + b_var * b_n + delta**2 * self.count * b_n / total
        return RunningStats(mean, m2 / total, total)

    def normalize(self, x, clip: float):
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + NORM_EPS), -clip, clip)


# ------------------------------------------------------------------ networks
def _dense(key, n_in, n_out, gain):
    w = jax.nn.initializers.orthogonal(gain)(key, (n_in, n_out), jnp.float32)
    return {"w": w, "b": jnp.zeros(n_out, jnp.float32)}


def _mlp_init(key, sizes, gain=math.sqrt(2.0)):
    keys = jax.random.split(key, len(sizes) - 1)
    return [_dense(k, a, b, gain) for k, a, b in zip(keys, sizes[:-1], sizes[1:])]


def init_params(key, obs_size: int, action_size: int, s: TrainOptions, privileged_size: int = 0) -> dict:
    """SB3's initialisation: orthogonal, gain sqrt 2 for hidden layers, 0.01 for the action
    head, 1 for the value head; log std ``init_log_std`` (0 by default). The critic's input has
    ``privileged_size`` more entries (an asymmetric critic)."""
    k_pi, k_vf, k_pih, k_vfh = jax.random.split(key, 4)
    hidden = list(s.net_arch)
    log_std = jnp.full(action_size, 0.0 if s.init_log_std is None else s.init_log_std, jnp.float32)
    if s.shared_trunk:
        return {"trunk": _mlp_init(k_pi, [obs_size] + hidden),
                "pi_head": _dense(k_pih, hidden[-1], action_size, 0.01),
                "vf_head": _dense(k_vfh, hidden[-1], 1, 1.0), "log_std": log_std}
    return {"pi": _mlp_init(k_pi, [obs_size] + hidden), "pi_head": _dense(k_pih, hidden[-1], action_size, 0.01),
            "vf": _mlp_init(k_vf, [obs_size + privileged_size] + hidden), "vf_head": _dense(k_vfh, hidden[-1], 1, 1.0),
            "log_std": log_std}


ACTOR_PARAMS = ("pi", "trunk", "pi_head", "log_std")
"""The parameters :attr:`TrainOptions.critic_warmup_steps` holds still (with a shared trunk, the trunk too)."""


def _forward(layers, x, act):
    for layer in layers:
        x = act(x @ layer["w"] + layer["b"])
    return x


def apply(params: dict, obs, s: TrainOptions, privileged=None):
    """(action mean, value) for normalised observations; ``privileged`` (the batch's
    ``privileged`` entries) goes to the critic only (``--privileged-critic``)."""
    act = ACTIVATIONS[s.activation]
    if s.shared_trunk:
        h = _forward(params["trunk"], obs, act)
        h_pi = h_vf = h
    else:
        critic_in = obs if privileged is None else jnp.concatenate([obs, privileged], axis=-1)
        h_pi, h_vf = _forward(params["pi"], obs, act), _forward(params["vf"], critic_in, act)
    mean = _pi_head(params, h_pi)
    value = (h_vf @ params["vf_head"]["w"] + params["vf_head"]["b"])[..., 0]
    return mean, value


def _pi_head(params, h):
    return h @ params["pi_head"]["w"] + params["pi_head"]["b"]


def actor_mean(params: dict, obs, s: TrainOptions):
    """The actor's mean action for normalised observations (the critic is not evaluated)."""
    return _pi_head(params, _forward(params["trunk"] if s.shared_trunk else params["pi"], obs, ACTIVATIONS[s.activation]))


def smoothness_terms(params: dict, obs, mean, next_obs, continues, key, s: TrainOptions) -> dict:
    """CAPS (Mysore et al., ICRA 2021) on the actor's mean actions ``mean`` at ``obs``: temporal,
    |mean(next_obs) - mean|^2 averaged over the samples whose episode ``continues`` to next_obs;
    spatial, |mean(obs + noise) - mean|^2 with noise of std SMOOTH_SPATIAL_STD. Only the terms
    whose weight is on."""
    out = {}
    if s.smooth_temporal:
        gap = ((actor_mean(params, next_obs, s) - mean) ** 2).sum(-1)
        out["smooth_temporal"] = (gap * continues).sum() / jnp.maximum(continues.sum(), 1.0)
    if s.smooth_spatial:
        noisy = obs + SMOOTH_SPATIAL_STD * jax.random.normal(key, obs.shape)
        out["smooth_spatial"] = ((actor_mean(params, noisy, s) - mean) ** 2).sum(-1).mean()
    return out


def log_prob(mean, log_std, action):
    z = (action - mean) * jnp.exp(-log_std)
    return (-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def entropy(log_std):
    return (log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()


def to_policy(params: dict, obs_stats: RunningStats | None, s: TrainOptions, meta: dict) -> MLPPolicy:
    """The deterministic actor as a weights-only :class:`MLPPolicy` (weights as (out, in))."""
    layers = params["trunk"] if s.shared_trunk else params["pi"]
    layers = list(layers) + [params["pi_head"]]
    weights = [np.asarray(layer["w"], np.float64).T for layer in layers]
    biases = [np.asarray(layer["b"], np.float64) for layer in layers]
    mean = var = None
    if s.norm_obs and obs_stats is not None:
        mean, var = np.asarray(obs_stats.mean, np.float64), np.asarray(obs_stats.var, np.float64)
    return MLPPolicy(weights, biases, s.activation, mean, var, obs_clip=s.clip_obs, obs_epsilon=NORM_EPS, meta=meta)


# ------------------------------------------------------------------ the learner
class Runner(NamedTuple):
    """Everything that evolves during training: a checkpoint is exactly this pytree."""

    params: dict
    opt_state: Any
    obs_stats: RunningStats
    ret_stats: RunningStats  # running std of the discounted return (reward scaling)
    value_stats: RunningStats  # value-target standardiser (value_norm)
    discounted_return: jax.Array  # (N,)
    batch: Any  # the MJX BatchState
    key: jax.Array
    update: jax.Array  # updates done


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array  # in return units (de-standardised)
    reward: jax.Array  # scaled, with the truncation bootstrap added
    done: jax.Array
    privileged: jax.Array | None = None  # what the critic sees beyond obs (--privileged-critic)
    next_obs: jax.Array | None = None  # the observation after the step, normalised (--smooth-temporal)


def make_optimizer(s: TrainOptions):
    return optax.chain(optax.clip_by_global_norm(s.max_grad_norm),
                       optax.inject_hyperparams(optax.adam)(learning_rate=s.learning_rate, eps=1e-5))


def _lr(opt_state):
    return opt_state[1].hyperparams["learning_rate"]


def with_learning_rate(runner: "Runner", lr: float) -> "Runner":
    """``runner`` with Adam's learning rate set to ``lr`` (on the devices it lives on)."""
    old = _lr(runner.opt_state)
    new = jax.device_put(jnp.asarray(lr, old.dtype), getattr(old, "sharding", None))
    return runner._replace(opt_state=_with_lr(runner.opt_state, new))


def with_action_std_cap(runner: "Runner", cap: float) -> "Runner":
    """``runner`` with the actor's log std lowered to at most ``log(cap)`` (``--action-std-max``, ``--action-std-final``)."""
    params = dict(runner.params)
    params["log_std"] = jnp.minimum(params["log_std"], jnp.asarray(math.log(cap), params["log_std"].dtype))
    return runner._replace(params=params)


def _with_lr(opt_state, lr):
    inner = opt_state[1]
    return (opt_state[0], inner._replace(hyperparams=dict(inner.hyperparams, learning_rate=lr)))


class PPO:
    """PPO over one MJX batch: ``init(key) -> Runner``, ``rollout(runner)`` and
    ``update(runner, traj, last_value)``; :meth:`iteration` does both."""

    def __init__(self, env, settings: TrainOptions, step_fn, reset_fn, mesh=None):
        self.env, self.s = env, settings  # checked by check_settings (jax_learner.make_learner)
        self.step_fn, self.reset_fn = step_fn, reset_fn
        self.mesh = mesh
        self.obs_size, self.action_size = env.obs_size, env.action_size
        self.privileged_size = env.privileged_size if settings.privileged_critic else 0
        self.optimizer = make_optimizer(settings)

    # ---- values in and out of the critic's units
    def _value(self, runner_value_stats, v_raw):
        if not self.s.value_norm:
            return v_raw
        return v_raw * jnp.sqrt(runner_value_stats.var + NORM_EPS) + runner_value_stats.mean

    def _normalized(self, obs_stats: RunningStats, obs):
        """``obs`` as the networks see it: normalised by ``obs_stats`` with --norm-obs, else as is."""
        return obs_stats.normalize(obs, self.s.clip_obs) if self.s.norm_obs else obs

    def _shard(self, tree):
        """Shard leaves whose first axis is the env batch over the mesh; replicate the rest."""
        if self.mesh is None:
            return tree
        from jax.sharding import NamedSharding, PartitionSpec as P

        n = self.s.num_envs

        def put(x):
            spec = P("data") if (getattr(x, "ndim", 0) >= 1 and x.shape[0] == n) else P()
            return jax.device_put(x, NamedSharding(self.mesh, spec))

        return jax.tree.map(put, tree)

    def init(self, key) -> Runner:
        k_params, k_env, key = jax.random.split(key, 3)
        params = init_params(k_params, self.obs_size, self.action_size, self.s, self.privileged_size)
        batch = self.reset_fn(k_env, self.s.num_envs)
        runner = Runner(params, self.optimizer.init(params), RunningStats.create((self.obs_size,)),
                        RunningStats.create(), RunningStats.create(), jnp.zeros(self.s.num_envs, jnp.float32),
                        batch, key, jnp.asarray(0, jnp.int32))
        return self._shard(runner)

    def warm_start(self, runner: Runner, policy, log_std: float | None, obs_count: float) -> Runner:
        """``runner`` with the actor of an :class:`MLPPolicy` (its layers, then ``log_std``; with a
        shared trunk the trunk too) and its observation statistics, credited with ``obs_count``
        samples; the critic stays fresh. ValueError if the file's layers do not fit the actor's."""
        s, params = self.s, dict(runner.params)
        body = "trunk" if s.shared_trunk else "pi"
        layers = list(params[body]) + [params["pi_head"]]
        want = [tuple(layer["w"].shape[::-1]) for layer in layers]
        if [tuple(w.shape) for w in policy.weights] != want:
            raise ValueError(f"policy layers {[tuple(w.shape) for w in policy.weights]} do not fit the actor's {want}")
        new = [{"w": jnp.asarray(w.T, jnp.float32), "b": jnp.asarray(b, jnp.float32)}
               for w, b in zip(policy.weights, policy.biases)]
        params[body], params["pi_head"] = new[:-1], new[-1]
        if log_std is not None:
            params["log_std"] = jnp.full_like(params["log_std"], float(log_std))
        obs_stats = runner.obs_stats
        if s.norm_obs != (policy.obs_mean is not None):
            raise ValueError("the policy's observation statistics and the run's --norm-obs disagree")
        if policy.obs_mean is not None:
            obs_stats = RunningStats(jnp.asarray(policy.obs_mean, jnp.float32), jnp.asarray(policy.obs_var, jnp.float32),
                                     jnp.asarray(obs_count, jnp.float32))
        return self._shard(runner._replace(params=params, opt_state=self.optimizer.init(params), obs_stats=obs_stats))

    def rollout(self, runner: Runner):
        s = self.s

        def one_step(carry, _):
            r = carry
            obs = r.batch.env.obs
            obs_stats = r.obs_stats.update(obs) if s.norm_obs else r.obs_stats
            obs_n = self._normalized(obs_stats, obs)
            key, k_act = jax.random.split(r.key)
            priv = r.batch.privileged  # None unless --privileged-critic
            mean, v_raw = apply(r.params, obs_n, s, priv)
            action = mean + jnp.exp(r.params["log_std"]) * jax.random.normal(k_act, mean.shape)
            logp = log_prob(mean, r.params["log_std"], action)
            started_at_random = r.batch.env.random_start  # of the episode this step continues
            batch = self.step_fn(r.batch, jnp.clip(action, -1.0, 1.0))
            env = batch.env
            reward = env.reward
            done = env.terminated | env.truncated
            ret = r.discounted_return * s.gamma + reward
            ret_stats = r.ret_stats.update(ret) if s.norm_reward else r.ret_stats
            if s.norm_reward:
                reward = jnp.clip(reward / jnp.sqrt(ret_stats.var + NORM_EPS), -s.clip_obs, s.clip_obs)
            # time-limit bootstrap: a truncation (not a termination) continues in value
            term_n = self._normalized(obs_stats, batch.terminal_obs)
            v_term = self._value(r.value_stats, apply(r.params, term_n, s, batch.terminal_privileged)[1])
            reward = reward + s.gamma * jnp.where(env.truncated & ~env.terminated, v_term, 0.0)
            info = {"reward": env.reward, "done": done, "final_return": jnp.where(done, batch.final_return, 0.0),
                    "final_length": jnp.where(done, batch.final_length, 0),
                    **{f"reward_{k}": v for k, v in env.terms.items()},
                    "random_start": started_at_random,
                    **{k: env.metrics[k] for k in ("tracking_error", "speed", "completed")}}
            next_n = self._normalized(obs_stats, env.obs) if s.smooth_temporal else None
            t = Transition(obs_n, action, logp, self._value(r.value_stats, v_raw), reward, done, priv, next_n)
            r = r._replace(obs_stats=obs_stats, ret_stats=ret_stats, discounted_return=jnp.where(done, 0.0, ret),
                           batch=batch, key=key)
            return r, (t, info)

        runner, (traj, info) = jax.lax.scan(one_step, runner, None, length=s.n_steps)
        obs = runner.batch.env.obs
        obs_n = self._normalized(runner.obs_stats, obs)
        last_value = self._value(runner.value_stats, apply(runner.params, obs_n, s, runner.batch.privileged)[1])
        return runner, traj, last_value, rollout_metrics(info)

    def update(self, runner: Runner, traj: Transition, last_value):
        s = self.s
        adv, returns = gae(traj.reward, traj.value, traj.done, last_value, s.gamma, s.gae_lambda)
        value_stats = runner.value_stats.update(returns) if s.value_norm else runner.value_stats

        def to_critic(v):  # return units -> the critic's output units
            return (v - value_stats.mean) / jnp.sqrt(value_stats.var + NORM_EPS) if s.value_norm else v

        # (T, N, ...) -> (N * T, ...), env-major so each device keeps its envs' samples
        flat = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1).reshape((-1,) + x.shape[2:]),
                            (traj.obs, traj.action, traj.log_prob, to_critic(traj.value), adv, to_critic(returns),
                             traj.privileged, traj.next_obs,
                             1.0 - traj.done.astype(jnp.float32) if s.smooth_temporal else None))
        n_batch = s.num_envs * s.n_steps
        mb = n_batch // s.mini_batches

        def loss_fn(params, data, key):
            obs, action, old_logp, old_v, a, ret, priv, next_obs, continues = data
            mean, v = apply(params, obs, s, priv)
            logp = log_prob(mean, params["log_std"], action)
            a = (a - a.mean()) / (a.std() + 1e-8)
            log_ratio = logp - old_logp
            ratio = jnp.exp(log_ratio)
            pg = -clipped_surrogate(ratio, a, s.clip_range).mean()
            if s.clip_range_vf:
                v = old_v + jnp.clip(v - old_v, -s.clip_range_vf, s.clip_range_vf)
            vf = ((ret - v) ** 2).mean()
            ent = entropy(params["log_std"])
            smooth = smoothness_terms(params, obs, mean, next_obs, continues, key, s)
            loss = pg + s.vf_coef * vf - s.ent_coef * ent + sum(getattr(s, k) * v for k, v in smooth.items())
            kl = ((ratio - 1) - log_ratio).mean()
            clip_frac = (jnp.abs(ratio - 1) > s.clip_range).mean()
            return loss, {"policy_loss": pg, "value_loss": vf, "entropy": ent, "approx_kl": kl, "clip_fraction": clip_frac,
                          **smooth}

        grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

        def minibatch_step(carry, xs):
            params, opt_state, stopped = carry
            idx, key = xs
            data = jax.tree.map(lambda x: x[idx], flat)
            (loss, aux), grads = grad_fn(params, data, key)
            if s.critic_warmup_steps:  # the actor holds still while the critic fits (zero gradients leave Adam's step 0)
                frozen = runner.update * n_batch < s.critic_warmup_steps
                grads = {k: jax.tree.map(lambda g: jnp.where(frozen, 0.0, g), v) if k in ACTOR_PARAMS else v
                         for k, v in grads.items()}
            updates, new_opt = self.optimizer.update(grads, opt_state, params)
            new_params = optax.apply_updates(params, updates)
            keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(stopped, b, a), new, old)  # noqa: E731
            params, opt_state = keep(new_params, params), keep(new_opt, opt_state)
            if s.target_kl is not None:  # SB3's early stop of the epochs
                stopped = stopped | (aux["approx_kl"] > 1.5 * s.target_kl)
            return (params, opt_state, stopped), dict(aux, loss=loss)

        def epoch(carry, key):
            params, opt_state, stopped = carry
            perm = jax.random.permutation(key, n_batch).reshape(s.mini_batches, mb)
            noise_keys = jax.random.split(jax.random.fold_in(key, 1), s.mini_batches)  # --smooth-spatial's
            (params, opt_state, stopped), aux = jax.lax.scan(minibatch_step, (params, opt_state, stopped),
                                                             (perm, noise_keys))
            if s.lr_schedule == "kl_adaptive":  # skrl: after every epoch, from its mean KL
                kl, lr = aux["approx_kl"].mean(), _lr(opt_state)
                lr = jnp.where(kl > KL_FACTOR * s.kl_threshold, jnp.maximum(lr / LR_FACTOR, MIN_LR),
                               jnp.where(kl < s.kl_threshold / KL_FACTOR, jnp.minimum(lr * LR_FACTOR, MAX_LR), lr))
                opt_state = _with_lr(opt_state, lr)
            return (params, opt_state, stopped), aux

        key, k_epochs = jax.random.split(runner.key)
        (params, opt_state, _), aux = jax.lax.scan(
            epoch, (runner.params, runner.opt_state, jnp.asarray(False)), jax.random.split(k_epochs, s.n_epochs))
        metrics = {k: v.mean() for k, v in aux.items()}
        metrics["learning_rate"] = _lr(opt_state)
        metrics["explained_variance"] = explained_variance(traj.value, returns)
        metrics["std"] = jnp.exp(params["log_std"]).mean()
        runner = runner._replace(params=params, opt_state=opt_state, value_stats=value_stats, key=key,
                                 update=runner.update + 1)
        return runner, metrics

    def iteration(self, runner: Runner):
        runner, traj, last_value, roll = self.rollout(runner)
        runner, upd = self.update(runner, traj, last_value)
        return runner, {**roll, **upd}


def clipped_surrogate(ratio, advantage, clip: float):
    """PPO's per-sample objective min(r A, clip(r, 1 - c, 1 + c) A): flat (no gradient) once the
    ratio has moved past the clip in the advantage's direction."""
    return jnp.minimum(ratio * advantage, jnp.clip(ratio, 1 - clip, 1 + clip) * advantage)


def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """Generalised advantage estimates and returns over (T, N) arrays (SB3's recursion: ``done``
    at t means the episode ended with step t, so step t + 1 belongs to a new one)."""

    def back(carry, x):
        adv_next, v_next = carry
        r, v, d = x
        nonterminal = 1.0 - d.astype(jnp.float32)
        delta = r + gamma * v_next * nonterminal - v
        adv = delta + gamma * lam * nonterminal * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


def explained_variance(pred, target):
    var = target.var()
    return jnp.where(var > 0, 1.0 - (target - pred).var() / var, jnp.nan)


def rollout_metrics(info: dict) -> dict:
    """Batch means over a rollout; episode statistics over the episodes that ended in it. The
    completion share counts only the episodes that started at point 0 (``random_start`` off for
    them): one started at a random point has less of the path to fly, and would inflate it."""
    n_done = info["done"].sum()
    skip = ("done", "final_return", "final_length", "completed", "random_start")
    out = {k: v.mean() for k, v in info.items() if k not in skip}
    out["episodes"] = n_done
    out["episode_return"] = jnp.where(n_done > 0, info["final_return"].sum() / jnp.maximum(n_done, 1), jnp.nan)
    out["episode_length"] = jnp.where(n_done > 0, info["final_length"].sum() / jnp.maximum(n_done, 1), jnp.nan)
    from_start = info["done"] & ~info.get("random_start", jnp.zeros_like(info["done"]))
    n_from_start = from_start.sum()
    out["completed_fraction"] = jnp.where(n_from_start > 0,
                                          (info["completed"] & from_start).sum() / jnp.maximum(n_from_start, 1), jnp.nan)
    return out

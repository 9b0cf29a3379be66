"""Stable-Baselines3 callbacks and the env-step timer of the SB3 learner (agents/sb3_learner.py).

- :class:`StepTimer`: a VecEnv wrapper summing the time spent inside ``env.step``;
- :class:`KLAdaptiveLR`: skrl's KL-adaptive learning rate (:func:`kl_adaptive_lr`);
- :class:`CriticWarmup`: the actor frozen for the first N env steps;
- :class:`TrainingMonitor`: timing, per-term reward logging, checkpoints, time budget, clean stops.

State that the callbacks share lives on them or on the :class:`~quad_envs.agents.sb3_learner.Session`,
never on the SB3 model.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import VecEnvWrapper

from quad_envs.agents.options import PROG

# KL-adaptive learning rate (skrl's KLAdaptiveLR defaults).
KL_FACTOR, LR_FACTOR, MIN_LR, MAX_LR = 2.0, 1.5, 1e-6, 1e-2
TRACKED_INFO_KEYS = ("tracking_error", "distance_to_target", "speed", "captured")


class StepTimer(VecEnvWrapper):
    """Sums the time inside ``venv``'s step (async + wait); the first step (JIT on mjx) apart."""

    def __init__(self, venv):
        super().__init__(venv)
        self.step_s = 0.0  # all steps but the first
        self.first_step_s: float | None = None
        self.n_steps = 0
        self._t0 = 0.0

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions):
        self._t0 = time.perf_counter()
        self.venv.step_async(actions)

    def step_wait(self):
        out = self.venv.step_wait()
        dt = time.perf_counter() - self._t0
        if self.first_step_s is None:
            self.first_step_s = dt
        else:
            self.step_s += dt
        self.n_steps += 1
        return out


def kl_adaptive_lr(lr: float, kl: float, threshold: float) -> float:
    """skrl's KLAdaptiveLR step: divide by 1.5 above 2x the threshold, multiply below half."""
    if kl > threshold * KL_FACTOR:
        lr = max(lr / LR_FACTOR, MIN_LR)
    elif kl < threshold / KL_FACTOR:
        lr = min(lr * LR_FACTOR, MAX_LR)
    return lr


def set_learning_rate(model, lr: float) -> None:
    """SB3 sets the optimiser's lr from ``model.lr_schedule`` at the start of each ``train()``, so
    a new rate is installed as a constant schedule (and as ``model.learning_rate``, which
    ``PPO.load`` rebuilds the schedule from)."""
    model.learning_rate = float(lr)
    model.lr_schedule = ConstantSchedule(float(lr))


def actor_parameters(model) -> list:
    """The parameters of SB3 PPO's actor: its MLP, the action layer and the log std."""
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


def actor_frozen(model) -> bool:
    return not any(p.requires_grad for p in actor_parameters(model))


def set_actor_frozen(model, frozen: bool) -> None:
    """Freeze (no gradients, so Adam leaves them alone) or thaw the actor's parameters."""
    for p in actor_parameters(model):
        p.requires_grad_(not frozen)
        if frozen:
            p.grad = None


class KLAdaptiveLR(BaseCallback):
    """After each PPO update, adapt the learning rate to that update's mean approx_kl."""

    def __init__(self, threshold: float):
        super().__init__()
        self.threshold = float(threshold)
        self.lr: float | None = None
        self._seen_updates: int | None = None

    def _on_training_start(self) -> None:
        self.lr = float(self.model.lr_schedule(1.0))
        self._seen_updates = self.model._n_updates

    def _on_rollout_start(self) -> None:
        if self.model._n_updates == self._seen_updates:
            return  # no update since the last look
        self._seen_updates = self.model._n_updates
        if actor_frozen(self.model):
            return  # a critic-warmup update: the policy did not move, its KL says nothing
        kl = self.model.logger.name_to_value.get("train/approx_kl")
        if kl is None or not math.isfinite(float(kl)):
            return
        self.lr = kl_adaptive_lr(self.lr, float(kl), self.threshold)
        set_learning_rate(self.model, self.lr)

    def _on_step(self) -> bool:
        return True


class LinearLR(BaseCallback):
    """Before each PPO update, the ``linear`` schedule's rate (:meth:`TrainOptions.learning_rate_at`)."""

    def __init__(self, opts, clock=None):
        """``clock()``: the schedule's seconds (a session's :meth:`schedule_clock`; default: since now)."""
        super().__init__()
        self.opts = opts
        t_start = time.perf_counter()
        self.clock = clock or (lambda: time.perf_counter() - t_start)

    def _on_rollout_end(self) -> None:
        set_learning_rate(self.model, self.opts.learning_rate_at(self.model.num_timesteps, self.clock()))

    def _on_step(self) -> bool:
        return True


class CriticWarmup(BaseCallback):
    """Keep the actor frozen for the PPO updates that follow rollouts ending at or before
    ``steps`` env steps in all; only the value network learns from them."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = int(steps)

    def _on_training_start(self) -> None:
        if self.model.num_timesteps < self.steps:
            set_actor_frozen(self.model, True)

    def _on_rollout_end(self) -> None:  # before the update that learns from this rollout
        frozen = self.model.num_timesteps <= self.steps
        if frozen != actor_frozen(self.model):
            set_actor_frozen(self.model, frozen)
            if not frozen:
                print(f"[{PROG}] critic warm-up over at {self.model.num_timesteps:,} steps: the actor learns "
                      "from now on", flush=True)

    def _on_training_end(self) -> None:
        set_actor_frozen(self.model, False)  # a saved model has a trainable actor

    def _on_step(self) -> bool:
        return True


class TrainingMonitor(BaseCallback):
    """Timing, per-term reward logging, checkpoints, time budget and clean stops of a session
    (:class:`quad_envs.agents.sb3_learner.Session`)."""

    def __init__(self, session):
        super().__init__()
        self.s = session
        self.rollout_s = 0.0
        self.train_s = 0.0
        self.checkpoint_s = 0.0
        self.stop_reason: str | None = None
        self.last: dict[str, float] = {}
        self._phase: str | None = None
        self._t_phase = 0.0
        self._steps_in_rollout = 0
        self._reset_stats()

    def _reset_stats(self) -> None:
        self._sums: dict[str, float] = {}
        self._count = 0
        self._episodes = 0
        self._timeouts = 0
        self._completed = 0
        self._with_completed = 0
        self._reward_sum = 0.0

    # ---- SB3 hooks
    def _on_training_start(self) -> None:
        self._phase = None

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self._phase == "train":
            self.train_s += now - self._t_phase
        steps = self.model.num_timesteps
        if steps >= self.s.next_checkpoint:
            t0 = time.perf_counter()
            self.s.checkpoint(self.model, final=False)
            self.checkpoint_s += time.perf_counter() - t0
        budget = self.s.opts.time_budget
        if (self.stop_reason is None and budget and steps > self.s.start_steps
                and time.perf_counter() - self.s.t_invocation >= budget):
            self.stop_reason = "time_budget"
        self._steps_in_rollout = 0
        self._phase, self._t_phase = "rollout", time.perf_counter()

    def _on_step(self) -> bool:
        self._steps_in_rollout += 1
        if self.stop_reason is None and self.s.signal_received is not None:
            self.stop_reason = f"signal {self.s.signal_received}"
        if self.stop_reason is not None:
            # Drop the unfinished rollout from the count: it is never trained on.
            self.model.num_timesteps -= self._steps_in_rollout * self.training_env.num_envs
            return False
        self._accumulate()
        return True

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._t_phase
        self._record()
        self.s.report_progress(self.model, self.last)
        self._phase, self._t_phase = "train", time.perf_counter()

    def _on_training_end(self) -> None:
        now = time.perf_counter()
        if self._phase == "train":
            self.train_s += now - self._t_phase
        elif self._phase == "rollout":
            self.rollout_s += now - self._t_phase
        self._phase = None

    # ---- metrics
    def _accumulate(self) -> None:
        infos = self.locals.get("infos") or []
        dones = self.locals.get("dones")
        metrics: dict[str, Any] | None = getattr(self.s.base_env, "last_metrics", None)
        sums = self._sums
        if metrics:  # mjx: one dict of batch means per step
            for k, v in metrics.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            self._count += 1
        else:  # cpu: one info dict per env
            for info in infos:
                for k, v in info.items():
                    if k.startswith("reward_") or k in TRACKED_INFO_KEYS:
                        sums[k] = sums.get(k, 0.0) + float(v)
            self._count += len(infos)
        raw = self.training_env.get_original_reward() if hasattr(self.training_env, "get_original_reward") else None
        if raw is not None:
            self._reward_sum += float(np.mean(raw)) * (1 if metrics else len(infos))
        if dones is not None and np.any(dones):
            for i in np.flatnonzero(dones):
                info = infos[i] if i < len(infos) else {}
                self._episodes += 1
                self._timeouts += bool(info.get("TimeLimit.truncated", False))
                if "completed" in info and not info.get("random_start", False):  # from point 0 only
                    self._with_completed += 1
                    self._completed += bool(info["completed"])

    def _record(self) -> None:
        if self._count:
            for k, v in sorted(self._sums.items()):
                self.logger.record(f"quadtrack/{k}", v / self._count)
            self.logger.record("quadtrack/reward", self._reward_sum / self._count)
        self.logger.record("quadtrack/episodes", self._episodes)
        if self._episodes:
            self.logger.record("quadtrack/timeout_rate", self._timeouts / self._episodes)
        if self._with_completed:
            self.logger.record("quadtrack/completion_rate", self._completed / self._with_completed)
        self.last = {k: v / max(self._count, 1) for k, v in self._sums.items()}
        self.last["reward"] = self._reward_sum / max(self._count, 1)
        self._reset_stats()


__all__ = ["CriticWarmup", "KLAdaptiveLR", "StepTimer", "TrainingMonitor", "actor_frozen", "actor_parameters",
           "kl_adaptive_lr", "set_actor_frozen", "set_learning_rate"]

"""The schedules a run follows (the linear learning rate, the action-std cap, the DR curriculum),
as methods of :class:`quad_envs.agents.options.TrainOptions`: one implementation for both learners.

Each reads the share of the run done, by env steps or by the time budget, whichever is further on;
the time side reads the schedule clock, which goes on from a resumed checkpoint's share.
"""

from __future__ import annotations

import math


class TrainingSchedules:
    """Mixed into ``TrainOptions``: reads its fields ``total_steps``, ``time_budget``, ``learning_rate``,
    ``lr_decay_start``, ``lr_final``, ``action_std_final``, ``action_std_max``, ``init_log_std`` and ``dr_curriculum_span``."""

    def learning_rate_at(self, env_steps: int, elapsed_s: float) -> float:
        """The ``linear`` schedule's rate after ``env_steps`` in all and ``elapsed_s`` on the
        :meth:`schedule_clock`: ``learning_rate`` until the share ``lr_decay_start`` of the run is done
        (by steps or by the time budget, whichever is further on), then linearly down to
        ``lr_final * learning_rate`` at its end."""
        decayed = self._ramp(env_steps, elapsed_s, self.lr_decay_start, 1.0)
        return self.learning_rate * (1.0 - (1.0 - self.lr_final) * decayed)

    def action_std_cap_at(self, env_steps: int, elapsed_s: float) -> float | None:
        """The cap on the action std: ``action_std_max`` and ``action_std_final``'s, the lower of the two.
        ``action_std_final``'s is the initial std until the share ``lr_decay_start`` of the run, then
        log-linear to ``action_std_final`` at its end. None without either."""
        caps = [] if self.action_std_max is None else [self.action_std_max]
        if self.action_std_final is not None:
            start = 0.0 if self.init_log_std is None else self.init_log_std
            done = self._ramp(env_steps, elapsed_s, self.lr_decay_start, 1.0)
            caps.append(math.exp(start + (math.log(self.action_std_final) - start) * done))
        return min(caps) if caps else None

    def progress(self, env_steps: int, elapsed_s: float) -> float:
        """The share of the run done: of --total-steps, or of --time-budget when further on."""
        done = env_steps / self.total_steps
        if self.time_budget is not None:
            done = max(done, elapsed_s / self.time_budget)
        return done

    def schedule_clock(self, elapsed_s: float, resumed_share: float = 0.0) -> float:
        """The seconds the schedules read after ``elapsed_s`` of this invocation of a run resumed where
        ``resumed_share`` of the time budget was done (:func:`quad_envs.agents.run_folder.resumed_time_share`):
        the rest of the schedule spread over this invocation's budget, so the rate goes on from there."""
        if self.time_budget is None:
            return elapsed_s
        return resumed_share * self.time_budget + (1.0 - resumed_share) * elapsed_s

    def time_share(self, clock_s: float, resumed_share: float = 0.0) -> float:
        """The time budget's share done at schedule clock ``clock_s``, which checkpoints keep."""
        return resumed_share if self.time_budget is None else min(1.0, clock_s / self.time_budget)

    def dr_level_at(self, env_steps: int, elapsed_s: float) -> float:
        """The DR curriculum's level (0: --domain-randomization's ranges, 1: --dr-curriculum's)."""
        return self._ramp(env_steps, elapsed_s, *self.dr_curriculum_span)

    def _ramp(self, env_steps: int, elapsed_s: float, start: float, end: float) -> float:
        """0 until the share ``start`` of the run, then linear to 1 at ``end``."""
        return min(1.0, max(0.0, (self.progress(env_steps, elapsed_s) - start) / (end - start)))

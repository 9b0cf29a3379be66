"""What ``quadtrack-train`` prints while it trains, the same for both learners: one start line,
a tqdm bar on a terminal or a progress line every :data:`PROGRESS_EVERY_S` seconds otherwise,
and a summary that says where the policy is and how to evaluate it."""

from __future__ import annotations

import math
import shlex
import sys
import time
from pathlib import Path

from quad_envs.agents.options import PROG

PROGRESS_EVERY_S = 30.0
"""Seconds between progress lines when stdout is not a terminal (or the bar is off)."""


def _say(text: str) -> None:
    print(f"[{PROG}] {text}", flush=True)


def _finite(x) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class ConsoleReport:
    """The console output of one training invocation. ``progress_bar`` None: a bar when stdout
    is a terminal."""

    def __init__(self, out: Path, learner: str, device: str, start_steps: int, total_steps: int,
                 time_budget: float | None, progress_bar: bool | None, resume: bool = False, detail: str = ""):
        self.out, self.learner, self.device, self.detail = Path(out), learner, device, detail
        self.start_steps, self.total_steps, self.time_budget = int(start_steps), int(total_steps), time_budget
        self.resume = resume
        self.steps = self.start_steps
        self.t0 = self._last_line = time.perf_counter()
        self.bar = None
        want_bar = sys.stdout.isatty() if progress_bar is None else bool(progress_bar)
        if want_bar:
            try:
                from tqdm import tqdm
            except ImportError:
                print(f"{PROG}: warning: the progress bar needs tqdm; continuing without", file=sys.stderr)
            else:
                self.bar = tqdm(total=self.total_steps, initial=min(self.start_steps, self.total_steps),
                                unit="step", unit_scale=True, dynamic_ncols=True)

    def start(self) -> None:
        budget = f"{self.start_steps:,} -> {self.total_steps:,} env steps"
        if self.time_budget:
            budget += f" or {self.time_budget:g} s"
        detail = f", {self.detail}" if self.detail else ""
        line = (f"{'resuming' if self.resume else 'training'} in {self.out} | learner {self.learner}{detail} | "
                f"device {self.device} | budget {budget}")
        if self.bar is not None:
            self.bar.write(f"[{PROG}] {line}")
        else:
            _say(line)

    def update(self, steps: int, episode_return=None, tracking_error=None) -> None:
        """Progress to ``steps`` env steps in all, with the latest mean episode return and tracking
        error (m) when known."""
        steps = int(steps)
        ret, err = _finite(episode_return), _finite(tracking_error)
        if self.bar is not None:
            self.bar.update(max(0, min(steps, self.total_steps) - self.bar.n))
            post = {}
            if ret is not None:
                post["return"] = f"{ret:.1f}"
            if err is not None:
                post["err"] = f"{100 * err:.1f}cm"
            if post:
                self.bar.set_postfix(post, refresh=False)
        self.steps = steps
        if self.bar is None and time.perf_counter() - self._last_line >= PROGRESS_EVERY_S:
            self._last_line = time.perf_counter()
            elapsed = time.perf_counter() - self.t0
            parts = [f"{steps:,}/{self.total_steps:,} env steps",
                     f"{(steps - self.start_steps) / max(elapsed, 1e-9):,.0f} steps/s"]
            if ret is not None:
                parts.append(f"return {ret:.1f}")
            if err is not None:
                parts.append(f"tracking error {100 * err:.1f} cm")
            parts.append(f"{elapsed:,.0f} s elapsed")
            _say(" | ".join(parts))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def finish(self, status: str, steps: int, wall_s: float, policy: Path | None) -> None:
        """The summary: how it ended, env steps, this invocation's wall-clock ``wall_s``, the policy
        and the command that evaluates it."""
        self.close()
        wall = float(wall_s)
        trained = int(steps) - self.start_steps
        _say(f"{status}: {int(steps):,} env steps in all ({trained:,} in this invocation) in {wall:,.1f} s "
             f"wall-clock ({trained / max(wall, 1e-9):,.0f} steps/s)")
        if policy is not None:
            _say(f"policy: {policy}")
            _say(f"evaluate it: quadtrack-bench --policy {shlex.quote(str(policy))}")


__all__ = ["ConsoleReport", "PROGRESS_EVERY_S"]

"""Domain-randomisation ranges of the QuadTrack task (:class:`DRConfig`, the ``"train"`` and
``"eval"`` presets, and a preset with fields changed as a text); the physics that uses them is
:mod:`quad_envs.task.randomization`. Re-exported by :mod:`quad_envs.task.config`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

MIN_SCALE = 1e-3
"""Smallest mass, inertia and thrust scale (a scale of 0 divides by zero in the physics)."""
MAX_ACTION_DELAY = 100
"""Largest action delay, in policy steps (1 s at the 100 Hz policy rate): the queue is allocated
per env (N x delay x 4 numbers in the MJX batch); a real link delays by a few steps."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _range(name, value, lo_bound=0.0):
    if isinstance(value, (str, bytes)) or np.ndim(value) != 1 or len(value) != 2 or not all(map(_is_number, value)):
        raise ValueError(f"domain randomisation {name} must be a (lo, hi) pair of numbers, got {value!r}")
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"domain randomisation {name} must be finite, got {value}")
    if lo > hi:
        raise ValueError(f"domain randomisation {name} range is inverted: ({lo}, {hi})")
    if lo < lo_bound:
        raise ValueError(f"domain randomisation {name} must be >= {lo_bound}, got {value}")


@dataclass(frozen=True)
class DRConfig:
    """Ranges (lo, hi) drawn uniformly once per episode; the defaults are nominal (no effect)."""

    mass_scale: tuple[float, float] = (1.0, 1.0)
    inertia_scale: tuple[float, float] = (1.0, 1.0)
    thrust_scale: tuple[float, float] = (1.0, 1.0)
    """Scale on the thrust every rotor delivers (so on the 0.15 N maximum)."""
    drag_scale: tuple[float, float] = (1.0, 1.0)
    motor_tau: tuple[float, float] = (0.0, 0.0)
    """First-order motor time constant (s); 0 is the instant rotor of the reference."""
    action_delay: tuple[int, int] = (0, 0)
    """Policy steps between an action and its effect (integers)."""
    obs_noise_pos: float = 0.0
    obs_noise_vel: float = 0.0
    obs_noise_att: float = 0.0
    obs_noise_rate: float = 0.0
    """Std of Gaussian noise on the observed position (m), velocity (m/s), quaternion entries
    and body rates (rad/s), drawn at every step."""
    wind_force: tuple[float, float] = (0.0, 0.0)
    """Magnitude (N) of a constant external force of random direction."""
    push_force: tuple[float, float] = (0.0, 0.0)
    """Magnitude (N) of a push of random direction at a random step."""
    push_steps: int = 20
    """Duration of the push (policy steps)."""
    push_window: tuple[int, int] = (100, 800)
    """Policy steps between which the push starts."""

    def __post_init__(self):
        for name in ("mass_scale", "inertia_scale", "thrust_scale"):
            _range(name, getattr(self, name), MIN_SCALE)
        for name in ("drag_scale", "motor_tau", "action_delay", "wind_force", "push_force", "push_window"):
            _range(name, getattr(self, name))
        for name in ("obs_noise_pos", "obs_noise_vel", "obs_noise_att", "obs_noise_rate", "push_steps"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"domain randomisation {name} must be >= 0, got {getattr(self, name)}")
        if any(int(v) != v for v in self.action_delay):
            raise ValueError(f"domain randomisation action_delay must be whole steps, got {self.action_delay}")
        if self.action_delay[1] > MAX_ACTION_DELAY:
            raise ValueError(f"domain randomisation action_delay must be at most {MAX_ACTION_DELAY} policy steps "
                             f"(1 s), got {self.action_delay}")

    def check_episode(self, max_steps: int) -> None:
        """Refuse a draw that cannot act within an episode of ``max_steps`` policy steps: a delay
        of max_steps or more (no action would ever act), or a push window reaching beyond the
        episode (a push drawn there never happens). The env applies it to a DRConfig given as
        such; the presets' push window (100-800) is kept for shorter episodes, which see no push
        when the drawn start lies beyond them (``info["dr_push_start"]``)."""
        if self.action_delay[1] >= max_steps:
            raise ValueError(f"domain randomisation action_delay {self.action_delay} must stay below max_steps = "
                             f"{max_steps}: no action would ever act")
        if self.push_force[1] > 0 and self.push_window[1] > max_steps:
            raise ValueError(f"domain randomisation push_window {self.push_window} reaches beyond the episode "
                             f"(max_steps = {max_steps}): a push drawn there never happens")

    def is_nominal(self) -> bool:
        return self == DRConfig(push_steps=self.push_steps, push_window=self.push_window)

    @property
    def max_delay(self) -> int:
        return int(self.action_delay[1])


DR_PRESETS = {
    # What a universal policy trains on: moderate spread around the Crazyflie.
    "train": DRConfig(mass_scale=(0.9, 1.1), inertia_scale=(0.9, 1.1), thrust_scale=(0.95, 1.05),
                      drag_scale=(0.5, 2.0), motor_tau=(0.0, 0.02), action_delay=(0, 1),
                      obs_noise_pos=0.002, obs_noise_vel=0.01, obs_noise_att=0.005, obs_noise_rate=0.02,
                      wind_force=(0.0, 0.03), push_force=(0.0, 0.1)),
    # Wider on purpose: robustness beyond what was trained.
    "eval": DRConfig(mass_scale=(0.8, 1.2), inertia_scale=(0.8, 1.2), thrust_scale=(0.9, 1.1),
                     drag_scale=(0.0, 3.0), motor_tau=(0.0, 0.03), action_delay=(0, 2),
                     obs_noise_pos=0.005, obs_noise_vel=0.02, obs_noise_att=0.01, obs_noise_rate=0.05,
                     wind_force=(0.0, 0.06), push_force=(0.0, 0.3)),
}


def dr_from_spec(text: str) -> DRConfig:
    """A range set from ``NAME[,FIELD=LO:HI|FIELD=V,...]``: the preset ``NAME`` of
    :data:`DR_PRESETS` with the :class:`DRConfig` fields given replaced, e.g.
    ``train,wind_force=0:0.06`` (ranges as LO:HI, the noise stds and push_steps as one number).
    ValueError naming the item at fault."""
    name, *items = [t.strip() for t in text.split(",")]
    if name not in DR_PRESETS:
        raise ValueError(f"domain_randomization must be None, {sorted(DR_PRESETS)} (optionally followed by "
                         f",FIELD=LO:HI items) or a DRConfig, got {text!r}")
    kinds = {f.name: f.type for f in dataclasses.fields(DRConfig)}
    changes = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in kinds:
            raise ValueError(f"domain randomisation {text!r}: {item!r} is not FIELD=VALUE with FIELD one of "
                             f"{', '.join(kinds)}")
        whole = key in ("action_delay", "push_window", "push_steps")
        try:
            numbers = [int(v) if whole else float(v) for v in value.split(":")]
        except ValueError:
            numbers = []
        ranged = kinds[key].startswith("tuple")
        if len(numbers) != (2 if ranged else 1):
            need = ("LO:HI" if ranged else "one number") + (" (whole steps)" if whole else "")
            raise ValueError(f"domain randomisation {text!r}: {item!r} needs {need}")
        changes[key] = tuple(numbers) if ranged else numbers[0]
    return dataclasses.replace(DR_PRESETS[name], **changes)


def resolve_dr(value) -> DRConfig | None:
    """None, "train", "eval", a spec of :func:`dr_from_spec` or a DRConfig -> a DRConfig (None when
    off or nominal)."""
    if value is None:
        return None
    if isinstance(value, str):
        value = dr_from_spec(value)
    if not isinstance(value, DRConfig):
        raise ValueError(f"domain_randomization must be None, {sorted(DR_PRESETS)} or a DRConfig, got {value!r}")
    return None if value.is_nominal() else value

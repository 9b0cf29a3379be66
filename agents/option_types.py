"""The parse-time checks of quadtrack-train's options: argparse types that turn a command-line
text into an option's value or refuse it in one line (``quadtrack-train --help`` shows which
option takes which, :mod:`quad_envs.agents.options`)."""

from __future__ import annotations

import argparse
import math

from quad_envs._cli import comma_items
from quad_envs.task.randomization import DR_PRESETS


def _number_type(cast, accept, expected: str, must: str):
    """An argparse type: parse with ``cast`` ("_" allowed in integers), then require ``accept``."""

    def parse(text: str):
        try:
            value = cast(text.replace("_", "")) if cast is int else cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"must be {must}, got {value if cast is int else text}")
        return value

    return parse


positive_int = _number_type(int, lambda v: v >= 1, "a positive integer", "a positive integer")
nonneg_int = _number_type(int, lambda v: v >= 0, "an integer >= 0", "an integer >= 0")
positive_float = _number_type(float, lambda v: v > 0 and math.isfinite(v), "a positive number",
                              "a positive finite number")
finite_float = _number_type(float, math.isfinite, "a number", "a finite number")
nonneg_float = _number_type(float, lambda v: v >= 0 and math.isfinite(v), "a number >= 0",
                            "a finite number >= 0")


probability = _number_type(float, lambda v: 0.0 <= v <= 1.0, "a number", "a number in [0, 1]")
share_before_end = _number_type(float, lambda v: 0.0 <= v < 1.0, "a number", "a number in [0, 1)")


def dr_ranges(text: str) -> str | None:
    """--domain-randomization: a range set's name (``DR_PRESETS``), optionally with fields changed
    (``train,wind_force=0:0.06``: :func:`quad_envs.task.config.dr_from_spec`), or ``off`` (None)."""
    from quad_envs.task.config import dr_from_spec

    if text == "off":
        return None
    if text.split(",")[0].strip() not in DR_PRESETS:
        raise argparse.ArgumentTypeError(f"must be {', '.join(DR_PRESETS)} or off, got {text!r}")
    try:
        dr_from_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def vehicle_spec(text: str) -> str:
    """--vehicle: a built-in vehicle name or the path of an MJCF that passes the convention check."""
    from quad_envs.task.model import load_model

    try:
        load_model(vehicle=text)
    except ValueError as exc:  # VehicleModelError: one line naming the file and the fault
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def unit_float(text: str) -> float:
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def comma_list(text: str) -> list[str]:
    """The items of a comma-separated option (:func:`quad_envs._cli.comma_items`: an empty item is
    refused)."""
    try:
        return comma_items(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def run_span(text: str) -> tuple[float, float]:
    """START,END: shares of a run, 0 <= START < END <= 1."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 2 or not 0.0 <= values[0] < values[1] <= 1.0:
        raise argparse.ArgumentTypeError(f"must be START,END shares of the run with 0 <= START < END <= 1, got {text!r}")
    return values


def speed_range_text(text: str) -> tuple[float, float]:
    """LO,HI in m/s, 0 < LO <= HI (one number: a single speed)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI speeds in m/s, got {text!r}") from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or not all(math.isfinite(v) and v > 0 for v in values) or values[0] > values[1]:
        raise argparse.ArgumentTypeError(f"must be LO,HI with 0 < LO <= HI (m/s), got {text!r}")
    return values


def layer_sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in comma_items(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated layer widths like 128,256,128, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"layer widths must be positive integers, got {text!r}")
    return sizes


def reward_scales(text: str) -> tuple[tuple[str, float], ...]:
    """``TERM=W,...`` as ((term, weight), ...)."""
    out = []
    for item in comma_list(text):
        name, sep, value = item.partition("=")
        try:
            weight = float(value)
        except ValueError:
            weight = math.nan
        if not sep or not name.strip() or not math.isfinite(weight):
            raise argparse.ArgumentTypeError(f"expected TERM=WEIGHT items like proximity=0,crash=-50, got {item!r}")
        out.append((name.strip(), weight))
    if not out:
        raise argparse.ArgumentTypeError("expected at least one TERM=WEIGHT")
    return tuple(out)


def trajectory_spec(text: str) -> str | list[str]:
    """A ``--trajectories`` text as :func:`quad_envs.dataset.resolve_trajectories` takes it."""
    return comma_items(text) if "," in text else text


__all__ = ["comma_list", "dr_ranges", "finite_float", "layer_sizes", "nonneg_float", "nonneg_int", "positive_float",
           "positive_int", "probability", "reward_scales", "run_span", "speed_range_text", "trajectory_spec", "unit_float",
           "vehicle_spec"]

"""The array namespace of Python floats, bools and ints: one env on the CPU.

It offers the few calls the task functions make (``where``, ``minimum``, ``sqrt``, ...) on
plain numbers; see :mod:`quad_envs.task.xp`. A module, not an object: the interpreter looks up
a module's functions fastest. ``stack`` gives a list. Conditional expressions are about 3x
faster than the builtins min() and max() on two floats.

Unlike numpy, ``minimum``, ``maximum`` and ``clip`` need not propagate NaN. The task applies
them to sanitised actions and to states checked finite (a non-finite physics state ends the
episode with its outputs zeroed), where the two agree.
"""

from __future__ import annotations

import bisect
import math
import operator

sqrt = math.sqrt
exp = math.exp
isfinite = math.isfinite
logical_not = operator.not_
int32 = int


def where(cond, a, b):
    return a if cond else b


def minimum(a, b):
    return a if a < b else b


def maximum(a, b):
    return a if a > b else b


def clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


def stack(values, axis=-1):
    return values if type(values) is list else list(values)


def asarray(value, dtype=None):
    return dtype(value) if dtype is not None else value


def searchsorted(a, v, side="left"):
    return bisect.bisect_right(a, v) if side == "right" else bisect.bisect_left(a, v)

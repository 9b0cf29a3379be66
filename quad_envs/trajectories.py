"""The trajectory dataset's public API (``names``, ``load``, ``complexity``, ...): see
:mod:`quad_envs.dataset`, where it lives. ``python -m quad_envs.trajectories`` runs its CLI."""

from __future__ import annotations

import sys

from quad_envs.dataset import *  # noqa: F401,F403
from quad_envs.dataset import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())

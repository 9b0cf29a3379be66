"""The benchmark's public API (``evaluate``, ``to_markdown``, ``write_json``, ...): see
:mod:`quad_envs.benchmark`, where it lives. ``python -m quad_envs.bench`` runs ``quadtrack-bench``."""

from __future__ import annotations

import sys

from quad_envs.benchmark import *  # noqa: F401,F403
from quad_envs.benchmark import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())

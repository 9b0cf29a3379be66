"""``python -m quad_envs.dataset``: the ``quadtrack-dataset`` command line."""

import sys

from quad_envs.dataset.cli import main

sys.exit(main())

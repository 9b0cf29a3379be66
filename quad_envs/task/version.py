"""The benchmark version: one name for the task's semantics.

Two results compare only if they were measured on the same benchmark version. Bump it (v0 ->
v1, as Gymnasium bumps an env id) for any change that can move a result: the vehicle (MJCF,
presets), timing (dt, substeps, step limit), the CTBR controller and mixer, reward, termination
and completion, observation, the tracking-error metric, or the dataset's contents. Refactors,
speed-ups and new opt-in options that leave the defaults' numbers unchanged keep it.
``tests/test_versioning.py`` pins a fingerprint of the defaults and the dataset to it.
"""

BENCHMARK_VERSION = "v0"

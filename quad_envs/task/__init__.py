"""The task layer: the vehicle read from the MJCF, the CTBR controller and mixer, the tracking
task's pure functions (targets, observation, reward terms, termination, tracking error), the
configuration, and a hand-written rigid-body step. numpy or JAX; no Gymnasium, no SB3."""

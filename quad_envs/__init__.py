"""QuadTrack: learned agile quadrotor trajectory tracking on MuJoCo (CPU) and MJX (JAX).

``import quad_envs`` registers the Gymnasium envs and does not initialise JAX::

    import gymnasium as gym, quad_envs
    env = gym.make("QuadTrack-v0", trajectory="circle")
    vec = gym.make_vec("QuadTrack-v0", num_envs=4096, vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from quad_envs.task.config import ControllerConfig, EnvConfig, RewardConfig, TaskConfig, Timing
from quad_envs.task.version import BENCHMARK_VERSION

__version__ = "0.1.0"
ENV_ID = f"QuadTrack-{BENCHMARK_VERSION}"  # the env id carries the benchmark version

__all__ = ["BENCHMARK_VERSION", "ENV_ID", "ControllerConfig", "EnvConfig", "RewardConfig", "TaskConfig", "Timing", "register_envs"]


def register_envs() -> None:
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="quad_envs.runtimes.cpu_env:QuadTrackEnv",
            vector_entry_point="quad_envs.runtimes.mjx_vector:QuadTrackVectorEnv",
            disable_env_checker=False,
        )


register_envs()

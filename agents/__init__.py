"""QuadTrack training and reference agents (installed as ``quad_envs.agents``)."""

"""The one observation layout: build and decode are inverses, slices are named."""

import numpy as np
import pytest

from quad_envs.task.config import EnvConfig, TaskConfig
from quad_envs.task.model import QuadState
from quad_envs.task.observation import OBS_BOUND, ObsLayout
from quad_envs.task.tracking import observation


@pytest.mark.parametrize("prev", [False, True])
def test_decode_inverts_build(prev):
    layout = ObsLayout(n_targets=2, observe_previous_target=prev)
    assert layout.size == 16 + (3 if prev else 0)
    rng = np.random.default_rng(0)
    targets, quat, vel, ang = rng.uniform(-1, 1, (2, 3)), np.array([1.0, 0, 0, 0]), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    previous = rng.uniform(-1, 1, 3)
    obs = np.array(layout.build(targets, quat, vel, ang, previous, xp=np))
    parts = layout.decode(obs)
    np.testing.assert_allclose(parts.targets, targets)
    np.testing.assert_allclose(parts.vel, vel)
    np.testing.assert_allclose(parts.ang_vel, ang)
    np.testing.assert_allclose(parts.quat, quat)
    if prev:
        np.testing.assert_allclose(parts.previous, previous)
        assert obs[layout.previous].tolist() == pytest.approx((previous * layout.pos_scale).tolist())
    else:
        assert parts.previous is None and layout.previous is None


def test_env_observation_uses_the_layout_and_clips():
    task = TaskConfig(observe_previous_target=True)
    layout = ObsLayout.from_task(task)
    state = QuadState(np.zeros(3), np.array([1.0, 0, 0, 0]), np.array([0.0, 100.0, 0.0]), np.zeros(3))
    targets = np.array([[0.3, 0, 0], [0.6, 0, 0], [0.9, 0, 0]])
    obs = observation(targets, np.array([0.0, 0.0, -0.3]), state, EnvConfig(task=task), xp=np)
    assert obs.shape == (layout.size,) == (22,)
    assert obs[layout.vel][1] == OBS_BOUND  # 100 m/s * 0.5 clipped
    np.testing.assert_allclose(layout.decode(obs).targets, targets)
    np.testing.assert_allclose(layout.decode(obs).previous, [0, 0, -0.3])


def test_decode_refuses_a_wrong_size():
    with pytest.raises(ValueError, match="size 19"):
        ObsLayout().decode(np.zeros(18))

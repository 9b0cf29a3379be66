"""``quadtrack-train export --format onnx``: the ONNX model acts as the policy file does."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quad_envs.agents import train
from quad_envs.agents.export import ONNX_META_KEY
from quad_envs.benchmark.policy_file import load_policy
from quad_envs.agents.shipped import PRETRAINED_FILE
from quad_envs._resources import data_file

ort = pytest.importorskip("onnxruntime", reason="onnxruntime is not installed (pip install 'quadtrack[onnx]')")
onnx = pytest.importorskip("onnx", reason="onnx is not installed (pip install 'quadtrack[onnx]')")

PARITY_ATOL = 1e-5


def _observations(policy, n=1000, seed=0):
    """Observations around the policy's own statistics, a tenth of them far outside (clipped)."""
    rng = np.random.default_rng(seed)
    obs = policy.obs_mean + np.sqrt(policy.obs_var) * rng.standard_normal((n, policy.obs_size)) * 2.0
    obs[: n // 10] *= 50.0
    return obs.astype(np.float32)


def test_onnx_actions_equal_the_policy_files_on_1000_observations(tmp_path, capsys):
    source = data_file("quad_envs.agents", "agents", PRETRAINED_FILE)
    out = tmp_path / "policy.onnx"
    assert train.main(["export", str(source), "--format", "onnx", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    policy = load_policy(source)
    assert policy.obs_mean is not None  # the normalisation is inside the model, not left to the caller
    model = onnx.load(str(out))
    meta = json.loads({p.key: p.value for p in model.metadata_props}[ONNX_META_KEY])
    assert meta["obs_size"] == policy.obs_size and meta["env"] == policy.meta["env"]
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    obs = _observations(policy)
    actions = session.run(["action"], {"obs": obs})[0]
    expected = policy(obs.astype(np.float64))
    assert actions.shape == (1000, 4) and actions.dtype == np.float32
    assert np.abs(actions - expected).max() <= PARITY_ATOL
    assert np.abs(expected).max() == 1.0 and expected.std() > 0.1  # clipped and varied actions were compared


def test_onnx_export_refuses_a_bad_out_suffix_and_a_missing_source(tmp_path, capsys):
    source = data_file("quad_envs.agents", "agents", PRETRAINED_FILE)
    for argv, message in ((["export", str(source), "--format", "onnx", "--out", str(tmp_path / "p.npz")],
                           "must end in .onnx"),
                          (["export", str(tmp_path / "none.npz"), "--format", "onnx"], "policy file not found")):
        with pytest.raises(SystemExit) as exit_:
            train.main(argv)
        assert exit_.value.code == 2 and message in capsys.readouterr().err
